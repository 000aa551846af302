"""One result object per run: time plus named signals, all of one length (one sample per control step).

Signals (SI units; s_* in m, f_* in N, tau_* in N m, u_P in m/s^2, u_F in N/s):

    t, s_h, s_h_ref, s_m, s_s, s_e, f_h, f_e, e_P, de_P, e_F, u_P, u_F, tau_m, tau_s,
    d_P, d_P_hat, d_F, d_F_hat, contact_h, contact_e, saturated (0/1), q_m, dq_m, q_s, dq_s, ds_e,
    s_m_tip, s_s_tip, e_P_tip, and tau_m_applied, tau_s_applied.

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
contacts hold (eq. 12 holds only then).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from teleop_mj.control.nominal import NominalModel

# columns of the per-step log written by teleop_mj.engine.python
LOG_COLUMNS = ("t", "s_h", "s_h_ref", "q_m", "dq_m", "q_s", "dq_s", "s_e", "ds_e", "f_h", "f_e",
               "u_P", "u_F", "tau_m", "tau_s", "d_P_hat", "d_F_hat", "contact_h", "contact_e", "saturated",
               "tau_m_applied", "tau_s_applied")

# the next control step's values, appended to each logged row (forward differences under decimation)
NEXT_COLUMNS = ("dq_m_next", "dq_s_next", "f_h_next", "f_e_next", "q_m_next", "q_s_next")

SIGNALS = ("t", "s_h", "s_h_ref", "s_m", "s_s", "s_e", "f_h", "f_e", "e_P", "de_P", "e_F", "u_P", "u_F",
           "tau_m", "tau_s", "d_P", "d_P_hat", "d_F", "d_F_hat", "contact_h", "contact_e", "saturated",
           "q_m", "dq_m", "q_s", "dq_s", "ds_e", "s_m_tip", "s_s_tip", "e_P_tip", "tau_m_applied", "tau_s_applied")

FLAGS = ("contact_h", "contact_e", "saturated")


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
    def t(self) -> np.ndarray:
        return self.signals["t"]

    def qpos(self, index=slice(None)) -> np.ndarray:
        """MuJoCo qpos (master_hinge, hand_slide, slave_hinge, body_slide) of the logged samples, (n, 4)."""
        s = self.signals
        return np.stack([s["q_m"][index], s["s_h"][index], s["q_s"][index], s["s_e"][index] + self.s_e0], axis=-1)

    def sample_at(self, times) -> np.ndarray:
        """Indices of the logged samples at (the latest sample not after) the given times."""
        idx = np.searchsorted(self.t, np.asarray(times) + 1e-12, side="right") - 1
        return np.clip(idx, 0, len(self.t) - 1)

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
    def load(cls, folder: Path) -> "Result":
        """A finished run back from its folder (timeseries.npz + summary.json)."""
        import json

        from teleop_mj.scenario import Scenario

        folder = Path(folder)
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        with np.load(folder / "timeseries.npz") as npz:
            # a result saved before the applied torques were logged: they were the computed ones
            signals = {k: npz[k if k in npz.files else k.removesuffix("_applied")].astype(np.float64)
                       for k in SIGNALS}
            network = tuple(k for k in npz.files if k not in SIGNALS)
            signals.update({k: npz[k].astype(np.float64) for k in network})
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
        """timeseries.npz: float64 signals, with contact_h, contact_e, saturated as 0/1 uint8."""
        names = SIGNALS + self.network
        np.savez(path, **{k: (self.signals[k].astype(np.uint8) if k in FLAGS else self.signals[k]) for k in names})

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
    f_1n, f_2n = md.f_n(q_m, raw["dq_m"], q_s, raw["dq_s"], raw["f_h"], raw["f_e"])
    u_P_applied, u_F_applied = md.virtual(raw["tau_m_applied"], raw["tau_s_applied"], q_m, q_s)
    e_F_next = raw["f_h_next"] + beta * raw["f_e_next"]
    s["d_P"] = (de_P_next - s["de_P"]) / control_dt - u_P_applied - f_1n
    both = (raw["contact_h"] > 0) & (raw["contact_e"] > 0)
    s["d_F"] = np.where(both, (e_F_next - s["e_F"]) / control_dt - u_F_applied - f_2n, 0.0)
    return {k: s[k] for k in SIGNALS}
