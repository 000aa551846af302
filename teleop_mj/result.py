"""One result object per run: time plus named signals, all of one length (one sample per control step).

Signals (SI units; s_* in m, f_* in N, tau_* in N m, u_P in m/s^2, u_F in N/s):

    t, s_h, s_h_ref, s_m, s_s, s_e, f_h, f_e, e_P, de_P, e_F, u_P, u_F, tau_m, tau_s,
    d_P, d_P_hat, d_F, d_F_hat, contact_h, contact_e, saturated (0/1), q_m, dq_m, q_s, dq_s, ds_e,
    s_m_tip, s_s_tip, e_P_tip, tau_m_applied, tau_s_applied, and E_2port.

tau_m, tau_s are the torques the controller computed at the sample; tau_m_applied, tau_s_applied
those the motors apply over it: the same unless sim.compute_delay > 0, when they are the torques
computed compute_delay control steps earlier (0 before the first arrives).

s_m, s_s are the tips in the controller's kinematics (nominal.kinematics: the paper's s = l q by
default, or s = l sin q); e_P, de_P, e_F are the tracking errors of eq. (7) in them, the error the
controller regulates and the paper's bound is about. s_m_tip, s_s_tip are the heights above rest
of the points where the plant's contact law acts (on the geometric plant the MuJoCo sites
master_tip_site, slave_tip_site, at exactly l sin q; on the ideal plant, and the reference ODE,
the paper's l q), and e_P_tip = s_m_tip - alpha s_s_tip is the physical position error. The true lumped disturbances come from the
simulated motion (MODEL_NOTES): d_P = dde_P - u_P' - f_1n and d_F = de_F - u_F' - f_2n, with the
derivatives as forward differences over the control step (exactly what the observers see) and
u' the virtual inputs the applied (clipped) torques produce (tau_*_applied: under a computation
delay the observers, fed the torques just computed, see d_P plus the difference). d_F, like d_F_hat, is 0 unless both
contacts hold (eq. 12 holds only then). E_2port [J] is the scaled teleoperator's energy at its physical
ports, the hand and the body (teleop_mj.metrics.two_port_trace; >= 0: no energy generated).
"""

from __future__ import annotations

import dataclasses
from collections.abc import MutableMapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from teleop_mj import storage
from teleop_mj.control.nominal import NominalModel
from teleop_mj.metrics import two_port_power, two_port_trace

# columns of the per-step log written by teleop_mj.engine.python
LOG_COLUMNS = ("t", "s_h", "s_h_ref", "q_m", "dq_m", "q_s", "dq_s", "s_e", "ds_e", "f_h", "f_e",
               "u_P", "u_F", "tau_m", "tau_s", "d_P_hat", "d_F_hat", "contact_h", "contact_e", "saturated",
               "tau_m_applied", "tau_s_applied")

# the next control step's values, appended to each logged row (forward differences under decimation)
NEXT_COLUMNS = ("dq_m_next", "dq_s_next", "f_h_next", "f_e_next", "q_m_next", "q_s_next")

SIGNALS = ("t", "s_h", "s_h_ref", "s_m", "s_s", "s_e", "f_h", "f_e", "e_P", "de_P", "e_F", "u_P", "u_F",
           "tau_m", "tau_s", "d_P", "d_P_hat", "d_F", "d_F_hat", "contact_h", "contact_e", "saturated",
           "q_m", "dq_m", "q_s", "dq_s", "ds_e", "s_m_tip", "s_s_tip", "e_P_tip", "tau_m_applied", "tau_s_applied",
           "E_2port")

FLAGS = ("contact_h", "contact_e", "saturated")

SIGNALS_FILE = "timeseries.chunks"  # a run's signals (teleop_mj.storage); older folders hold timeseries.npz


