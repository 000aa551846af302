"""Metrics of a run (summary.json), from a Result's signals, read BLOCK samples at a time (``Result.blocks``:
a stored run's from its file, so memory stays flat on runs of hours). Maxima, minima, counts and fractions are
exact whatever the blocks; a sum of squares (RMS) or of steps (total variation) is numpy's per block, the
blocks' sums added in order: a run of at most BLOCK samples has the bits of one numpy reduction.

Windows:
* ``after_1s``: t >= 1 s (the paper's plots compare converged errors).
* ``steady``: t >= 1 s leaving out |t - turn| < 0.3 s around each turn of the desired path
  (t_turn, 3 t_turn, ...), for the "paper" scenario where the body never lifts.
* ``lifted``: from each lift-off + 0.4 s to its touch-down - 0.4 s, leaving out the turns.
  Lift-off and touch-down are s_e crossing 1 mm: MuJoCo's floor is soft, the body rises by its
  tiny sink depth before it truly lifts.
``e_P_settle_s``, ``e_F_settle_s``: how fast the start transient converges, the time from which
|e_P| < 5e-8 m (|e_F| < 1e-4 N, the paper's bounds) holds until lift-off (or the first turn).
e_P is the controller's error (its kinematics, nominal.kinematics), e_P_tip the physical one between
the plant's tips (teleop_mj.result); both get max and RMS per window.
A run of several operator cycles (``operator.cycles``) also gets per-cycle metrics.
Every hop: ``lift_offs_s``, ``touch_downs_s`` (``lifts`` their count; ``lift_off_s``, ``touch_down_s``
the first). ``saturated_fraction``: control steps with an applied torque at teleop.tau_max. Metrics a
controller cannot have (the estimates' errors without an observer) are None (n/a).

Delayed errors (``delayed``). Over a channel the slave cannot know where the master is now, only where
it was T_fwd ago, nor the master the body's force now. The errors a delayed teleoperator can make zero are

    e_P_D(t) = s_m(t - T_fwd) - alpha s_s(t),    e_F_D(t) = f_h(t) + beta f_e(t - T_bwd),

and e_P - e_P_D = s_m(t) - s_m(t - T_fwd) ~ ds_m/dt T_fwd: ``e_P_floor`` = |ds_m/dt| T_fwd is the part of e_P
no controller removes. T_fwd, T_bwd are the realised delays: the age of the data each site held at the
sample (network signals rx_age_s, rx_age_m: whole control steps, jitter and loss included; nan before the
first packet, which leaves those samples out). A centralised run has T = 0: e_P_D = e_P, e_F_D = e_F.
Each gets max and RMS per window like e_P.

Two-port energy (``two_port_energy``): the scaled teleoperator's energy balance at its physical ports,
the hand and the body, whatever the controller: E_2port(t) = integral of (P_h - alpha beta P_e) with
P_h = -f_h ds_m_tip the power the hand puts in and P_e = f_e ds_s_tip the power the slave tip gives the
body (the ideal s_m = alpha s_s, f_h = -beta f_e makes P_h = alpha beta P_e: E_2port = 0). E_2port >= 0:
the teleoperator generated no energy (master-scaled joules) as seen from its two ports. The tip heights'
forward differences, the forces held over each sample. Result's signal ``E_2port``; ``E_2port_min_J``.
"""

from __future__ import annotations

import math

import numpy as np

from teleop_mj.network import metrics as network_metrics

LIFT_THRESHOLD = 1e-3  # m
E_P_BOUND, E_F_BOUND = 5e-8, 1e-4  # m, N: the paper's convergence bounds (Sect. 4.2)
WINDOW_MARGIN = 0.4  # s
TURN_EXCLUSION = 0.3  # s


