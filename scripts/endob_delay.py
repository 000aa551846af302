"""endob-delay against endob-applied on the lift preset over one-way delays (docs/endob_delay.md).

    python scripts/endob_delay.py                     # 0 (wire), 1 ms, 10 ms one way; 10 s each
    python scripts/endob_delay.py --delays 0 0.001 --controllers endob-delay --duration 10
    python scripts/endob_delay.py --ideal             # the loop both targets define: its growth rate per delay

Prints one row per run: lifts, RMS e_P_D and e_F_D (the delayed errors), RMS e_P and e_F, and the
saturated fraction, each in the lifted window (teleop_mj.metrics.windows), plus the floor |ds_m/dt| T_fwd
and the bounds' verdict. The delayed errors are

    e_P_D(t) = s_m(t - T_fwd) - alpha s_s(t),    e_F_D(t) = f_h(t) + beta f_e(t - T_bwd),

T_fwd, T_bwd the ages of the data each site held (the signals rx_age_s, rx_age_m): whole control steps, so
exact on the logged samples when every control step is logged. Where the run's metrics already hold
e_P_D_rms_lifted / e_F_D_rms_lifted (a later tree), those are used.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

import teleop_mj as tm
from teleop_mj.metrics import E_F_BOUND, E_P_BOUND, windows


DAMPED = "teleop_mj.control.endob_delay:damped"  # endob-delay with the master's tip damper (B_DAMPED)
BAND = "teleop_mj.control.endob_delay:band_damped"  # the damper through a band-pass (BAND)
NO_FF = "teleop_mj.control.endob_delay:without_ff"


def delayed(x: np.ndarray, age: np.ndarray, dt: float) -> np.ndarray:
    """x(t - age(t)) on the samples (nan where the age is unknown or reaches before the log's start)."""
    n = np.round(age / dt)
    out = np.full(x.shape, np.nan)
    ok = np.isfinite(n)
    k = np.arange(x.size)
    src = k - np.where(ok, n, 0).astype(np.int64)
    ok &= src >= 0
    out[ok] = x[src[ok]]
    return out


def delayed_errors(r) -> dict[str, np.ndarray]:
    """e_P_D and e_F_D of a run (the module docstring), from its signals; on a wire the ages are 0."""
    s, dt = r.signals, r.sample_dt
    tp = r.scenario.teleop
    if "rx_age_s" in s:
        age_f, age_b = s["rx_age_s"], s["rx_age_m"]
        if r.scenario.sim.log_every != 1:
            raise ValueError("the delayed errors need every control step logged (sim.log_every = 1)")
    else:  # a centralised run on a wire: nothing is delayed
        age_f = age_b = np.zeros_like(s["t"])
    return {"e_P_D": delayed(s["s_m"], age_f, dt) - tp.alpha * s["s_s"],
            "e_F_D": s["f_h"] + tp.beta * delayed(s["f_e"], age_b, dt),
            "floor_P": np.abs(np.gradient(s["s_m"], dt)) * np.nan_to_num(age_f)}


def rms(x: np.ndarray, mask: np.ndarray) -> float | None:
    v = x[mask & np.isfinite(x)]
    return float(math.sqrt(np.mean(v * v))) if v.size else None


def row(r) -> dict:
    m = r.metrics()
    w = windows(r)["lifted"]
    e = delayed_errors(r)
    out = {"lifts": m["lifts"], "s_e_max": m["s_e_max_m"], "window_s": m["lifted_window_s"]}
    for k in ("e_P_D", "e_F_D"):
        out[k] = m[f"{k}_rms_lifted"] if f"{k}_rms_lifted" in m else rms(e[k], w)
        out[f"{k}_max"] = float(np.nanmax(np.abs(e[k][w]))) if w.any() else None
    out["floor_P"] = rms(e["floor_P"], w)
    out["e_P"], out["e_F"] = m["e_P_rms_lifted"], m["e_F_rms_lifted"]
    out["saturated"] = float(r.signals["saturated"][w].mean()) if w.any() else None
    return out


def band_pass(n: int, f0: float, Q: float):
    """(A, B, C) of n second-order band-passes (w0/Q) s / (s^2 + (w0/Q) s + w0^2) in series (teleop_mj.laws.delay's
    damper), continuous time; states (x_i, y_i), output the last y."""
    w0 = 2 * math.pi * f0
    A, Bv, C = np.zeros((2 * n, 2 * n)), np.zeros(2 * n), np.zeros(2 * n)
    for i in range(n):
        A[2 * i, 2 * i + 1], A[2 * i + 1, 2 * i], A[2 * i + 1, 2 * i + 1] = 1.0, -w0 * w0, -w0 / Q
        if i:
            A[2 * i + 1, 2 * i - 1] = w0 / Q
    Bv[1], C[-1] = w0 / Q, 1.0
    return A, Bv, C


def ideal_loop(sc, T: float, B: float = 0.0, band=None, dt: float = 1e-4) -> np.ndarray:
    """The one-step matrix of the loop that e_P_D = 0 and e_F_D = -B w define (w = ds_m, or ds_m through
    band = (n, f0, Q) band-passes), linearised about the lifted state (both contacts closed; gravity and the
    operator's path dropped: they do not change stability), Euler at dt: the hand (eq. 4), the hand-master
    contact (eq. 2) with f_h imposed, the slave alpha s_s(t) = s_m(t - T) pressing the body through eq. (3),
    the body (eq. 5), f_e back after T. State: s_h, ds_h, s_m, s_e, ds_e, the band-passes', s_m and f_e over
    the last T / dt steps."""
    op, ct, M_e = sc.operator, sc.contact, sc.body.M_e
    al, be = sc.teleop.alpha, sc.teleop.beta
    Af, Bf, Cf = band_pass(*band) if band else (np.zeros((0, 0)), np.zeros(0), np.zeros(0))
    N, nf = int(round(T / dt)), Af.shape[0]
    n0 = 5 + nf
    n = n0 + 2 * N
    unit = np.eye(n)
    xh, vh, xm, xe, ve = unit[:5]
    zf = unit[5:n0]
    past_m = lambda i: unit[n0 + i - 1] if i >= 1 else xm  # s_m(k - i)
    past_f = lambda i: unit[n0 + N + i - 1]  # f_e(k - i)
    xs = past_m(N) / al
    vs = (past_m(N - 1) - past_m(N)) / dt / al
    fe = ct.D_e * (vs - ve) + ct.K_e * (xs - xe)
    Kx = ct.K_h * (xm - xh)
    if band:  # w from the band-passes' state: no feed-through
        fh = -be * past_f(N) - B * (Cf @ zf)
    else:  # f_h = -beta f_e(k - N) - B ds_m, ds_m = ds_h + (f_h - K_h (s_m - s_h)) / D_h
        fh = (-be * past_f(N) - B * (vh - Kx / ct.D_h)) / (1 + B / ct.D_h)
    vm = vh + (fh - Kx) / ct.D_h
    A = np.zeros((n, n))
    A[0], A[1] = xh + dt * vh, vh + dt * (-op.k_h * vh - op.b_h * xh + op.lambda_h * fh) / op.M_h
    A[2], A[3], A[4] = xm + dt * vm, xe + dt * ve, ve + dt * fe / M_e
    if nf:
        A[5:n0] = zf + dt * (Af @ zf + np.outer(Bf, vm))
    A[n0] = xm
    A[n0 + N] = fe
    for i in range(2, N + 1):
        A[n0 + i - 1], A[n0 + N + i - 1] = past_m(i - 1), past_f(i - 1)
    return A


def growth(sc, T: float, **kw) -> tuple[float, float]:
    """(growth rate [1/s], frequency [Hz]) of the ideal loop's least stable mode."""
    dt = kw.get("dt", 1e-4)
    ev = np.linalg.eigvals(ideal_loop(sc, T, **kw))
    s = np.log(ev[np.argmax(np.abs(ev))]) / dt
    return float(s.real), float(abs(s.imag) / (2 * math.pi))


def ideal_table(sc) -> None:
    from teleop_mj.control.endob_delay import B_DAMPED, BAND

    print("The loop e_P_D = 0, e_F_D = -B w (linearised, lifted): least stable mode, growth [1/s] @ [Hz]")
    cases = [(0.0, None), (50.0, None), (B_DAMPED, None), (BAND[0], BAND[1:])]
    dt = sc.sim.steps_per_control * sc.sim.dt  # the control period: the delays' whole steps
    print("| one-way delay | " + " | ".join(f"B = {B:g}" + (f", {b[0]} band-pass {b[1]:g} Hz Q {b[2]:g}" if b else "")
                                         for B, b in cases) + " |")
    print("|---" * (len(cases) + 1) + "|")
    for T in (0.001, 0.002, 0.003, 0.005, 0.01):
        cells = [growth(sc, T, B=B, band=b, dt=dt) for B, b in cases]
        print(f"| {T * 1e3:g} ms | " + " | ".join(f"{g:+.2f} @ {f:.1f}" for g, f in cells) + " |", flush=True)
    n = 1  # the longest delay, in whole control steps, at which the loop with both targets met is stable
    while growth(sc, (n + 1) * dt, dt=dt)[0] < 0:
        n += 1
    print(f"The loop with both targets met (B = 0) is stable up to {n} control steps one way ({n * dt * 1e3:g} ms)"
          f" and unstable from {n + 1} ({(n + 1) * dt * 1e3:g} ms).")


def fmt(v) -> str:
    return "-" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--delays", type=float, nargs="+", default=[0.0, 0.001, 0.01], help="one-way delays [s]")
    ap.add_argument("--controllers", nargs="+", default=["endob-applied", "endob-delay", DAMPED, BAND],
                    help="built-in names or plugin specs")
    ap.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    ap.add_argument("--ideal", action="store_true", help="only the ideal loop's growth rates (no runs)")
    a = ap.parse_args(argv)
    if a.ideal:
        ideal_table(tm.preset("lift"))
        return 0
    cols = ("lifts", "s_e_max", "window_s", "e_P_D", "e_P_D_max", "e_F_D", "e_F_D_max", "floor_P", "e_P", "e_F",
            "saturated")
    print(f"lift preset, {a.duration:g} s, the lifted window; bounds: RMS e_P_D <= {E_P_BOUND:g} m, RMS e_F_D <="
          f" {E_F_BOUND:g} N (one-way delays; floor_P = RMS |ds_m/dt| T_fwd, m)")
    print("| one-way delay | controller | " + " | ".join(cols) + " | bounds |")
    print("|---" * (len(cols) + 3) + "|")
    for d in a.delays:
        for c in a.controllers:
            sc = tm.preset("lift").replace({"channel.delay": d, "sim.duration": a.duration})
            r = tm.simulate(sc, c)
            x = row(r)
            ok = (x["lifts"] >= 1 and x["e_P_D"] is not None and x["e_P_D"] <= E_P_BOUND
                  and x["e_F_D"] <= E_F_BOUND)
            name = "wire" if d == 0 else f"{d * 1e3:g} ms"
            label = {DAMPED: "endob-delay, damped", BAND: "endob-delay, band-damped",
                     NO_FF: "endob-delay, no feed-forward"}.get(c, c)
            print(f"| {name} | {label} | " + " | ".join(fmt(x[k]) for k in cols) + f" | {'met' if ok else 'not met'} |",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