@dataclass
class Result:
    signals: dict[str, np.ndarray]
    scenario: object
    controller: str
    control_dt: float
    steps: int
    wall_s: float
    seed: int
    l_m: float
    l_s: float
    status: str = "ok"  # "ok", "diverged", "failed" or "interrupted" (then the signals end where the run stopped)
    message: str = ""
    stop_signal: str = ""  # SIGINT or SIGTERM for an interrupted run
    s_e0: float = 0.0  # body_slide qpos at rest: MuJoCo qpos = (q_m, s_h, q_s, s_e + s_e0)
    # MuJoCo's own warning counters ({"mjWARN_...": count}, summary.json -> mujoco_warnings); the run's
    # health warnings (saturation, a lift that never happened, ...) are ``health``
    mujoco_warnings: dict[str, int] = field(default_factory=dict)
    # statistics of every control step kept by the loop when the log is decimated (sim.log_every > 1)
    loop_stats: dict[str, float] = field(default_factory=dict)
    # two sites (teleop_mj.control.sites): the names of the network's signals among ``signals``, the links' statistics
    network: tuple[str, ...] = ()
    channel: dict = field(default_factory=dict)
    # which engine ran (teleop_mj.engine): name, why, JIT compile time
    engine: dict = field(default_factory=dict)
    # ``health`` once computed (or loaded); not an argument, so replace() makes a copy that checks afresh
    _health: list[str] | None = field(default=None, init=False, repr=False, compare=False)

    def add_network(self, signals: dict[str, np.ndarray], channel: dict) -> None:
        """Add the network's logged signals (same length as the others) and the links' statistics."""
        self.signals.update(signals)
        self.network = tuple(signals)
        self.channel = channel
        self._health = None

    @property
    def health(self) -> list[str]:
        """The run's health warnings (teleop_mj.health), one sentence each; [] for a sound run.

        What makes the numbers of a run suspect even when ``status`` is "ok": motors saturated most of
        the time, a lift that never happened, tracking far above its usual level, MuJoCo's warnings, a
        run that stopped early. The same list the CLI prints on stderr and saves as summary.json ->
        ``warnings``; computed once, on first use, or read back by ``Result.load``.
        """
        if self._health is None:
            from teleop_mj import health

            self._health = health.check(self, self.metrics())
        return list(self._health)

    def check_health(self, metrics: dict) -> list[str]:
        """``health`` from the run's metrics, already computed (summary.json: a long run reads its file once less)."""
        from teleop_mj import health

        self._health = health.check(self, metrics)
        return list(self._health)

    @property
    def warnings(self) -> dict[str, int]:
        """MuJoCo's warnings: the older name of ``mujoco_warnings`` (the health warnings are ``health``)."""
        return self.mujoco_warnings

    @property
    def sample_dt(self) -> float:
        """Time between logged samples [s]: the control period times sim.log_every."""
        return self.control_dt * self.scenario.sim.log_every

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    @property
    def samples(self) -> int:
        """Logged samples (len(t)), without reading a stored run's signals."""
        s = self.signals
        return s.rows if isinstance(s, StoredSignals) else len(s["t"])

    def value(self, name: str, i: int) -> float:
        """Sample i of the signal ``name`` (negative: from the end), without reading the rest of a stored run."""
        s = self.signals
        if not isinstance(s, StoredSignals):
            return float(s[name][i])
        i = i + s.rows if i < 0 else i
        if not 0 <= i < s.rows:
            raise IndexError(f"sample {i} of {s.rows}")
        return float(s.block((name,), i, i + 1)[name][0])

    def blocks(self, names, size: int = storage.CHUNK_ROWS):
        """{name: signal} over consecutive rows, ``size`` at a time from row 0 (all of them for none logged:
        one empty block): what metrics and the artifacts read, in flat memory for a stored run."""
        names = tuple(names)
        if isinstance(self.signals, StoredSignals):
            yield from self.signals.blocks(names, size)
            return
        n = self.samples
        for a in range(0, max(n, 1), size):
            yield {k: self.signals[k][a:a + size] for k in names}

    @property
    def t(self) -> np.ndarray:
        return self.signals["t"]

    def qpos(self, index=slice(None)) -> np.ndarray:
        """MuJoCo qpos (master_hinge, hand_slide, slave_hinge, body_slide) of the logged samples, (n, 4)."""
        s = self.signals
        return np.stack([s["q_m"][index], s["s_h"][index], s["q_s"][index], s["s_e"][index] + self.s_e0], axis=-1)

    def sample_at(self, times) -> np.ndarray:
        """Indices of the logged samples at (the latest sample not after) the given times."""
        x = np.asarray(times) + 1e-12
        if not isinstance(self.signals, StoredSignals):
            idx = np.searchsorted(self.t, x, side="right") - 1
        else:  # t rises: the samples not after x, counted block by block
            idx = sum(np.searchsorted(b["t"], x, side="right") for b in self.blocks(("t",))) - 1
        return np.clip(idx, 0, self.samples - 1)

    def take(self, idx, names=None) -> "Result":
        """A Result in memory of the samples ``idx`` (rising indices; repeats allowed) of the signals ``names``
        (None: all), read block by block: what figures, the recording and the video draw from a long run."""
        idx = np.asarray(idx, dtype=np.int64)
        names = tuple(self.signals) if names is None else tuple(names)
        if not isinstance(self.signals, StoredSignals):
            return self.replace(signals={k: np.asarray(self.signals[k])[idx] for k in names})
        assert not len(idx) or (np.all(np.diff(idx) >= 0) and 0 <= idx[0] and idx[-1] < self.samples)
        out = {k: np.empty(len(idx)) for k in names}
        size = storage.CHUNK_ROWS
        for j, block in enumerate(self.blocks(names, size)):
            a = j * size
            lo, hi = np.searchsorted(idx, [a, a + size])
            for k in names:
                out[k][lo:hi] = block[k][idx[lo:hi] - a]
        return self.replace(signals=out)

    @classmethod
    def from_log(cls, rows: np.ndarray, *, scenario, controller: str, plant, wall_s: float, steps: int,
                 seed: int, status: str = "ok", message: str = "", stop_signal: str = "") -> "Result":
        raw = {name: rows[:, i].copy() for i, name in enumerate(LOG_COLUMNS + NEXT_COLUMNS[: rows.shape[1] - len(LOG_COLUMNS)])}
        if rows.shape[1] == len(LOG_COLUMNS):  # rows of every control step: the next values are the next row's
            for name in NEXT_COLUMNS:
                x = raw[name.removesuffix("_next")]
                # the last sample has no next row: extrapolate, so its difference repeats the one before
                raw[name] = np.append(x[1:], 2 * x[-1:] - x[-2:-1] if len(x) > 1 else x[-1:])
        control_dt = scenario.sim.dt * scenario.sim.steps_per_control
        if rows.shape[1] not in (len(LOG_COLUMNS), len(LOG_COLUMNS) + len(NEXT_COLUMNS)):
            raise ValueError(f"log rows have {rows.shape[1]} columns: expected LOG_COLUMNS (+ NEXT_COLUMNS)")
        # a plant that does not say how its tips move (the reference ODE) has the paper's s = l q
        sig = derive(raw, scenario, l_m=plant.l_m, l_s=plant.l_s, control_dt=control_dt,
                     tip_map=getattr(plant, "tip_map", "linear"))
        return cls(signals=sig, scenario=scenario, controller=controller, control_dt=control_dt, steps=steps,
                   wall_s=wall_s, seed=seed, l_m=plant.l_m, l_s=plant.l_s, status=status, message=message,
                   stop_signal=stop_signal, s_e0=plant.s_e0,
                   mujoco_warnings=plant.warnings())

    @classmethod
    def from_stream(cls, stream: "LogStream", *, scenario, controller: str, plant, wall_s: float, steps: int,
                    seed: int, status: str = "ok", message: str = "", stop_signal: str = "") -> "Result":
        """The Result of a run whose log ``stream`` wrote to its file (closed here): its signals read from it."""
        stream.close()
        signals = StoredSignals(stream.path)
        return cls(signals=signals, scenario=scenario, controller=controller, control_dt=signals.control_dt,
                   steps=steps, wall_s=wall_s, seed=seed, l_m=plant.l_m, l_s=plant.l_s, status=status,
                   message=message, stop_signal=stop_signal, s_e0=plant.s_e0, mujoco_warnings=plant.warnings(),
                   network=signals.network)

    @classmethod
    def load(cls, folder: Path) -> "Result":
        """A run back from its folder: timeseries.chunks (or an older folder's timeseries.npz) + summary.json.

        The signals of timeseries.chunks are read from the file when asked for (memory stays flat). A folder
        without summary.json (a run killed part-way, kill -9) loads too: its signals up to the last chunk it
        wrote, status "interrupted"."""
        import json

        from teleop_mj.scenario import Scenario

        folder = Path(folder)
        have = (folder / "summary.json").exists()
        if (folder / SIGNALS_FILE).exists():
            signals = StoredSignals(folder / SIGNALS_FILE)
            network = signals.network
            if not have:
                return signals.unfinished(cls)
        else:
            with np.load(folder / "timeseries.npz") as npz:
                # a result saved before the applied torques were logged: they were the computed ones
                signals = {k: npz[k if k in npz.files else k.removesuffix("_applied")].astype(np.float64)
                           for k in SIGNALS if k in npz.files or k != "E_2port"}
                network = tuple(k for k in npz.files if k not in SIGNALS)
                signals.update({k: npz[k].astype(np.float64) for k in network})
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        if "E_2port" not in signals:  # saved before E_2port was a signal: derived from the saved ones
            tp = Scenario.from_dict(summary["parameters"]).teleop
            signals["E_2port"] = two_port_trace(signals["f_h"], signals["s_m_tip"], signals["f_e"], signals["s_s_tip"],
                                                tp.alpha, tp.beta)
        result = cls(network=network, channel=summary.get("channel") or {}, signals=signals,
                     scenario=Scenario.from_dict(summary["parameters"]), controller=summary["controller"],
                     control_dt=summary["control_dt_s"], steps=summary["steps"],
                     wall_s=summary.get("sim_wall_s", summary.get("wall_s")),  # wall_s: a folder written before 0.x
                     seed=summary["seed"], l_m=summary["l_m"], l_s=summary["l_s"], status=summary["status"],
                     message=summary["message"], stop_signal=summary["stop_signal"], s_e0=summary["s_e0"],
                     mujoco_warnings=summary["mujoco_warnings"])
        result._health = summary.get("warnings")  # as saved: the checks of the version that ran it
        return result

    def save_npz(self, path: Path) -> None:
        """timeseries.npz (the older format, still read by ``load``): float64 signals, with contact_h,
        contact_e, saturated as 0/1 uint8."""
        names = SIGNALS + self.network
        np.savez(path, **{k: (self.signals[k].astype(np.uint8) if k in FLAGS else self.signals[k]) for k in names})

    def save_signals(self, folder: Path) -> Path:
        """folder/timeseries.chunks (teleop_mj.storage): a streamed run's file is there already (kept); else
        the signals themselves, block by block."""
        path = Path(folder) / SIGNALS_FILE
        s = self.signals
        if isinstance(s, StoredSignals):
            if s.path.resolve() != path.resolve():
                import shutil

                shutil.copyfile(s.path, path)
            return path
        names = SIGNALS + self.network
        meta = _meta(self, kind="signals", network=self.network)
        with storage.Writer(path, names, meta) as w:
            for block in self.blocks(names):
                w.append(np.column_stack([np.asarray(block[k], dtype=np.float64) for k in names])
                         if len(block["t"]) else np.empty((0, len(names))))
        return path

    def replace(self, **kw) -> "Result":
        return dataclasses.replace(self, **kw)

    def metrics(self) -> dict:
        """The run's metrics (teleop_mj.metrics: errors in m and N per window, lift times in s, torques in N m)."""
        from teleop_mj import metrics

        return metrics.compute(self)