# The unit of every metric (summary.json's ``units``, the CLI's table): the one table; "-" for counts and
# fractions. tests/test_summary.py fails on a metric computed here without one.
UNITS = {
    "lift_off_s": "s", "touch_down_s": "s", "lifts": "-", "lift_offs_s": "s", "touch_downs_s": "s",
    "lifted_window_s": "s", "e_P_settle_s": "s", "e_F_settle_s": "s", "s_e_max_m": "m", "f_e_max_N": "N",
    "f_h_min_N": "N", "tau_m_absmax": "N m", "tau_s_absmax": "N m", "tau_m_total_variation": "N m",
    "tau_s_total_variation": "N m", "saturated_fraction": "-",
    # per operator cycle (``cycles``: a list of these)
    "cycles": "-", "cycle": "-", "start_s": "s",
    # teleop_mj.network.metrics: the two sites' network
    "rx_age_max_m_s": "s", "rx_age_max_s_s": "s", "lost_ms": "-", "lost_sm": "-", "E_net_min_J": "J",
    "E_net_final_J": "J", "E_step_max_J": "J", "tdpa_active_fraction_m": "-", "tdpa_active_fraction_s": "-",
    "tdpa_capped_fraction_m": "-", "tdpa_capped_fraction_s": "-", "tdpa_carried_max_m_J": "J",
    "tdpa_carried_max_s_J": "J", "tdpa_unapplied_fraction_m": "-", "tdpa_unapplied_fraction_s": "-",
    # the scaled teleoperator's energy at its physical ports
    "E_2port_min_J": "J", "E_2port_final_J": "J",
}
# metrics computed per window (``<name>_<window>``)
WINDOWED_UNITS = {"e_P_max": "m", "e_P_rms": "m", "e_P_tip_max": "m", "e_P_tip_rms": "m", "e_F_max": "N",
                  "e_F_rms": "N", "d_P_est_rms": "m/s^2", "d_F_est_rms": "N/s", "e_P_D_max": "m", "e_P_D_rms": "m",
                  "e_F_D_max": "N", "e_F_D_rms": "N", "e_P_floor_max": "m", "e_P_floor_rms": "m"}
WINDOWS = ("after_1s", "steady", "lifted")


def unit(name: str) -> str | None:
    """The unit of the metric ``name`` (UNITS, or a windowed metric's), None for a name it does not know."""
    if name in UNITS:
        return UNITS[name]
    for w in WINDOWS:
        if name.endswith(f"_{w}"):
            return WINDOWED_UNITS.get(name[: -len(w) - 1])
    return None


def units(m: dict) -> dict[str, str | None]:
    """{name: unit} of every metric in ``m`` and in its per-cycle entries (None: a metric without a unit)."""
    names = dict.fromkeys(m)
    for c in m.get("cycles") or ():
        names.update(dict.fromkeys(c))
    return {k: unit(k) for k in names}


BLOCK = 1 << 18  # samples read at a time (26 s of the default log): a run up to this long reduces in one block


def _edges(t: np.ndarray, up: np.ndarray, before: bool | None) -> list[tuple[float, bool]]:
    """(time, rising) where ``up`` changes; ``before``: up at the sample before t[0] (None: t[0] is the first
    sample, and a flag already on there counts as rising)."""
    out = [(float(t[0]), bool(up[0]))] if up.size and (up[0] if before is None else up[0] != before) else []
    out += [(float(t[i + 1]), bool(up[i + 1])) for i in np.flatnonzero(np.diff(up.astype(np.int8)))]
    return out


def _pairs(events: list[tuple[float, bool]]) -> list[tuple[float, float | None]]:
    out, start = [], None
    for at, rising in events:
        if rising:
            start = at
        elif start is not None:
            out.append((start, at))
            start = None
    if start is not None:
        out.append((start, None))
    return out


def lifts(t: np.ndarray, s_e: np.ndarray) -> list[tuple[float, float | None]]:
    """(lift-off, touch-down) times of every lift; touch-down None if the run ends lifted."""
    return _pairs(_edges(t, s_e > LIFT_THRESHOLD, None))


def turns(result) -> np.ndarray:
    """Times [s] at which the operator's desired path turns: back down at t_turn, 3 t_turn, ..., and back up
    where the next cycle starts (2 t_turn, 4 t_turn, ...: the slope flips from -A to A, a start transient)."""
    op = result.scenario.operator
    down = op.t_turn * (1 + 2 * np.arange(op.cycles))
    return np.sort(np.concatenate([down, 2 * op.t_turn * np.arange(1, op.cycles)]))


