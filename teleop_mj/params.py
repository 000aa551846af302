"""Parameters of a run: frozen dataclasses, validated when made, SI units.

Names follow the paper's symbols. Each field carries metadata (``unit``, ``doc``, ``check``): a
range rule that ``__post_init__`` enforces, so a bad value raises ValueError naming the parameter
and the allowed range. Variants are made with ``dataclasses.replace`` or, from the command line
and TOML files, with teleop_mj.scenario.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

# Range rules: name -> (predicate, text for the error message)
_CHECKS = {
    ">0": (lambda v: v > 0, "> 0"),
    ">=0": (lambda v: v >= 0, ">= 0"),
    "(0,1)": (lambda v: 0 < v < 1, "in the open interval (0, 1)"),
    ">=1": (lambda v: v >= 1, ">= 1"),
    "[0,1)": (lambda v: 0 <= v < 1, "in [0, 1)"),
    "odd>0": (lambda v: v > 0 and v % 2 == 1, "a positive odd integer"),
    "any": (lambda v: True, "finite"),
    "opt>=0": (lambda v: v >= 0, ">= 0 (or unset)"),
}


def param(default, unit: str, doc: str, check: str = "any", choices: tuple[str, ...] | None = None):
    """A dataclass field with the metadata the validator and `teleop-mj scenarios` read."""
    return field(default=default, metadata={"unit": unit, "doc": doc, "check": check, "choices": choices})


class Validated:
    """Mixin: validate every field against its metadata, then the class's own ``_check``."""

    SECTION = ""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            where = f"{self.SECTION}.{f.name}"
            choices = f.metadata.get("choices")
            if choices:
                if value not in choices:
                    raise ValueError(f"{where} = {value!r}: must be one of {', '.join(choices)}")
                continue
            if f.type == "bool":
                if not isinstance(value, bool):
                    raise ValueError(f"{where} = {value!r}: must be true or false")
                continue
            if f.type == "str":
                if not isinstance(value, str):
                    raise ValueError(f"{where} = {value!r}: must be a string")
                continue
            if value is None and f.metadata["check"].startswith("opt"):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{where} = {value!r}: must be a number")
            if f.type == "int" and not isinstance(value, int):
                raise ValueError(f"{where} = {value!r}: must be an integer")
            if not math.isfinite(value):
                raise ValueError(f"{where} = {value!r}: must be a finite number")
            ok, text = _CHECKS[f.metadata["check"]]
            if not ok(value):
                raise ValueError(f"{where} = {value!r}: must be {text}")
        self._check()

    def _check(self) -> None:
        """Cross-field rules of a section (override)."""


@dataclass(frozen=True)
class Sim(Validated):
    """Time base of a run."""

    SECTION = "sim"
    duration: float = param(10.0, "s", "simulated time", ">0")
    dt: float = param(1e-4, "s", "MuJoCo physics step", ">0")
    control_every: int = param(1, "steps", "controller period in physics steps (torques held between)", ">=1")
    control_dt: float = param(0.0, "s", "controller period in seconds, a whole multiple of dt (0: use control_every)",
                              ">=0")
    log_every: int = param(1, "steps", "log every N-th control step (decimation for long runs)", ">=1")
    compute_delay: int = param(0, "steps", "control steps between sensing and applying the torque, for every"
                               " controller: torques computed at control step j act from step j + compute_delay on"
                               " (the motors apply 0 before); 0 is the paper's loop", ">=0")
    engine: str = param("auto", "-", "the loop: compiled (numba, inside MuJoCo's step) where it covers the run, or"
                        " the Python loop (teleop_mj.engine says why in summary.json's engine)",
                        choices=("auto", "compiled", "python"))

    def _check(self) -> None:
        if self.dt > 1e-3:
            raise ValueError(f"sim.dt = {self.dt!r}: must be <= 1e-3 s (the contact stiffness K_h needs a fine step)")
        if self.duration / self.dt > 2e8:
            raise ValueError(f"sim.duration / sim.dt = {self.duration / self.dt:.3g} steps: must be <= 2e8")
        if self.control_dt > 0:
            if self.control_every != 1:
                raise ValueError(f"sim.control_dt = {self.control_dt!r} and sim.control_every = {self.control_every}:"
                                 " give one of the two")
            n = self.control_dt / self.dt
            if not n <= 2e8:  # more physics steps per control step than a run can have (inf included)
                raise ValueError(f"sim.control_dt = {self.control_dt!r}: at most 2e8 physics steps sim.dt = {self.dt!r}"
                                 " per control step; choose a shorter control period")
            if abs(n - round(n)) > 1e-9 * n or round(n) < 1:
                raise ValueError(f"sim.dt = {self.dt!r} is not a whole fraction of the control period sim.control_dt"
                                 f" = {self.control_dt!r}: choose dt = control_dt / N for a whole N >= 1")
        if self.duration < self.dt:
            raise ValueError(f"sim.duration = {self.duration!r}: must be at least one step sim.dt = {self.dt!r}")

    @property
    def steps_per_control(self) -> int:
        """Physics steps per control step: control_dt / dt when control_dt is set, else control_every."""
        return int(round(self.control_dt / self.dt)) if self.control_dt > 0 else self.control_every


