"""Exact checks of the network layer: received samples, ages, TDPA's caps and its action inside each half, spectra.

Each test compares what crosses the channel or leaves a half (a packet, an age, a torque, an energy) with
its closed form, step by step, so that a single wrong sign, step or bin fails it (issue 13: planted bugs).
"""

import math

import numpy as np
import pytest

from teleop_mj.analysis.spectra import welch
from teleop_mj.control.architectures import make_sites
from teleop_mj.params import Coupling
from teleop_mj.network.channel import links
from teleop_mj.control.sites import LocalReading, PaperSite, TwoSites
from teleop_mj.measurement import Measurement
from teleop_mj.network.channel import Link
from teleop_mj.params import Nominal
from teleop_mj.scenario import preset

T = 1e-3


class Draws:
    """A stand-in for the link's generator: packet k's jitter fraction and loss number are chosen, not drawn."""

    def __init__(self, jitter_frac, loss_u):
        self.pairs = np.column_stack([jitter_frac, loss_u])

    def random(self, shape):
        n = shape[0]
        return np.resize(self.pairs, (n, 2))  # the pattern repeats, block after block


def _held(link, n, every=1):
    """Push step j's index at every step j; (payload held, age, arrived) at each step."""
    out = []
    for j in range(n):
        link.push(j, j * T, (float(j),))
        p = link.pull(j)
        out.append((None if p is None else p.payload[0], link.age(j), link.arrived))
    return out


# ------------------------------------------------------------------ the channel, sample by sample


def test_fractional_delay_with_jitter_delivers_each_packet_at_its_exact_step():
    """delay 2.4 steps, jitter up to 2 steps: packet k arrives at k + ceil(2.4 + 2 x_k), x_k its jitter fraction;
    it is lost where its loss number is below 0.25. The receiver holds the newest packet arrived so far."""
    x = np.array([0.0, 0.05, 0.28, 0.31, 0.9, 0.05, 0.55, 0.82, 0.1, 0.02, 0.6, 0.45])  # none on a step boundary
    u_loss = np.array([0.9, 0.5, 0.1, 0.8, 0.7, 0.3, 0.6, 0.2, 0.95, 0.4, 0.5, 0.6])
    link = Link(delay=2.4 * T, jitter=2 * T, loss=0.25, every=1, period=T, rng=Draws(x, u_loss))
    n = 60
    got = _held(link, n)
    xs, lost = np.resize(x, n), np.resize(u_loss, n) < 0.25
    arrival = {k: k + math.ceil(2.4 + 2 * xs[k]) for k in range(n) if not lost[k]}
    newest, kept = None, []
    for j in range(n):
        came = sorted(k for k, a in arrival.items() if a == j)
        fresh = [k for k in came if newest is None or k > newest]
        if fresh:
            newest = fresh[-1]
            kept += [k for k in fresh]
        assert got[j][0] == (None if newest is None else float(newest)), j
        assert got[j][2] == bool(fresh), j
        if newest is not None:
            assert got[j][1] == pytest.approx((j - newest) * T, abs=1e-15), j
    assert link.lost == lost.sum() and link.sent == n
    kept_delays = sorted((arrival[k] - k) * T for k in kept)
    assert sorted(link.delays) == pytest.approx(kept_delays, abs=1e-15)
    late = sum(1 for k in arrival if k not in kept and arrival[k] < n)
    assert late > 0 and link.dropped_late == late