def _away_from_turns(t: np.ndarray, turns: np.ndarray) -> np.ndarray:
    keep = np.ones_like(t, dtype=bool)
    if t.size:  # the turns near these samples only (a run of hours has thousands of turns)
        turns = turns[(turns > t[0] - 2 * TURN_EXCLUSION) & (turns < t[-1] + 2 * TURN_EXCLUSION)]
    for turn in turns:
        keep &= np.abs(t - turn) >= TURN_EXCLUSION
    return keep


def _masks(t: np.ndarray, tt: np.ndarray, events, t_last: float) -> dict[str, np.ndarray]:
    """The windows at the samples t, given the run's lifts and its last sample's time."""
    away = _away_from_turns(t, tt)
    lifted = np.zeros_like(t, dtype=bool)
    for lift_off, touch_down in events:
        end = touch_down if touch_down is not None else t_last + WINDOW_MARGIN
        if t.size and (lift_off + WINDOW_MARGIN > t[-1] or end - WINDOW_MARGIN < t[0]):
            continue  # a lift away from these samples
        lifted |= (t >= lift_off + WINDOW_MARGIN) & (t <= end - WINDOW_MARGIN)
    return {"after_1s": t >= 1.0, "steady": (t >= 1.0) & away, "lifted": lifted & away}


def windows(result) -> dict[str, np.ndarray]:
    """The windows' masks over the whole run (an in-memory Result: the figures', the tests')."""
    t = result.t
    return _masks(t, turns(result), lifts(t, result["s_e"]), float(t[-1]) if t.size else 0.0)


class _MaxRms:
    """max |x| and RMS of x over masked samples, block by block: a block's squares summed by numpy, the blocks'
    sums in order (one block: np.mean's bits)."""

    def __init__(self):
        self.max, self.sq, self.n = -math.inf, 0.0, 0

    def add(self, x: np.ndarray, mask: np.ndarray) -> None:
        if mask.any():
            v = np.abs(x[mask])
            self.max = max(self.max, float(v.max()))
            self.sq += np.add.reduce(v * v)
            self.n += len(v)

    def get(self) -> tuple[float | None, float | None]:
        return (None, None) if not self.n else (self.max, float(math.sqrt(self.sq / self.n)))


class _Settle:
    """_settle block by block: the last sample of |e| >= bound before ``end``, and the time after it."""

    def __init__(self, bound: float, end: float):
        self.bound, self.end = bound, end
        self.n = 0  # samples before end
        self.first = self.after = None
        self.last = -1
        self.pending = False

    def add(self, t: np.ndarray, e: np.ndarray) -> None:
        span = t < self.end
        m = int(span.sum())
        if not m:
            return
        if self.pending:
            self.after, self.pending = float(t[0]), False
        if self.first is None:
            self.first = float(t[0])
        above = np.flatnonzero(np.abs(e[:m]) >= self.bound)  # t rises: the span is the block's first m samples
        if above.size:
            i = int(above[-1])
            self.last = self.n + i
            self.after, self.pending = (float(t[i + 1]), False) if i + 1 < len(t) else (None, True)
        self.n += m

    def get(self) -> float | None:
        if not self.n:
            return None
        if self.last < 0:
            return self.first
        return self.after if self.last + 1 < self.n else None