@dataclass(frozen=True)
class Teleop(Validated):
    """Scaling of eq. (7) and the torque limit of Sect. 4.1."""

    SECTION = "teleop"
    alpha: float = param(0.2, "-", "motion scale: e_P = s_m - alpha s_s", ">0")
    beta: float = param(0.04, "-", "force scale: e_F = f_h + beta f_e", ">0")
    tau_max: float = param(500.0, "N m", "torque limit |tau_m|, |tau_s| <= tau_max", ">0")


@dataclass(frozen=True)
class Operator(Validated):
    """Operator hand, eq. (4), and its desired path s_h^r (Sect. 4.1)."""

    SECTION = "operator"
    M_h: float = param(0.2525, "kg", "hand mass", ">0")
    k_h: float = param(10.1, "N s/m", "hand damping toward the desired path", ">=0")
    b_h: float = param(101.0, "N/m", "hand stiffness toward the desired path", ">0")
    lambda_h: float = param(0.5, "-", "force feedback coefficient, f_h^H = (1 + lambda_h) f_h", ">=0")
    s_ref_amp: float = param(0.2, "m", "amplitude of s_h^r = A (1 - e^-t), A (1 - e^(t - 2 t_turn))", ">=0")
    t_turn: float = param(5.0, "s", "time the desired path turns back down (one cycle lasts 2 t_turn)", ">0")
    cycles: int = param(1, "-", "how many times the desired path repeats (then it rests at 0)", ">=1")
    # excitation added to s_h^r (teleop_mj.physics.operator.Excitation), for transparency measurements
    excitation: str = param("none", "-", "signal added to the desired path: none, a Schroeder-phased multisine on"
                            " the harmonics of exc_f_lo up to exc_f_hi (equal velocity per line), or a linear"
                            " chirp exc_f_lo -> exc_f_hi",
                            choices=("none", "multisine", "chirp"))
    exc_f_lo: float = param(1.0, "Hz", "lowest excitation frequency (multisine: also the line spacing, period"
                            " 1 / exc_f_lo)", ">0")
    exc_f_hi: float = param(10.0, "Hz", "highest excitation frequency", ">0")
    exc_amp: float = param(0.002, "m", "peak of the excitation (multisine: of its whole sum; chirp: its amplitude)",
                           ">=0")
    exc_t0: float = param(0.0, "s", "time the excitation starts (faded in over exc_fade)", ">=0")
    exc_fade: float = param(0.5, "s", "fade-in (chirp: and fade-out) time of the excitation", ">=0")
    exc_sweep: float = param(10.0, "s", "chirp: duration of the sweep (then the excitation rests at 0)", ">0")

    def _check(self) -> None:
        if self.excitation == "none":
            return
        if not self.exc_f_hi > self.exc_f_lo:
            raise ValueError(f"operator.exc_f_hi = {self.exc_f_hi!r}: must be > operator.exc_f_lo = {self.exc_f_lo!r}")
        if self.excitation == "multisine" and self.exc_f_hi / self.exc_f_lo > 1000:
            raise ValueError(f"operator.exc_f_hi / operator.exc_f_lo = {self.exc_f_hi / self.exc_f_lo:g}: a multisine"
                             " has one line per multiple of exc_f_lo; keep it <= 1000 lines (raise exc_f_lo)")
        if self.excitation == "chirp" and 2 * self.exc_fade >= self.exc_sweep:
            raise ValueError(f"operator.exc_fade = {self.exc_fade!r}: the chirp fades in and out within its sweep;"
                             f" need 2 exc_fade < operator.exc_sweep = {self.exc_sweep!r}")