def derive(raw: dict[str, np.ndarray], scenario, *, l_m: float, l_s: float, control_dt: float,
           tip_map: str = "linear") -> dict[str, np.ndarray]:
    """All SIGNALS from the logged columns; ``tip_map`` is how the plant's tips move ("sine": l sin q)."""
    alpha, beta = scenario.teleop.alpha, scenario.teleop.beta
    md = NominalModel(n=scenario.nominal, alpha=alpha, beta=beta, l_m=l_m, l_s=l_s)
    s = dict(raw)
    q_m, q_s = raw["q_m"], raw["q_s"]
    if md.sine:
        s["s_m"], s["s_s"] = md.positions(q_m, q_s)
        J_m, J_s = md.jacobians(q_m, q_s)
        s["de_P"] = J_m * raw["dq_m"] - alpha * J_s * raw["dq_s"]
        J_m, J_s = md.jacobians(raw["q_m_next"], raw["q_s_next"])
        de_P_next = J_m * raw["dq_m_next"] - alpha * J_s * raw["dq_s_next"]
    else:
        s["s_m"] = l_m * q_m
        s["s_s"] = l_s * q_s
        s["de_P"] = l_m * raw["dq_m"] - alpha * l_s * raw["dq_s"]
        de_P_next = l_m * raw["dq_m_next"] - alpha * l_s * raw["dq_s_next"]
    s["e_P"] = s["s_m"] - alpha * s["s_s"]
    s["e_F"] = raw["f_h"] + beta * raw["f_e"]
    tip = np.sin if tip_map == "sine" else (lambda q: q)
    s["s_m_tip"], s["s_s_tip"] = l_m * tip(q_m), l_s * tip(q_s)
    s["e_P_tip"] = s["s_m_tip"] - alpha * s["s_s_tip"]
    s["E_2port"] = two_port_trace(raw["f_h"], s["s_m_tip"], raw["f_e"], s["s_s_tip"], alpha, beta)
    f_1n, f_2n = md.f_n(q_m, raw["dq_m"], q_s, raw["dq_s"], raw["f_h"], raw["f_e"])
    u_P_applied, u_F_applied = md.virtual(raw["tau_m_applied"], raw["tau_s_applied"], q_m, q_s)
    e_F_next = raw["f_h_next"] + beta * raw["f_e_next"]
    s["d_P"] = (de_P_next - s["de_P"]) / control_dt - u_P_applied - f_1n
    both = (raw["contact_h"] > 0) & (raw["contact_e"] > 0)
    s["d_F"] = np.where(both, (e_F_next - s["e_F"]) / control_dt - u_F_applied - f_2n, 0.0)
    return {k: s[k] for k in SIGNALS}