def compute(result) -> dict:
    """The metrics of ``result``, reading its signals BLOCK samples at a time (a stored run's from its file)."""
    first = _first_pass(result)
    events, n = first["events"], first["n"]
    tt = turns(result)
    m: dict = {"lift_off_s": events[0][0] if events else None, "touch_down_s": events[0][1] if events else None,
               "lifts": len(events)}
    m.update(hops(events))
    end = events[0][0] if events else tt[0] - TURN_EXCLUSION
    sig = ("e_P", "e_P_tip", "e_F")
    acc = {(w, k): _MaxRms() for w in ("after_1s", "steady", "lifted") for k in (*sig, *LATE, "d_P", "d_F")}
    settle = {"e_P": _Settle(E_P_BOUND, end), "e_F": _Settle(E_F_BOUND, end)}
    cycles = _Cycles(result, events)
    n_lifted = 0
    names = ("t", "s_e", "f_e", "contact_h", "contact_e", "saturated", *sig, "d_P", "d_P_hat", "d_F", "d_F_hat",
             "E_2port")
    E_min, E_last = math.inf, None
    for b, late in zip(result.blocks(names, BLOCK), delayed_blocks(result, BLOCK)):
        t = b["t"]
        if not len(t):
            continue
        w = _masks(t, tt, events, first["t_last"])
        both = (b["contact_h"] > 0) & (b["contact_e"] > 0)
        for wname, mask in w.items():
            for k in sig:
                acc[wname, k].add(b[k], mask)
            for k, x in late.items():
                acc[wname, k].add(x, mask & np.isfinite(x))
            acc[wname, "d_P"].add(b["d_P_hat"] - b["d_P"], mask)
            acc[wname, "d_F"].add(b["d_F_hat"] - b["d_F"], mask & both)
        n_lifted += int(w["lifted"].sum())
        for k in settle:
            settle[k].add(t, b[k])
        cycles.add(b, w["lifted"])
        E_min, E_last = min(E_min, float(np.min(b["E_2port"]))), float(b["E_2port"][-1])
    for wname in ("after_1s", "steady", "lifted"):
        for k in (*sig, *LATE):
            m[f"{k}_max_{wname}"], m[f"{k}_rms_{wname}"] = acc[wname, k].get()
        m[f"d_P_est_rms_{wname}"] = acc[wname, "d_P"].get()[1]
        m[f"d_F_est_rms_{wname}"] = acc[wname, "d_F"].get()[1]
    m["lifted_window_s"] = float(n_lifted * result.sample_dt)
    m["e_P_settle_s"] = settle["e_P"].get()
    m["e_F_settle_s"] = settle["e_F"].get()
    for k in ("s_e_max_m", "f_e_max_N", "f_h_min_N", "tau_m_absmax", "tau_m_total_variation", "tau_s_absmax",
              "tau_s_total_variation", "saturated_fraction"):
        m[k] = first[k] if n else None
    m["E_2port_min_J"], m["E_2port_final_J"] = (E_min, E_last) if n else (None, None)
    m.update(result.loop_stats)  # every control step's, where the log is decimated
    m.update(network_metrics.compute(result))
    m.update(unreadable(first, m))
    if result.scenario.operator.cycles > 1:
        m["cycles"] = cycles.get()
    return m


def _first_pass(result) -> dict:
    """What the windows need (the lifts, the last sample's time) and the plain reductions."""
    ev: list = []
    up = None
    f = {"n": 0, "t_last": 0.0, "s_e_max_m": -math.inf, "f_e_max_N": -math.inf, "f_h_min_N": math.inf,
         "tau_m_absmax": -math.inf, "tau_s_absmax": -math.inf, "tau_m_total_variation": 0.0,
         "tau_s_total_variation": 0.0, "sat": 0.0, "d_P_hat": False, "d_F_hat": False}
    prev = {}
    for b in result.blocks(("t", "s_e", "f_e", "f_h", "tau_m", "tau_s", "saturated", "d_P_hat", "d_F_hat"), BLOCK):
        t = b["t"]
        if not len(t):
            continue
        lifted = b["s_e"] > LIFT_THRESHOLD
        ev += _edges(t, lifted, up)
        up = bool(lifted[-1])
        f["s_e_max_m"] = max(f["s_e_max_m"], float(np.max(b["s_e"])))
        f["f_e_max_N"] = max(f["f_e_max_N"], float(np.max(b["f_e"])))
        f["f_h_min_N"] = min(f["f_h_min_N"], float(np.min(b["f_h"])))
        for tau in ("tau_m", "tau_s"):
            x = b[tau]
            f[f"{tau}_absmax"] = max(f[f"{tau}_absmax"], float(np.max(np.abs(x))))
            step = np.abs(np.diff(x if tau not in prev else np.r_[prev[tau], x])).sum()
            f[f"{tau}_total_variation"] = float(step) if tau not in prev else f[f"{tau}_total_variation"] + float(step)
            prev[tau] = x[-1]
        f["sat"] += float(np.sum(b["saturated"]))  # 0/1: exact in any order
        for d in ("d_P_hat", "d_F_hat"):
            f[d] = f[d] or bool(np.any(b[d] != 0.0))
        f["n"] += len(t)
        f["t_last"] = float(t[-1])
    f["events"] = _pairs(ev)
    f["saturated_fraction"] = f["sat"] / f["n"] if f["n"] else None
    return f