@dataclass(frozen=True)
class Body(Validated):
    """Lifted body (environment), eq. (5)."""

    SECTION = "body"
    M_e: float = param(80.0, "kg", "mass of the lifted body", ">0")
    g: float = param(9.81, "m/s^2", "gravitational acceleration", ">=0")
    floor_timeconst: float = param(1e-3, "s", "MuJoCo solref time constant of the floor contact (>= 2 dt)", ">0")


@dataclass(frozen=True)
class Contact(Validated):
    """True contact law of eq. (2) (Sect. 4.1: D_h = 1.1 D_hn, K_h = 0.95 K_hn, D_e = 0.9 D_en, K_e = 1.1 K_en)."""

    SECTION = "contact"
    D_h: float = param(1.1 * 25.882, "N s/m", "hand-master contact damping", ">=0")
    K_h: float = param(0.95 * 28683.0, "N/m", "hand-master contact stiffness", ">0")
    D_e: float = param(0.9 * 20.0, "N s/m", "slave-body contact damping", ">=0")
    K_e: float = param(1.1 * 30000.0, "N/m", "slave-body contact stiffness", ">0")


@dataclass(frozen=True)
class Plant(Validated):
    """True lever dynamics of Sect. 4.1 as multiples of the nominal model, and the contact kinematics.

    a_m = a_mn (1 + da_m cos(pi t)), b_m = b_mn (1 + db_m sin(pi t)), g_m = g_mn (1 + dg_m sin q_m),
    a_s = a_sn (1 + da_s cos(pi t)), b_s = b_sn (1 + db_s cos(2 pi t)), g_s = g_sn (1 + dg_s sin q_s),
    tau_mext = tau_sext = tau_ext sin(2 pi t).
    """

    SECTION = "plant"
    da_m: float = param(0.1, "-", "master inertia perturbation", ">=0")
    db_m: float = param(-0.1, "-", "master Coriolis perturbation")
    dg_m: float = param(0.1, "-", "master gravity perturbation")
    da_s: float = param(0.2, "-", "slave inertia perturbation", ">=0")
    db_s: float = param(0.1, "-", "slave Coriolis perturbation")
    dg_s: float = param(0.1, "-", "slave gravity perturbation")
    tau_ext: float = param(0.1, "N m", "amplitude of the external torques tau_mext, tau_sext")
    kinematics: str = param("geometric", "-", "contact from MuJoCo geometry, or the paper's s = l q",
                            choices=("geometric", "ideal"))

    def _check(self) -> None:
        for name in ("da_m", "da_s"):
            if getattr(self, name) >= 1:
                raise ValueError(f"plant.{name} = {getattr(self, name)!r}: must be < 1 (inertia stays positive)")


@dataclass(frozen=True)
class Nominal(Validated):
    """Nominal model the controller knows (Sect. 2, 4.1): b_n = b_q q + b_dq dq; tau_ext unknown (0)."""

    SECTION = "nominal"
    a_mn: float = param(5.0, "kg m^2", "master inertia", ">0")
    b_mn_q: float = param(-16.0, "N m/rad", "master b_mn coefficient of q_m")
    b_mn_dq: float = param(-8.0, "N m s/rad", "master b_mn coefficient of dq_m")
    g_mn: float = param(0.5, "N m", "master gravity torque")
    a_sn: float = param(10.0, "kg m^2", "slave inertia", ">0")
    b_sn_q: float = param(-10.0, "N m/rad", "slave b_sn coefficient of q_s")
    b_sn_dq: float = param(-4.0, "N m s/rad", "slave b_sn coefficient of dq_s")
    g_sn: float = param(0.5, "N m", "slave gravity torque")
    D_hn: float = param(25.882, "N s/m", "hand-master contact damping", ">0")
    K_hn: float = param(28683.0, "N/m", "hand-master contact stiffness", ">0")
    D_en: float = param(20.0, "N s/m", "slave-body contact damping", ">0")
    K_en: float = param(30000.0, "N/m", "slave-body contact stiffness", ">0")
    kinematics: str = param("linear", "-", "the controller's kinematic map in eqs. (7), (10)-(14): the paper's"
                            " s = l q, or the lever's s = l sin q with Jacobian l cos q (the plant's own geometry is"
                            " plant.kinematics)", choices=("linear", "sine"))