# ---------------------------------------------------------------- signals on disk (teleop_mj.storage)
def _meta(result=None, *, kind: str, network=(), scenario=None, controller: str = "", seed: int = 0, plant=None,
          control_dt: float = 0.0, decimated: bool = False) -> dict:
    """What a signals file says of its run: enough to derive its signals and to load it without summary.json."""
    if result is not None:
        scenario, controller, seed, control_dt = result.scenario, result.controller, result.seed, result.control_dt
        where = {"l_m": result.l_m, "l_s": result.l_s, "s_e0": result.s_e0, "tip_map": None}
    else:
        where = {"l_m": plant.l_m, "l_s": plant.l_s, "s_e0": plant.s_e0,
                 "tip_map": getattr(plant, "tip_map", "linear")}
    return {"kind": kind, "controller": controller, "seed": seed, "control_dt": control_dt, "decimated": decimated,
            "network": list(network), **where, "parameters": scenario.to_dict()}


class LogStream:
    """Where a run streams its log as it runs: ``folder``/timeseries.chunks, the rows of LOG_COLUMNS
    (+ NEXT_COLUMNS when decimated) and the network's columns, CHUNK_ROWS rows a chunk (teleop_mj.storage).
    The loop (teleop_mj.engine.loop) opens it, writes complete rows and ends it with ``Result.from_stream``."""

    def __init__(self, folder, chunk_rows: int = storage.CHUNK_ROWS):
        self.path = Path(folder) / SIGNALS_FILE
        self.chunk_rows = chunk_rows
        self.writer: storage.Writer | None = None
        self.first: np.ndarray | None = None  # the first row (the loop's statistics drop its torque step)
        self.net_columns: tuple[str, ...] = ()

    def open(self, *, scenario, controller: str, seed: int, plant, decimated: bool, net_columns) -> None:
        self.net_columns = tuple(net_columns)
        names = LOG_COLUMNS + (NEXT_COLUMNS if decimated else ()) + self.net_columns
        control_dt = scenario.sim.dt * scenario.sim.steps_per_control
        meta = _meta(kind="log", network=self.net_columns, scenario=scenario, controller=controller, seed=seed,
                     plant=plant, control_dt=control_dt, decimated=decimated)
        self.writer = storage.Writer(self.path, names, meta, self.chunk_rows)

    def write(self, rows: np.ndarray, net: np.ndarray | None = None) -> None:
        """Complete rows of the log (and the network's rows beside them)."""
        if not len(rows):
            return
        if self.first is None:
            self.first = np.array(rows[0])
        self.writer.append(np.hstack([rows, net[: len(rows)]]) if self.net_columns else rows)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


