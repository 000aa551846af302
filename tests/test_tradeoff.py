"""`teleop-mj tradeoff` (teleop_mj.analysis.tradeoff) and the e_F low-pass it trades with (tsm.T_eF)."""

import csv
import io
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from teleop_mj.analysis import tradeoff
from teleop_mj.cli import main
from teleop_mj.control.controller import make_controller
from teleop_mj.measurement import Measurement
from teleop_mj.engine import simulate
from teleop_mj.scenario import preset

DT = 1e-4
LIFT = preset("lift")


def spow(x, p):
    return math.copysign(abs(x) ** p, x)


# ---------------------------------------------------------------- the e_F low-pass, closed form
@pytest.mark.parametrize("T", [5e-4, 5e-3])
def test_the_e_F_low_pass_has_a_first_order_step_response(T):
    """Contact onset at e_F = 0, then a unit step in e_F: n steps after the step's sample the force loop's
    feedback sees 1 - exp(-(n + 1) dt / T) (the exact sampling of dy/dt = (e_F - y) / T, e_F held), and u_F
    is eq. (28) on that value (baseline: no observer, d_F_hat = 0)."""
    sc = LIFT.replace({"tsm.T_eF": T})
    c = make_controller("baseline", sc, l_m=0.5, l_s=0.5, dt=DT)
    md, g, beta = c.model, sc.tsm, sc.teleop.beta
    m = Measurement(t=0.1, q_m=0.02, dq_m=0.01, q_s=0.09, dq_s=0.04, f_h=-10.0, f_e=10.0 / beta,
                    contact_h=True, contact_e=True)
    c.step(m)
    assert c.e_F == pytest.approx(0.0, abs=1e-12) and c.e_F_lp == c.e_F  # restarted at e_F at the onset
    m.f_h = -9.0  # e_F = 1
    n_T = int(round(T / DT))
    for n in range(3 * n_T):
        c.step(m)
        y = 1.0 - math.exp(-(n + 1) * DT / T)
        assert c.e_F_lp == pytest.approx(y, rel=1e-9, abs=1e-12)
        f_2n = md.f_n(m.q_m, m.dq_m, m.q_s, m.dq_s, m.f_h, m.f_e)[1]
        assert c.u_F == pytest.approx(-f_2n - g.eta_2 * spow(y, g.rho_2) - g.K_F * y, rel=1e-9)
    # one time constant after the step: 1 - 1/e, the continuous filter's value
    assert 1.0 - math.exp(-n_T * DT / T) == pytest.approx(1.0 - math.exp(-1.0), rel=1e-9)


def test_the_low_pass_is_off_by_default_and_needs_the_control_period():
    c = make_controller("baseline", LIFT, l_m=0.5, l_s=0.5, dt=DT)
    assert LIFT.tsm.T_eF == 0.0 and not c.constants.lp_F
    c.step(Measurement(t=0.1, f_h=-9.0, f_e=250.0, contact_h=True, contact_e=True))
    assert c.e_F_lp == 0.0  # untouched: the feedback terms see e_F itself (the paper's law)
    with pytest.raises(ValueError, match="tsm.T_eF"):
        LIFT.replace({"tsm.T_eF": -1.0})
    from teleop_mj.control.controller import BilateralTSM

    with pytest.raises(ValueError, match="tsm.T_eF.*control period"):
        BilateralTSM(name="x", model=c.model, tsm=LIFT.replace({"tsm.T_eF": 1e-3}).tsm, tau_max=500.0,
                     observer_P=None, observer_F=None)


@pytest.mark.parametrize("controller", ["endob", "endob-applied"])
def test_the_low_pass_runs_bit_for_bit_on_both_engines_and_changes_the_run(controller):
    sc = LIFT.replace({"sim.duration": 0.2, "tsm.T_eF": 2e-3, "channel.delay": 1e-3})
    a = simulate(sc.replace({"sim.engine": "compiled"}), controller)
    b = simulate(sc.replace({"sim.engine": "python"}), controller)
    assert a.engine["name"] == "compiled" and b.engine["name"] == "python"
    for k in ("tau_m", "tau_s", "u_F", "e_F", "d_F_hat"):
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    off = simulate(sc.replace({"tsm.T_eF": 0.0}), controller)
    assert not np.array_equal(a["u_F"], off["u_F"])


# ---------------------------------------------------------------- E_2port and survival
class Sig(SimpleNamespace):
    """A Result's look: signals by name, t, scenario."""

    def __getitem__(self, k):
        return self.signals[k]


def test_two_port_energy_is_zero_for_the_ideal_teleoperator_and_counts_what_it_generates():
    s_s = np.linspace(0.0, 0.01, 11)
    f_e = np.full(11, 800.0)
    ideal = Sig(t=np.arange(11) * DT, scenario=SimpleNamespace(teleop=SimpleNamespace(alpha=0.2, beta=0.04)),
                signals={"s_m_tip": 0.2 * s_s, "s_s_tip": s_s, "f_h": -0.04 * f_e, "f_e": f_e})
    np.testing.assert_allclose(tradeoff.two_port_energy(ideal), 0.0, atol=1e-15)
    # the body gets twice the scaled power the hand puts in: E_2port = -(hand's energy) = -32 N * 2 mm
    ideal.signals["f_e"] = 2 * f_e
    E = tradeoff.two_port_energy(ideal)
    assert E[0] == 0.0 and E[-1] == pytest.approx(-32.0 * 0.002, rel=1e-12) and np.all(np.diff(E) < 0)