@dataclass(frozen=True)
class TSM(Validated):
    """Continuous terminal sliding mode, eqs. (26)-(28); gamma = gamma_p / gamma_q."""

    SECTION = "tsm"
    gamma_p: int = param(5, "-", "numerator p of gamma = p/q (odd, q < p < 2q)", "odd>0")
    gamma_q: int = param(3, "-", "denominator q of gamma = p/q (odd)", "odd>0")
    c_1: float = param(5.0, "-", "sliding manifold gain c_1", ">0")
    eta_1: float = param(10.0, "-", "position TSM gain eta_1", ">0")
    rho_1: float = param(0.5, "-", "position TSM exponent rho_1", "(0,1)")
    K_P: float = param(10.0, "1/s^2", "position linear gain K_P", ">0")
    eta_2: float = param(50.0, "-", "force TSM gain eta_2", ">0")
    rho_2: float = param(0.5, "-", "force TSM exponent rho_2", "(0,1)")
    K_F: float = param(20.0, "1/s", "force linear gain K_F", ">0")
    T_eF: float = param(0.0, "s", "time constant of a first-order low-pass on e_F in the force loop's feedback"
                        " terms (eta_2, K_F of eq. 28; the observer still sees e_F), restarted at e_F at contact"
                        " onset; 0: off, the paper's law", ">=0")

    def _check(self) -> None:
        p, q = self.gamma_p, self.gamma_q
        if not q < p < 2 * q:
            raise ValueError(f"tsm.gamma_p / tsm.gamma_q = {p}/{q}: need q < p < 2q (1 < gamma < 2), e.g. 5/3")

    @property
    def gamma(self) -> float:
        return self.gamma_p / self.gamma_q


@dataclass(frozen=True)
class Observer(Validated):
    """ENDOB, eqs. (19)-(20): gains l^i = C(r, i) o^i, the coefficients of (s + o)^r (Hurwitz for o > 0)."""

    SECTION = "observer"
    r: int = param(3, "-", "Taylor order of the ENDOB (the `endob` method; `ndob` is r = 1)", ">=1")
    o_P: float = param(100.0, "rad/s", "position observer pole o_P", ">0")
    o_F: float = param(200.0, "rad/s", "force observer pole o_F", ">0")

    def _check(self) -> None:
        if self.r > 8:
            raise ValueError(f"observer.r = {self.r}: must be <= 8 (higher orders are numerically ill-conditioned)")


@dataclass(frozen=True)
class Sensors(Validated):
    """Measurement noise (white, Gaussian, from the run's seed); 0 is the paper's ideal sensors."""

    SECTION = "sensors"
    q_noise: float = param(0.0, "rad", "encoder noise std on q_m, q_s", ">=0")
    dq_noise: float = param(0.0, "rad/s", "velocity noise std on dq_m, dq_s", ">=0")
    f_noise: float = param(0.0, "N", "force sensor noise std on f_h, f_e", ">=0")


@dataclass(frozen=True)
class Channel(Validated):
    """The network between the two sites (teleop_mj.network.channel): all zero is a wire of zero length.

    A packet's delay is rounded up to whole control steps. Jitter is uniform on [0, jitter] per packet;
    losses are independent per packet. Everything random comes from the run's seed.
    """

    SECTION = "channel"
    delay: float = param(0.0, "s", "one-way delay master -> slave", ">=0")
    delay_back: float | None = param(None, "s", "one-way delay slave -> master (unset: the same as channel.delay)",
                                     "opt>=0")
    jitter: float = param(0.0, "s", "random extra delay per packet, uniform on [0, jitter]", ">=0")
    loss: float = param(0.0, "-", "probability that a packet is lost", "[0,1)")
    rate_hz: float = param(0.0, "Hz", "packet rate, a whole fraction of the control rate (0: the control rate)", ">=0")
    trace: str = param("", "-", "a live session's trace.npz (teleop_mj.live): every packet's delay in whole control"
                       " steps, or its loss, replayed instead of delay, jitter and loss (\"\": none)")

    def _check(self) -> None:
        if self.trace and (self.delay or self.back or self.jitter or self.loss):
            raise ValueError(f"channel.trace = {self.trace!r} with channel.delay, delay_back, jitter or loss set: the"
                             " trace gives every packet's delay and loss; set those keys to 0")

    @property
    def back(self) -> float:
        """The slave -> master delay [s]."""
        return self.delay if self.delay_back is None else self.delay_back

    @property
    def is_wire(self) -> bool:
        """No delay, jitter or loss, a packet every control step."""
        return (self.delay == 0 and self.back == 0 and self.jitter == 0 and self.loss == 0 and self.rate_hz == 0
                and not self.trace)