class StoredSignals(MutableMapping):
    """A run's signals in its timeseries.chunks, read when asked for: ``signals[name]`` the whole signal (the
    same bits as the in-memory Result's), ``blocks`` a few rows at a time. A file of the log (a streamed run)
    holds LOG_COLUMNS: the other signals are derived block by block (``derive``: element by element, so a block
    has the bits of the whole); one of signals (``Result.save_signals``) holds them all. Signals set here
    (``signals[name] = x``) stay in memory."""

    def __init__(self, path):
        self.path = Path(path)
        self.file = storage.Reader(self.path)
        meta = self.file.meta
        self.meta, self.kind, self.rows = meta, meta["kind"], self.file.rows
        self.network = tuple(meta["network"])
        self.control_dt = meta["control_dt"]
        self.names = SIGNALS + self.network
        self._set: dict[str, np.ndarray] = {}
        self._scenario = None
        self._E: dict[int, float | None] = {0: None}  # E_2port at a row (None: the first row's 0)

    @property
    def scenario(self):
        if self._scenario is None:
            from teleop_mj.scenario import Scenario

            self._scenario = Scenario.from_dict(self.meta["parameters"])
        return self._scenario

    def _stored(self, names) -> bool:
        return self.kind == "signals" or all(k in self.file.names for k in names)

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self._set:
            return self._set[name]
        if name not in self.names:
            raise KeyError(name)
        if self._stored((name,)):
            return self.file.read((name,))[name]
        out = np.empty(self.rows)
        for a in range(0, self.rows, self.file_rows):
            out[a:a + self.file_rows] = self.block((name,), a, a + self.file_rows)[name]
        return out

    @property
    def file_rows(self) -> int:
        return self.file.chunks[0][1] if self.file.chunks else storage.CHUNK_ROWS

    def __setitem__(self, name: str, value) -> None:
        self._set[name] = value

    def __delitem__(self, name: str) -> None:
        raise TypeError("a stored run's signals cannot be deleted")

    def __iter__(self):
        return iter(dict.fromkeys(self.names + tuple(self._set)))

    def __len__(self) -> int:
        return len(set(self.names) | set(self._set))

    def __contains__(self, name) -> bool:
        return name in self._set or name in self.names

    def blocks(self, names, size: int):
        for a in range(0, max(self.rows, 1), size):
            block = self.block([k for k in names if k not in self._set], a, a + size)
            block.update({k: self._set[k][a:a + size] for k in names if k in self._set})
            yield block

    def block(self, names, a: int, b: int) -> dict[str, np.ndarray]:
        """{name: rows a..b-1} of the signals ``names``."""
        if self._stored(names):
            return self.file.read(names, a, b)
        n, m = self.rows, self.meta
        b = min(b, n)
        # a row's next values are the next row's (the run's last row extrapolates from the one before it)
        lo = a - 1 if (b >= n and a > 0 and not m["decimated"]) else a
        hi = b if m["decimated"] else min(b + 1, n)
        raw = self.file.read(LOG_COLUMNS + (NEXT_COLUMNS if m["decimated"] else ()), lo, hi)
        if not m["decimated"]:
            for name in NEXT_COLUMNS:
                x = raw[name.removesuffix("_next")]
                raw[name] = np.append(x[1:], 2 * x[-1:] - x[-2:-1] if len(x) > 1 else x[-1:])
        raw = {k: v[a - lo:b - lo] for k, v in raw.items()}
        sig = derive(raw, self.scenario, l_m=m["l_m"], l_s=m["l_s"], control_dt=self.control_dt, tip_map=m["tip_map"])
        net = [k for k in names if k in self.network]
        if net:
            sig.update(self.file.read(net, a, b))
        if "E_2port" in names:  # a running sum: not a block's own
            sig["E_2port"] = self._two_port(a, b)
        return {k: sig[k] for k in names}

    def _two_port(self, a: int, b: int) -> np.ndarray:
        """E_2port of rows a..b-1: the running sum from the nearest row whose value is known, in order (the
        bits of the whole run's cumsum; ``self._E`` keeps the value at each chunk's start)."""
        n, tp = self.rows, self.scenario.teleop
        b = min(b, n)
        start = max(k for k in self._E if k <= a)
        E0, lo, out = self._E[start], start, [np.zeros(0)]
        while lo < b:
            hi = min(lo + self.file_rows, b)
            x = self.block(("f_h", "s_m_tip", "f_e", "s_s_tip"), lo, min(hi + 1, n))
            P = two_port_power(x["f_h"], x["s_m_tip"], x["f_e"], x["s_s_tip"], tp.alpha, tp.beta)
            # the run's first row is 0 and its running sum starts at the first step (two_port_trace)
            E = np.concatenate(([0.0], np.cumsum(P))) if E0 is None else np.cumsum(np.concatenate(([E0], P)))
            out.append(E[max(a - lo, 0):hi - lo])
            if hi < n:
                E0 = self._E[hi] = float(E[hi - lo])
            lo = hi
        return np.concatenate(out)

    def unfinished(self, cls) -> "Result":
        """The Result of a run that wrote this file and never finished (no summary.json): what it wrote."""
        m = self.meta
        scenario = self.scenario
        t_end = float(self.file.read(("t",), self.rows - 1)["t"][0]) if self.rows else 0.0
        steps = int(round(t_end / scenario.sim.dt))
        return cls(signals=self, scenario=scenario, controller=m["controller"], control_dt=self.control_dt,
                   steps=steps, wall_s=0.0, seed=m["seed"], l_m=m["l_m"], l_s=m["l_s"], s_e0=m["s_e0"],
                   network=self.network, status="interrupted",
                   message=f"the run stopped before it saved its summary (killed?): its signals end at t = {t_end:.4f} s,"
                           " the last chunk it wrote")