def test_two_port_energy_holds_each_sample_s_forces_over_the_next_sample_when_they_change():
    """Forces that change from sample to sample: each sample's f_h and f_e act over the step to the next sample
    (held, not averaged, not the next sample's), with the master-scaled alpha beta on the body's power. By hand,
    alpha beta = 0.008: P_0 = 10 * 1 mm - 0.008 * 1000 * 5 mm = -0.03 J, P_1 = 30 * 2 mm - 0.008 * 2000 * 10 mm
    = -0.10 J, P_2 = 50 * (-1 mm) - 0.008 * 4000 * (-5 mm) = 0.11 J."""
    r = Sig(t=np.arange(4) * DT, scenario=SimpleNamespace(teleop=SimpleNamespace(alpha=0.2, beta=0.04)),
            signals={"s_m_tip": np.array([0.0, 1e-3, 3e-3, 2e-3]), "f_h": np.array([-10.0, -30.0, -50.0, -70.0]),
                     "s_s_tip": np.array([0.0, 5e-3, 1.5e-2, 1e-2]), "f_e": np.array([1e3, 2e3, 4e3, 8e3])})
    np.testing.assert_allclose(tradeoff.two_port_energy(r), [0.0, -0.03, -0.13, -0.02], rtol=1e-12, atol=1e-15)
    # the last sample's forces act over no step: changing them changes nothing
    r.signals["f_h"][-1], r.signals["f_e"][-1] = 1e6, -1e6
    np.testing.assert_allclose(tradeoff.two_port_energy(r), [0.0, -0.03, -0.13, -0.02], rtol=1e-12, atol=1e-15)


def test_a_pass_above_the_margin_is_no_survival():
    t100 = {"name": "100 ms", "compute_delay": 0, "rtt_s": 0.1}
    row = {"rtt_margin_s": 0.0102, "targets": {"100 ms": {"passed": True}}}
    assert not tradeoff.survives(row, t100)
    row["rtt_margin_s"] = 0.1
    assert tradeoff.survives(row, t100)
    row["targets"]["100 ms"]["passed"] = False
    assert not tradeoff.survives(row, t100)


# ---------------------------------------------------------------- the command
TINY = ["--family", "T_eF", "--values", "0,0.005", "--controllers", "endob-applied", "--duration", "3",
        "--max-rtt", "0.0006", "--lift-min", "0.002", "--quiet"]  # two points, 3 s probes, RTT <= 0.6 ms


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """(exit code, output folder) of the command on a tiny family."""
    out = tmp_path_factory.mktemp("trade") / "t"
    return main(["tradeoff", *TINY, "--out", str(out)]), out


def test_tradeoff_end_to_end_writes_table_csv_json_and_figure(tiny):
    code, out = tiny
    assert code == 0
    doc = json.loads((out / "tradeoff.json").read_text())
    assert [r["value"] for r in doc["rows"]] == [0.0, 0.005]
    assert doc["families"]["T_eF"]["key"] == "tsm.T_eF"
    for r in doc["rows"]:
        # the margin agrees with its probes; the zero-delay precision is the zero-delay probe's
        by = {p["one_way_steps"]: p for p in r["margin_probes"]}
        assert r["e_F_rms_0"] == by[0]["e_F_rms_lifted"] and r["e_P_tip_rms_0"] == by[0]["e_P_tip_rms_lifted"]
        if r["rtt_margin_s"] is not None and r["rtt_first_fail_s"] is not None:
            k = int(round(r["rtt_margin_s"] / (2 * doc["control_dt_s"])))
            assert by[k]["passed"] and not by[k + 1]["passed"]
        assert set(r["targets"]) == {"0", "1 step", "10 ms", "100 ms"}
        assert r["e_F_rms_after_1s_0"] == r["targets"]["0"]["e_F_rms_after_1s"] is not None
        assert r["targets"]["1 step"]["compute_delay"] == 1 and r["targets"]["100 ms"]["rtt_s"] == pytest.approx(0.1)
    # the filter costs force precision at zero delay
    assert doc["rows"][1]["e_F_rms_0"] > doc["rows"][0]["e_F_rms_0"]
    rows = list(csv.DictReader(io.StringIO((out / "tradeoff.csv").read_text())))
    assert len(rows) == 2 and float(rows[1]["value"]) == 0.005 and "100_ms_E_2port_min_J" in rows[0]
    assert float(rows[0]["e_F_rms_after_1s_0"]) == doc["rows"][0]["e_F_rms_after_1s_0"]
    md = (out / "tradeoff.md").read_text()
    assert "| endob-applied | tsm.T_eF = 0.005 |" in md and "survive" in md
    assert (out / "tradeoff.png").stat().st_size > 1000


@pytest.mark.parametrize("argv, text", [
    (["--family", "nosuch"], "--family 'nosuch'"),
    (["--family", "eta_2,eta_2"], "--family"),
    (["--family", "eta_2,K_F", "--values", "1,2"], "--values"),
    (["--family", "eta_2", "--values", "a"], "--values"),
    (["--family", "eta_2", "--values", "-1"], "tsm.eta_2"),
    (["--controllers", "nosuch"], "nosuch"),
    (["--duration", "0"], "--duration"),
])
def test_bad_input_is_one_line_and_exit_2(argv, text, tmp_path, capsys):
    code = main(["tradeoff", *argv, "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 2 and text in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_an_existing_output_folder_is_never_overwritten(tiny, capsys):
    """Run again into the tiny run's folder: refused in one line, every file as it was."""
    _, out = tiny
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    code = main(["tradeoff", *TINY, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and str(out.name) in err and len(err.strip().splitlines()) == 1
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
