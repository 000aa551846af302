"""The classic bilateral architectures as site halves (teleop_mj.control.sites): pp, pf, 4ch, wave.

Their equations (coordinates, channel units, what each half sends and does, its port for TDPA) are
laws, written once in teleop_mj.laws.architectures, whose docstring is the reference; the compiled
engine runs the same functions (teleop_mj.control.tdpa_blocks). The classes here hold a half's
constants and state and call them: the fields of a half's state (F_c, drift, x_sd, ...) read as
attributes. ``make_sites`` wraps both halves in their TDPA ports (teleop_mj.network.passivity).
"""

from __future__ import annotations

import math

from teleop_mj.laws import architectures as law
from teleop_mj.network.passivity import TDPA
from teleop_mj.network.wave import check_impedance
from teleop_mj.params import Coupling, Nominal, Wave

ARCHITECTURES = {
    "pp": "position-position: a PD spring between s_m / alpha and s_s at the slave, its force x beta to the master",
    "pf": "position-force: the slave PD-tracks s_m / alpha, the master displays -beta f_e as measured",
    "4ch": "Lawrence's four channels (C1..C6) with the transparent choice, local PD C_m, C_s",
    "wave": "position-force over wave variables (Niemeyer-Slotine), wave impedance wave.b",
}


class _Half:
    """A half of kind KIND (teleop_mj.laws.architectures: its STATE and KIND_send, KIND_port, KIND_step),
    with its side's constants ``c``; ``RX`` floats are the other side's payload before TDPA's E_in."""

    PORT_KIND = "impedance"

    def __init__(self, side: str, *, l_m: float, l_s: float, alpha: float, beta: float, period: float,
                 tau_max: float, nominal: Nominal, gains: Coupling, b: float):
        self.side, self.alpha, self.beta, self.T, self.tau_max, self.g = side, alpha, beta, period, tau_max, gains
        self.c = c = law.constants(side, l_m=l_m, l_s=l_s, alpha=alpha, beta=beta, period=period, tau_max=tau_max,
                                   nominal=nominal, gains=gains, b=b)
        self.l, self.m_tip = c.l, c.m_tip  # m; kg: nominal tip mass
        self.a_n = nominal.a_mn if side == "master" else nominal.a_sn
        scale = 1.0 if side == "master" else beta / alpha  # channel force per tip force
        # TDPA caps in channel units: a = m_tip / T stops the tip in one step (make_sites scales it by
        # passivity.a_max; an explicit damper flips the velocity above 2 m_tip / T); dv_max = 0 is no cap
        self.A_MAX = scale * self.m_tip / period
        self.DV_MAX = gains.dv_max if gains.dv_max > 0 else math.inf
        self._send, self._port, self._step = (getattr(law, f"{self.KIND}_{x}") for x in ("send", "port", "step"))
        self._rx0 = (0.0,) * self.RX
        self.reset()

    def reset(self) -> None:
        self.s = law.zero(self.STATE)

    def __getattr__(self, name):  # the state's fields: F_c, saturated, drift, ...
        s = self.__dict__.get("s")
        if s is not None and name in s._fields:
            return getattr(s, name)
        raise AttributeError(name)

    def send(self, local) -> tuple:
        payload, self.s = self._send(self.c, self.s, local.q, local.dq, local.f)
        return payload

    def port(self, local, remote):
        have = remote is not None
        p_in, p_out, F, v, self.s = self._port(self.c, self.s, local.q, local.dq, local.f, have,
                                               remote if have else self._rx0)
        return p_in, p_out, F, v

    def step(self, local, remote, pc: float = 0.0, dv_drift: float = 0.0) -> float:
        have = remote is not None
        tau, self.s = self._step(self.c, self.s, local.q, local.dq, local.f, have, remote if have else self._rx0,
                                 pc, dv_drift)
        return tau

    def free_torque(self, local, remote, pc: float, dv_drift: float = 0.0) -> float:
        """Its step's torque before the clip, the state left as it is (TDPA's book: what the motor applies)."""
        have = remote is not None
        return self._step(law.unlimited(self.c), self.s, local.q, local.dq, local.f, have,
                          remote if have else self._rx0, pc, dv_drift)[0]

    def log_values(self) -> tuple:
        return (self.s.F_c,)


class ForceMaster(_Half):
    """pf / pp master: sends (s_m, ds_m), feels -beta x the force received (f_e for pf, f_c for pp)."""

    KIND, STATE, RX = "fm", law.ForceMaster, 1
    PAYLOAD = ("s_m", "ds_m")
    LOG = ("F_c_m",)


class _TrackingSlave(_Half):
    """pf / pp slave: PD-tracks the master's position / alpha, plus the TDPA drift; admittance port."""

    STATE, RX = law.Tracking, 2
    PORT_KIND = "admittance"
    LOG = ("F_c_s", "drift_s")

    def log_values(self) -> tuple:
        return (self.s.F_c, self.s.drift)