class _Cycles:
    """Lift-off, touch-down, lift and lifted-window errors of each operator cycle, block by block."""

    def __init__(self, result, events):
        op = result.scenario.operator
        self.period, self.n, self.events = 2 * op.t_turn, op.cycles, events
        self.acc = [{"s_e": -math.inf, "f_e": -math.inf, "sat": 0.0, "count": 0,
                     **{k: _MaxRms() for k in ("e_P", "e_P_tip", "e_F")}} for _ in range(self.n)]

    def add(self, b: dict, lifted: np.ndarray) -> None:
        t = b["t"]
        lo, hi = int(t[0] // self.period), int(t[-1] // self.period)
        for i in range(max(lo - 1, 0), min(hi + 1, self.n - 1) + 1):
            span = (t >= i * self.period) & (t < (i + 1) * self.period)
            if not span.any():
                continue
            a = self.acc[i]
            a["s_e"] = max(a["s_e"], float(b["s_e"][span].max()))
            a["f_e"] = max(a["f_e"], float(b["f_e"][span].max()))
            a["sat"] += float(np.sum(b["saturated"][span]))
            a["count"] += int(span.sum())
            for k in ("e_P", "e_P_tip", "e_F"):
                a[k].add(b[k], lifted & span)

    def get(self) -> list[dict]:
        out = []
        for i, a in enumerate(self.acc):
            if not a["count"]:
                break
            t0 = i * self.period
            mine = [ev for ev in self.events if t0 <= ev[0] < t0 + self.period]
            c = {"cycle": i + 1, "start_s": t0,
                 "lift_off_s": mine[0][0] if mine else None, "touch_down_s": mine[0][1] if mine else None,
                 "lifts": len(mine), **hops(mine),
                 "s_e_max_m": a["s_e"], "f_e_max_N": a["f_e"], "saturated_fraction": a["sat"] / a["count"]}
            for k in ("e_P", "e_P_tip", "e_F"):
                c[f"{k}_max_lifted"], c[f"{k}_rms_lifted"] = a[k].get()
            out.append(c)
        return out


# ---- issue 15: every hop, and n/a for what a controller cannot have (kept apart from the metrics above)


def hops(events: list[tuple[float, float | None]]) -> dict:
    """Every lift: ``lift_offs_s`` and ``touch_downs_s`` (None where the run ends lifted), in order;
    ``lifts`` is their length, ``lift_off_s`` / ``touch_down_s`` the first hop's."""
    return {"lift_offs_s": [e[0] for e in events], "touch_downs_s": [e[1] for e in events]}


def unreadable(first: dict, m: dict) -> dict:
    """n/a (None) for the disturbance estimates' errors of a controller that logged no estimate (its d_hat
    is 0 throughout: baseline, the classic architectures, a user's controller without d_P_hat / d_F_hat)."""
    out = {}
    for d in ("d_P", "d_F"):
        if not first[f"{d}_hat"]:
            out.update({k: None for k in m if k.startswith(f"{d}_est_rms_")})
    return out


# ---- issue 22: the delayed errors and the two-port energy at the physical ports (module docstring)


LATE = ("e_P_D", "e_F_D", "e_P_floor")  # the delayed errors and the floor (module docstring)
_LATE_IN = ("t", "s_m", "s_s", "f_h", "f_e")


def realised_delays(result) -> tuple[np.ndarray, np.ndarray]:
    """(T_fwd, T_bwd) [s] per sample: the age of the master's data the slave held (rx_age_s) and of the
    slave's data the master held (rx_age_m); zeros for a centralised run; nan before the first packet."""
    if "rx_age_s" in result.signals and "rx_age_m" in result.signals:
        return result["rx_age_s"], result["rx_age_m"]
    z = np.zeros_like(result.t)
    return z, z


def _delayed(t: np.ndarray, x: np.ndarray, lag: np.ndarray) -> np.ndarray:
    """x(t - lag) per sample; exact on samples (lags in whole logged samples), linear between them (a
    decimated log); nan where lag is nan or reaches before the samples given."""
    if not t.size:
        return x.copy()
    back = t - np.nan_to_num(lag, nan=0.0)
    out = np.interp(back, t, x)
    out[~np.isfinite(lag) | (back < t[0] - 1e-12)] = np.nan
    return out


def _late(s: dict, alpha: float, beta: float) -> dict[str, np.ndarray]:
    t, T_fwd, T_bwd = s["t"], s["T_fwd"], s["T_bwd"]
    ds_m = np.gradient(s["s_m"], t) if t.size > 1 else np.zeros_like(s["s_m"])
    return {"e_P_D": _delayed(t, s["s_m"], T_fwd) - alpha * s["s_s"],
            "e_F_D": s["f_h"] + beta * _delayed(t, s["f_e"], T_bwd),
            "e_P_floor": np.abs(ds_m) * T_fwd}


def delayed(result) -> dict[str, np.ndarray]:
    """The delayed errors e_P_D, e_F_D and the floor e_P_floor = |ds_m/dt| T_fwd [m, N, m] (module docstring)."""
    T_fwd, T_bwd = realised_delays(result)
    tp = result.scenario.teleop
    return _late({**{k: result[k] for k in _LATE_IN}, "T_fwd": T_fwd, "T_bwd": T_bwd}, tp.alpha, tp.beta)


def delayed_blocks(result, size: int):
    """``delayed`` over the blocks of ``result.blocks(..., size)``, each with the bits of the whole run's: a
    block is computed with the block before it (the lags reach back up to ``size`` samples; further back is
    nan) and the next block's first row (ds_m's central difference)."""
    tp = result.scenario.teleop
    ages = ("rx_age_s", "rx_age_m") if all(k in result.signals for k in ("rx_age_s", "rx_age_m")) else ()
    names = _LATE_IN + ages

    def one(prev, cur, nxt):
        head = {k: v[:1] for k, v in nxt.items()} if nxt is not None else None
        s = {k: np.concatenate([p[k] for p in (prev, cur, head) if p is not None]) for k in names}
        z = np.zeros_like(s["t"])
        s["T_fwd"], s["T_bwd"] = (s["rx_age_s"], s["rx_age_m"]) if ages else (z, z)
        lo = len(prev["t"]) if prev is not None else 0
        return {k: v[lo:lo + len(cur["t"])] for k, v in _late(s, tp.alpha, tp.beta).items()}

    prev = cur = None
    for nxt in result.blocks(names, size):
        if cur is not None:
            yield one(prev, cur, nxt)
        prev, cur = cur, nxt
    if cur is not None:
        yield one(prev, cur, None)


def two_port_energy(result) -> np.ndarray:
    """E_2port(t) [J, master scale] of ``result`` (a Result, or anything with its signals and scenario)."""
    tp = result.scenario.teleop
    return two_port_trace(result["f_h"], result["s_m_tip"], result["f_e"], result["s_s_tip"], tp.alpha, tp.beta)


def two_port_power(f_h, s_m_tip, f_e, s_s_tip, alpha: float, beta: float) -> np.ndarray:
    """E_2port's increments [J] over each pair of consecutive samples (one fewer than the samples)."""
    return -f_h[:-1] * np.diff(s_m_tip) - alpha * beta * f_e[:-1] * np.diff(s_s_tip)


def two_port_trace(f_h, s_m_tip, f_e, s_s_tip, alpha: float, beta: float) -> np.ndarray:
    """E_2port per sample [J] (module docstring), 0 at the first: forward differences of the tip heights,
    the forces held over each sample."""
    if not np.size(s_m_tip):
        return np.zeros(0)
    return np.concatenate(([0.0], np.cumsum(two_port_power(f_h, s_m_tip, f_e, s_s_tip, alpha, beta))))