@dataclass(frozen=True)
class Passivity(Validated):
    """Time-domain passivity (TDPA, teleop_mj.network.passivity) on the channel's power ports."""

    SECTION = "passivity"
    tdpa: bool = param(False, "-", "passivity observers and controllers at both ports of the channel")
    a_max: float = param(0.0, "-", "impedance controller's largest damping a, in units of m_tip / T (0: no cap;"
                         " 1 stops the tip in one step; a persistent explicit damper is unstable above 2)", ">=0")
    drift_comp: bool = param(False, "-", "position-drift compensation at the pp / pf slave's admittance port"
                             " (energy-bounded, docs/network.md): surplus port energy pulls the command back to the master's")
    drift_tau: float = param(0.01, "s", "time constant of the drift compensation's pull (with drift_comp)", ">0")

    def _check(self) -> None:
        if self.a_max != 0 and self.a_max >= 2:
            raise ValueError(f"passivity.a_max = {self.a_max:g}: must be below 2 (m_tip / T): a larger explicit"
                             " damper flips the tip's velocity every control step; 0 lifts the cap")


@dataclass(frozen=True)
class Coupling(Validated):
    """Gains of the classic architectures pp, pf, 4ch, wave (teleop_mj.control.architectures), tip coordinates.

    Defaults for the nominal levers (tip masses a_mn / l_m^2 = 20 kg, a_sn / l_s^2 = 40 kg) at 1e-4 s.
    """

    SECTION = "coupling"
    K_s: float = param(36000.0, "N/m", "slave PD stiffness: m_s w^2, w = 30 rad/s", ">=0")
    D_s: float = param(2400.0, "N s/m", "slave PD damping: 2 m_s w (critical)", ">=0")
    K_m: float = param(18000.0, "N/m", "4ch master PD stiffness C_m: m_m w^2", ">=0")
    D_m: float = param(1200.0, "N s/m", "4ch master PD damping: 2 m_m w", ">=0")
    B_m: float = param(150.0, "N s/m", "master local damper (about critical for the operator's hand mode)", ">=0")
    k_ff: float = param(1.0, "-", "fraction of the slave's measured f_e fed forward (pf, wave)", ">=0")
    C_2: float = param(1.0, "-", "4ch weight of the remote f_e at the master (C_6 = C_2 - 1)", ">=0")
    C_3: float = param(1.0, "-", "4ch weight of the remote hand force at the slave (C_5 = C_3 - 1)", ">=0")
    z: float = param(0.0, "-", "4ch scale of the remote-acceleration terms Z_m, Z_s (0: dropped)", ">=0")
    a_filter: float = param(2e-3, "s", "4ch low-pass time constant on the remote accelerations", ">=0")
    dv_max: float = param(0.0, "m/s", "TDPA admittance controller's largest velocity correction (master scale;"
                          " 0: no cap)", ">=0")


@dataclass(frozen=True)
class Wave(Validated):
    """Wave variables (Niemeyer and Slotine) of the `wave` architecture (teleop_mj.network.wave)."""

    SECTION = "wave"
    b: float = param(500.0, "N s/m", "wave impedance b (master scale), about the slave PD's beta D_s / alpha", ">0")


SECTIONS: dict[str, type] = {
    cls.SECTION: cls for cls in (Sim, Teleop, Operator, Body, Contact, Plant, Nominal, TSM, Observer, Sensors,
                                 Channel, Passivity, Coupling, Wave)
}