class PFSlave(_TrackingSlave):
    KIND = "pf_slave"
    PAYLOAD = ("f_e",)


class PPSlave(_TrackingSlave):
    KIND = "pp_slave"
    PAYLOAD = ("f_c",)


class _FourChannel(_Half):
    """4ch half: sends (position, velocity, force sensor); Lawrence's channels on the received ones.

    ``port`` (called by TDPA before ``step``) computes the step's controller force once; ``step`` uses it.
    """

    STATE, RX = law.FourChannel, 3

    def reset(self) -> None:
        super().reset()
        self._pending = False  # port() computed this step's controller force

    def port(self, local, remote):
        self._pending = True
        return super().port(local, remote)

    def step(self, local, remote, pc: float = 0.0, dv_drift: float = 0.0) -> float:
        if not self._pending:
            super().port(local, remote)
        self._pending = False
        return super().step(local, remote, pc, dv_drift)


class FourChannelMaster(_FourChannel):
    KIND = "four_master"
    PAYLOAD = ("s_m", "ds_m", "f_h")
    LOG = ("F_c_m",)


class FourChannelSlave(_FourChannel):
    KIND = "four_slave"
    PAYLOAD = ("s_s", "ds_s", "f_e")
    LOG = ("F_c_s",)


class WaveMaster(_Half):
    """wave master: sends u, feels F = b ds_m - sqrt(2 b) w (w received by the previous step)."""

    KIND, STATE, RX = "wave_master", law.WaveMaster, 1
    PAYLOAD = ("u",)
    LOG = ("F_c_m",)


class WaveSlave(_Half):
    """wave slave: its controller force F_s is the load the channel moves; sends w, tracks v_sd."""

    KIND, STATE, RX = "wave_slave", law.WaveSlave, 1
    PAYLOAD = ("w",)
    LOG = ("F_c_s",)
    PORT_KIND = "admittance"


_HALVES = {"pp": (ForceMaster, PPSlave), "pf": (ForceMaster, PFSlave),
           "4ch": (FourChannelMaster, FourChannelSlave), "wave": (WaveMaster, WaveSlave)}
PAPER_METHODS = ("endob", "ndob", "baseline")


def make_sites(name: str, gains: Coupling | None = None, *, b: float = Wave().b, l_m: float, l_s: float, alpha: float,
               beta: float, period: float, tau_max: float, nominal: Nominal, tdpa: bool = False, observe: bool = True,
               a_max: float = 0.0, drift_tau: float = 0.0):
    """(master half, slave half) of architecture ``name`` (``ARCHITECTURES``), for TwoSites: ``gains`` the
    scenario's [coupling] (teleop_mj.params.Coupling, its defaults when None), ``b`` its wave.b [N s/m].

    ``observe``: wrap both halves in passivity observers (E_in, E_out, W logged; E_net in TwoSites);
    ``tdpa``: let their passivity controllers act too. The paper's methods have no power port.
    ``a_max``: the impedance controllers' cap in units of m_tip / T (0: none; passivity.a_max);
    ``drift_tau`` > 0: drift compensation at the slave's admittance port (pp, pf; passivity.drift_comp).
    """
    if name in PAPER_METHODS:
        if tdpa:
            raise ValueError(f"passivity.tdpa = true with controller {name!r}: the paper's method sends"
                             " states, not a force-velocity pair, so TDPA has no port to watch; set"
                             f" passivity.tdpa = false or choose one of {', '.join(ARCHITECTURES)}")
        raise ValueError(f"controller {name!r} is one of the paper's methods: build it with"
                         " teleop_mj.control.sites.PaperSite, not make_sites")
    if name not in _HALVES:
        raise ValueError(f"unknown architecture {name!r}: choose one of {', '.join(ARCHITECTURES)}")
    gains = gains if gains is not None else Coupling()
    kw = dict(l_m=l_m, l_s=l_s, alpha=alpha, beta=beta, period=period, tau_max=tau_max, nominal=nominal,
              gains=gains, b=check_impedance(b))
    M, S = _HALVES[name]
    master, slave = M("master", **kw), S("slave", **kw)
    if drift_tau > 0 and name not in ("pp", "pf"):
        raise ValueError(f"passivity.drift_comp = true with controller {name!r}: only the pp and pf slaves track"
                         " the master's position, which drift compensation returns them to; set"
                         " passivity.drift_comp = false")
    if drift_tau > 0 and not tdpa:
        raise ValueError("passivity.drift_comp = true needs passivity.tdpa = true (it compensates TDPA's drift)")
    if observe or tdpa:
        caps = [h.A_MAX * a_max if a_max > 0 else math.inf for h in (master, slave)]
        master = TDPA(master, period=period, act=tdpa, a_max=caps[0])
        slave = TDPA(slave, period=period, act=tdpa, a_max=caps[1], drift_tau=drift_tau)
    return master, slave