def test_a_packet_every_third_step_has_exact_ages():
    """rate = control rate / 3, delay 2 steps: packet sent at 3i arrives at 3i + 2 and is held till 3i + 5."""
    link = Link(delay=2 * T, jitter=0.0, loss=0.0, every=3, period=T)
    got = _held(link, 20)
    for j, (held, age, arrived) in enumerate(got):
        if j < 2:
            assert held is None and math.isnan(age)
            continue
        sent = 3 * ((j - 2) // 3)
        assert held == float(sent) and age == pytest.approx((j - sent) * T, abs=1e-15), j
        assert arrived == ((j - 2) % 3 == 0), j
    assert link.sent == 7 and link.delays == pytest.approx([2 * T] * 6, abs=1e-15)


def test_loss_does_not_shift_the_age_at_a_lower_rate():
    """every 2nd step, no delay, packets 1 and 2 (steps 2, 4) lost: the held one is step 0's until step 6."""
    link = Link(delay=0.0, jitter=0.0, loss=0.5, every=2, period=T, rng=Draws([0.0] * 4, [0.9, 0.1, 0.1, 0.9]))
    got = _held(link, 8)
    assert [g[0] for g in got] == [0.0] * 6 + [6.0] * 2
    assert [round(g[1] / T) for g in got] == [0, 1, 2, 3, 4, 5, 0, 1]


class _Echo:
    """A site half that sends its encoder reading and applies no torque."""

    def __init__(self, side):
        self.side, self.PAYLOAD = side, (f"x_{side[0]}",)

    def reset(self):
        self.saturated = 0.0

    def send(self, local):
        return (local.q,)

    def step(self, local, remote):
        return 0.0


def _newest(j, delay, every, lost=()):
    """The step whose packet a link of ``delay`` steps holds at step j (None before the first)."""
    sent = [s for s in range(0, j + 1, every) if s + delay <= j and s not in lost]
    return sent[-1] if sent else None


def test_two_sites_log_each_links_age_payload_and_loss_on_its_own_column():
    """forward 2 steps (loses packets 3 and 9: steps 9, 27), backward 5 steps, a packet every 3rd step: the
    master's columns show the backward link's age and payload, the slave's the forward link's; lost_ms is the
    forward link's loss."""
    fwd = Link(delay=2 * T, jitter=0.0, loss=0.5, every=3, period=T,
               rng=Draws([0.0] * 6, [0.9, 0.9, 0.9, 0.1, 0.9, 0.9]))
    back = Link(delay=5 * T, jitter=0.0, loss=0.0, every=3, period=T)
    ts = TwoSites(_Echo("master"), _Echo("slave"), forward=fwd, backward=back, name="echo")
    col = {c: i for i, c in enumerate(ts.NETWORK_COLUMNS)}
    m = Measurement()
    for j in range(30):
        m.t, m.q_m, m.q_s = j * T, float(j), float(-j)
        ts.step(m)
        row = ts.network_row()
        for age, rx, sent, sign in (("rx_age_m", "x_s_rx", _newest(j, 5, 3), -1.0),
                                    ("rx_age_s", "x_m_rx", _newest(j, 2, 3, lost=(9, 27)), 1.0)):
            if sent is None:
                assert math.isnan(row[col[age]]) and math.isnan(row[col[rx]]), (j, age)
            else:
                assert row[col[age]] == pytest.approx((j - sent) * T, abs=1e-15), (j, age)
                assert row[col[rx]] == sign * sent, (j, rx)
        assert row[col["lost_ms"]] == (1.0 if j in (9, 27) else 0.0) and row[col["lost_sm"]] == 0.0, j


def test_scenario_links_use_each_direction_s_delay_and_their_own_random_streams():
    sc = preset("lift").replace({"channel.delay": 2e-3, "channel.delay_back": 5e-3, "channel.loss": 0.5})
    fwd, back = links(sc, period=T, seed=7)
    lost = {"f": [], "b": []}
    for j in range(300):
        fwd.push(j, j * T, (float(j),))
        back.push(j, j * T, (float(j),))
        lost["f"].append(fwd.lost_now)
        lost["b"].append(back.lost_now)
        pf, pb = fwd.pull(j), back.pull(j)
        if fwd.arrived:
            assert pf.payload[0] == j - 2, j  # 2 ms forward
        if back.arrived:
            assert pb.payload[0] == j - 5, j  # 5 ms back
    assert fwd.delays and back.delays
    assert lost["f"] != lost["b"]  # independent losses: equal patterns have probability 2^-300
    again, _ = links(sc, period=T, seed=7)
    assert [again.push(j, 0.0, ()) or again.lost_now for j in range(300)] == lost["f"]


def test_jitter_and_loss_are_independent_draws():
    """Kept packets cover every jitter, also the smallest, when half of all packets are lost."""
    link = Link(delay=0.0, jitter=5 * T, loss=0.5, every=1, period=T, rng=np.random.default_rng(3))
    _held(link, 20_000)
    arrivals = np.rint(np.array(link.delays) / T).astype(int)
    assert np.bincount(arrivals, minlength=6)[1] > 200  # jitter in (0, 1 step]: ~1/5 of the kept ones


# ------------------------------------------------------------------ TDPA inside each half

ALPHA, BETA, L, DT = 0.2, 0.04, 0.5, 1e-4
NOM = Nominal()
G = Coupling(dv_max=0.05)  # the caps are off by default; set, they must be the half's own (passivity.a_max = 1 below)

# (architecture, side): a local reading and a remote payload (without E_in) held constant, for which the port
# gives out energy every step while the other side reports none: its passivity controller must act.
PORT_CASES = {
    ("pf", "master"): (LocalReading(q=0.1, dq=0.2), (-100.0,)),
    ("pp", "master"): (LocalReading(q=0.1, dq=0.2), (-100.0,)),
    ("4ch", "master"): (LocalReading(q=0.0, dq=0.02), (0.0, 0.0, -1000.0)),
    ("wave", "master"): (LocalReading(q=0.0, dq=0.2), (0.5,)),
    ("pf", "slave"): (LocalReading(q=0.0, dq=0.0, f=100.0), (0.0, 0.01)),
    ("pp", "slave"): (LocalReading(q=-1e-4, dq=0.0), (0.0, 0.01)),
    ("4ch", "slave"): (LocalReading(q=0.0, dq=0.1), (0.02, 0.0, 0.0)),
    ("wave", "slave"): (LocalReading(q=0.0, dq=0.0), (0.5,)),
}


def _half(name, side, act):
    m, s = make_sites(name, G, l_m=L, l_s=L, alpha=ALPHA, beta=BETA, period=DT, tau_max=1e9, nominal=NOM,
                      tdpa=act, observe=True, a_max=1.0)
    return m if side == "master" else s


def _first_action(name, side, E_there=0.0):
    """Step a TDPA half (acting) and its twin (observing only) on the same constant inputs until the controller
    acts; returns (acting, twin, E_out up to that step, its torque, the twin's torque)."""
    local, remote = PORT_CASES[name, side]
    act, twin = _half(name, side, True), _half(name, side, False)
    for _ in range(5):
        act.send(local), twin.send(local)
        tau, tau_twin = act.step(local, (*remote, E_there)), twin.step(local, (*remote, E_there))
        E_out = act.port.E_out  # this step's output included: the observer counts it before the controller acts
        if act.port.damping:
            return act, twin, E_out, tau, tau_twin
        assert tau == tau_twin and act.half.F_c == twin.half.F_c
    raise AssertionError(f"{name} {side}: TDPA never acted")


@pytest.mark.parametrize("name", ["pf", "pp", "4ch", "wave"])
def test_impedance_port_damps_the_deficit_on_the_halfs_force(name):
    """Master (and 4ch slave) ports: a = -W / (T v^2) in channel units; the tip force changes by -a v (master) or
    -a alpha v / beta (slave's tip), its torque by l times that, and that force's work is the energy booked."""
    for side in ("master", "slave") if name == "4ch" else ("master",):
        act, twin, E_out, tau, tau_twin = _first_action(name, side)
        v = L * PORT_CASES[name, side][0].dq
        v_ch, per_tip = (v, 1.0) if side == "master" else (ALPHA * v, ALPHA / BETA)
        a = E_out / (DT * v_ch**2)  # W = -E_out: nothing received, nothing dissipated yet
        assert act.port.damping == pytest.approx(a, rel=1e-12), side
        dF = act.half.F_c - twin.half.F_c
        assert dF == pytest.approx(-a * per_tip * v, rel=1e-9), side
        assert tau - tau_twin == pytest.approx(L * dF, rel=1e-6), side
        scale = 1.0 if side == "master" else ALPHA * BETA  # tip power -> channel (master-side) power
        assert act.port.E_pc == pytest.approx(a * v_ch**2 * DT, rel=1e-12)
        assert -dF * v * DT * scale == pytest.approx(act.port.E_pc, rel=1e-9), side


@pytest.mark.parametrize("name", ["pf", "pp", "wave"])
def test_admittance_port_yields_the_slaves_command(name):
    """Slave ports of admittance type: c = -W / (T F^2), the commanded velocity (channel units) yields by
    dv = -c F, the slave's PD force follows it, and -dv F T is the energy booked."""
    act, twin, E_out, tau, tau_twin = _first_action(name, "slave")
    h = act.half
    F = h.F_s if name == "wave" else h.F_sent
    c = E_out / (DT * F * F)
    assert act.port.damping == pytest.approx(c, rel=1e-12)
    dv = -c * F
    assert abs(dv) < G.dv_max  # not capped here
    if name == "wave":
        assert h.x_sd - twin.half.x_sd == pytest.approx(dv * DT, rel=1e-9)
        dF = G.D_s * dv / ALPHA  # the command's position is integrated after this step's force
    else:
        assert h.drift == pytest.approx(dv * DT, rel=1e-12) and twin.half.drift == 0.0
        dF = G.K_s * dv * DT / ALPHA + G.D_s * dv / ALPHA
    assert h.F_c - twin.half.F_c == pytest.approx(dF, rel=1e-9)
    assert tau - tau_twin == pytest.approx(L * dF, rel=1e-6)
    assert act.port.E_pc == pytest.approx(-dv * F * DT, rel=1e-12)
    if name == "pp":  # the spring force sent next includes the drift
        local, remote = PORT_CASES[name, "slave"]
        (f_act,), (f_twin,) = h.send(local)[:1], twin.half.send(local)[:1]
        assert f_act - f_twin == pytest.approx(G.K_s * h.drift / ALPHA, rel=1e-9)


@pytest.mark.parametrize("side", ["master", "slave"])
def test_wave_port_counts_the_wave_it_sends_in_and_the_one_it_holds_out(side):
    """E_in sums u^2 / 2 T of the waves sent (w^2 / 2 at the slave), E_out the held wave's; their difference is
    the port's power F v (the transform's identity), so the observer sees the power pair it claims."""
    local, (x,) = PORT_CASES["wave", side]
    received = [x * (k + 1) for k in range(4)]  # a different wave each step
    h = _half("wave", side, False)
    sent, Fv = [], []
    for k in range(4):
        sent.append(h.send(local)[0])
        _, _, F, v = h.half.port(local, None)
        Fv.append(F * v)
        h.step(local, (received[k], 0.0))
    held = [0.0, *received[:3]]  # at step k, the wave received by step k - 1
    assert h.port.E_in == pytest.approx(sum(u * u for u in sent) / 2 * DT, rel=1e-12)
    assert h.port.E_out == pytest.approx(sum(w * w for w in held) / 2 * DT, rel=1e-12)
    assert h.port.E_in - h.port.E_out == pytest.approx(sum(Fv) * DT, rel=1e-9)


@pytest.mark.parametrize("name, side", sorted(PORT_CASES))
def test_tdpa_takes_the_halfs_own_cap(name, side):
    """A deficit far beyond one step's reach: the impedance controller's tip damping stops at m_tip / T (half the
    explicit damper's stability limit a T / m < 2), on either side; the admittance one's |c F| at dv_max."""
    act, _, _, _, _ = _first_action(name, side, E_there=-1e6)
    if act.port.kind == "impedance":
        m_tip = (NOM.a_mn if side == "master" else NOM.a_sn) / L**2
        per_tip = 1.0 if side == "master" else ALPHA / BETA  # channel damping -> tip damping
        assert act.port.damping * per_tip == pytest.approx(m_tip / DT, rel=1e-12)
    else:
        h = act.half
        F = h.F_s if name == "wave" else h.F_sent
        assert abs(act.port.damping * F) == pytest.approx(G.dv_max, rel=1e-12)


# ------------------------------------------------------------------ spectra of pure lines, to the bin

FS, NSEG = 1000.0, 200  # bins of 5 Hz


def _sine(f, n, A=1.0, phase=0.3, offset=0.0):
    t = np.arange(n) / FS
    return offset + A * np.sin(2 * np.pi * f * t + phase)


@pytest.mark.parametrize("m", [1, 7, 99])
def test_a_line_on_a_bin_has_all_its_power_in_that_bin(m):
    """boxcar, no overlap: a sine of amplitude A on bin m has density A^2 / 2 / df there and nothing elsewhere;
    every whole segment of the record is used."""
    A, df = 1.7, FS / NSEG
    x = _sine(m * df, 5 * NSEG, A)
    sp = welch(x, x, FS, NSEG, window_name="boxcar", overlap=0.0, detrend="constant")
    assert sp.n_segments == 5
    assert sp.f[m] == m * df and len(sp.f) == NSEG // 2 + 1
    assert int(np.argmax(sp.S_uu)) == m
    assert sp.S_uu[m] * df == pytest.approx(A * A / 2, rel=1e-12)
    others = np.delete(sp.S_uu, m)
    assert others.max() * df < 1e-20


def test_dc_and_nyquist_are_counted_once():
    """The one-sided factor 2 applies to every bin but 0 and N/2: a constant c has c^2 / df at bin 0, a cosine
    at the Nyquist frequency A^2 / df at the last bin (its power is A^2, all of it in that one bin)."""
    c, A, df = 0.8, 0.6, FS / NSEG
    n = np.arange(4 * NSEG)
    x = c + A * np.cos(np.pi * n)
    sp = welch(x, x, FS, NSEG, window_name="boxcar", overlap=0.0, detrend="none")
    assert sp.f[-1] == FS / 2
    assert sp.S_uu[0] * df == pytest.approx(c * c, rel=1e-12)
    assert sp.S_uu[-1] * df == pytest.approx(A * A, rel=1e-12)
    assert sp.S_uu[1:-1].max() * df < 1e-20


def test_hann_line_on_and_off_a_bin():
    """Periodic Hann, 50 % overlap: a line on bin m spreads 1/4 : 1 : 1/4 over m - 1, m, m + 1 and keeps its power
    A^2 / 2 exactly; half a bin off it peaks on its two neighbours alike (to the image's leakage)."""
    A, df, m = 1.0, FS / NSEG, 20
    n = 9 * NSEG
    sp = welch(_sine(m * df, n, A), _sine(m * df, n, A), FS, NSEG, window_name="hann", overlap=0.5,
               detrend="constant")
    assert sp.n_segments == 17  # (n - NSEG) / (NSEG / 2) + 1
    S = sp.S_uu
    assert S[m - 1] / S[m] == pytest.approx(0.25, rel=1e-9) and S[m + 1] / S[m] == pytest.approx(0.25, rel=1e-9)
    assert S.sum() * df == pytest.approx(A * A / 2, rel=1e-12)
    off = welch(_sine((m + 0.5) * df, n), _sine((m + 0.5) * df, n), FS, NSEG, window_name="hann", overlap=0.5,
                detrend="constant").S_uu
    assert set(np.argsort(off)[-2:]) == {m, m + 1}
    assert off[m] / off[m + 1] == pytest.approx(1.0, abs=0.01)


def test_linear_detrend_removes_a_ramp_exactly():
    """A ramp plus an offset leaves nothing after a linear detrend, in every bin (DC included)."""
    t = np.arange(3 * NSEG) / FS
    x = 0.4 + 2.5 * t
    sp = welch(x, x, FS, NSEG, window_name="hann", overlap=0.5, detrend="linear")
    assert sp.S_uu.max() < 1e-24
    line = _sine(10 * FS / NSEG, 3 * NSEG)
    both = welch(line + x, line + x, FS, NSEG, window_name="boxcar", overlap=0.0, detrend="linear")
    plain = welch(line, line, FS, NSEG, window_name="boxcar", overlap=0.0, detrend="linear")
    assert both.S_uu == pytest.approx(plain.S_uu, rel=1e-9, abs=1e-20)


# ------------------------------------------------------------------ the paper's controller split in two sites


class _Law:
    """A stand-in for the paper's law: records the measurement it is given, returns (tau_m, tau_s) = (1, 2)."""

    u_P = u_F = d_P_hat = d_F_hat = saturated = 0.0

    def reset(self):
        self.seen = None

    def step(self, m):
        self.seen = Measurement(**{k: getattr(m, k) for k in Measurement.__dataclass_fields__})
        return 1.0, 2.0


def test_each_site_applies_its_own_row_of_the_torque_map_with_the_remote_reading_as_sent():
    local_m = LocalReading(t=0.5, q=0.1, dq=0.2, f=-3.0, contact=True)
    local_s = LocalReading(t=0.5, q=0.4, dq=0.5, f=60.0, contact=False)
    master, slave = PaperSite("master", _Law()), PaperSite("slave", _Law())
    assert master.step(local_m, slave.send(local_s)) == 1.0
    assert slave.step(local_s, master.send(local_m)) == 2.0
    want = Measurement(t=0.5, q_m=0.1, dq_m=0.2, q_s=0.4, dq_s=0.5, f_h=-3.0, f_e=60.0, contact_h=True,
                       contact_e=False)
    assert master.law.seen == want and slave.law.seen == want


@pytest.mark.parametrize("side", ["master", "slave"])
def test_4ch_acceleration_term_from_the_received_velocity(side):
    """4ch with z = 1: the remote velocity ramps by c per step (its own side's units), so the filtered remote
    acceleration in channel units is A (1 - (1 - r)^k), A = c T^-1 (x alpha for a slave's velocity), r = T / (a_f + T);
    the Z term adds m_tip times it (divided by alpha at the slave's tip) to the coupling force."""
    c = 1e-4

    def forces(z):
        m, s = make_sites("4ch", Coupling(z=z), l_m=L, l_s=L, alpha=ALPHA, beta=BETA, period=DT, tau_max=1e9,
                          nominal=NOM, observe=False)
        h = m if side == "master" else s
        out = []
        for k in range(30):
            h.step(LocalReading(), (0.0, c * k, 0.0))
            out.append(h.F_c)
        return np.array(out), h.m_tip

    (with_z, m_tip), (without, _) = forces(1.0), forces(0.0)
    k = np.arange(30)
    r = DT / (G.a_filter + DT)
    A = c / DT * (ALPHA if side == "master" else 1.0)
    acc = np.where(k >= 1, A * (1 - (1 - r) ** k), 0.0)
    expect = m_tip * acc * (1.0 if side == "master" else 1.0 / ALPHA)
    assert with_z - without == pytest.approx(expect, rel=1e-9, abs=1e-12)
