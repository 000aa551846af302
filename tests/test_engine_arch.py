"""The classic architectures (pp, pf, 4ch, wave) and TDPA on the compiled engine: the Python engine's arrays
bit for bit, network columns included, over a wire, a constant delay, jitter with loss, a reduced packet rate,
TDPA, its drift compensation and caps."""

import numpy as np
import pytest

from teleop_mj import errors
from teleop_mj.engine import choose, simulate
from teleop_mj.engine.compiled import uncovered
from teleop_mj.physics.plant import LiftPlant
from teleop_mj.scenario import preset
from test_engine import EXCITATIONS, assert_excited

LIFT = preset("lift").replace({"sim.duration": 0.3})
D50 = {"channel.delay": 0.05}
TDPA = {**D50, "passivity.tdpa": True}
# caps far below what the deficit needs: both controllers hit them (asserted below, where TDPA acts)
CAPS = {**TDPA, "passivity.a_max": 1e-3, "coupling.dv_max": 1e-6}
DRIFT = {**TDPA, "passivity.drift_comp": True, "passivity.drift_tau": 0.005}

LOSSY = {**TDPA, "channel.jitter": 0.005, "channel.loss": 0.05}
RATE = {**TDPA, "channel.rate_hz": 2500.0, "channel.delay_back": 0.02}

CASES = {f"{a}-{k}": (a, over) for a in ("pp", "pf", "4ch", "wave")
         for k, over in (("wire", {}), ("delay", D50), ("tdpa", TDPA), ("caps", CAPS), ("lossy", LOSSY),
                         ("rate", RATE))}
CASES.update({f"{a}-drift": (a, DRIFT) for a in ("pp", "pf")})
CASES["4ch-z-delay-log3-noise"] = ("4ch", {**TDPA, "coupling.z": 1.0, "channel.delay_back": 0.03, "sim.log_every": 3,
                                           "sensors.q_noise": 1e-4, "sensors.f_noise": 0.5})
CASES["pf-every2-compute1"] = ("pf", {**TDPA, "sim.control_every": 2, "sim.compute_delay": 1})
# gains away from their defaults (4ch's C_2 = C_3 = 1 hide C_6 = C_2 - 1 and 1 - C_3; k_ff = 1 hides its own):
# the gains reach both engines' halves, each in its own place
GAINS = {"coupling.C_2": 1.5, "coupling.C_3": 0.25, "coupling.k_ff": 0.6, "coupling.z": 0.5,
         "coupling.B_m": 120.0, "coupling.K_m": 15000.0, "coupling.D_m": 1000.0}
CASES.update({f"{a}-gains-delay": (a, {**D50, **GAINS}) for a in ("pf", "4ch", "wave")})
# the operator's excitation (transparency) through pp with TDPA over a 10 ms channel
CASES.update({f"pp-tdpa-10ms-{kind}": ("pp", {**exc, "channel.delay": 0.01, "passivity.tdpa": True})
              for kind, exc in EXCITATIONS.items()})


@pytest.mark.parametrize("name, key", [("4ch", "coupling.C_2"), ("4ch", "coupling.C_3"), ("pf", "coupling.k_ff"),
                                       ("wave", "coupling.k_ff")])
def test_a_gain_away_from_its_default_changes_the_run(name, key):
    """Each of these gains, alone at its value in GAINS, changes the torques (it reaches the law, and a term
    that vanishes at the default acts)."""
    sc = LIFT.replace({**D50, "sim.duration": 0.1})
    base = simulate(sc, name)
    other = simulate(sc.replace({key: GAINS[key]}), name)
    assert base.status == other.status == "ok"
    assert not np.array_equal(base["tau_m"], other["tau_m"]) or not np.array_equal(base["tau_s"], other["tau_s"])


def _both(sc, name, seed=3):
    out = []
    for engine in ("compiled", "python"):
        errors.clear_stop()
        plant = LiftPlant(sc)
        r = simulate(sc.replace({"sim.engine": engine}), name, seed=seed, plant=plant)
        assert r.engine["name"] == engine
        out.append((r, plant))
    return out


@pytest.mark.parametrize("case", CASES)
def test_compiled_architecture_equals_python_bit_for_bit(case):
    name, over = CASES[case]
    sc = LIFT.replace(over)
    assert uncovered(sc, name, None) == "" and choose(sc, name)[0] == "compiled"
    (rc, pc), (rp, pp) = _both(sc, name)
    assert rp.status == "ok" and len(rp.t) > 50 and rc.network == rp.network
    assert rc.status == rp.status and rc.message == rp.message and rc.steps == rp.steps
    assert set(rc.signals) == set(rp.signals)
    for col in rp.signals:
        assert np.array_equal(rc.signals[col], rp.signals[col], equal_nan=True), col
    assert rc.loop_stats == rp.loop_stats and rc.channel == rp.channel and rc.warnings == rp.warnings
    for field in ("qpos", "qvel", "sensordata", "ctrl", "qfrc_applied"):
        assert np.array_equal(getattr(pc.data, field), getattr(pp.data, field)), field
    # the case exercises what it names
    net = {"E_in_m", "E_out_s", "damping_m", "capped_s", "E_net", "F_c_m", "F_c_s"}
    assert net <= set(rp.signals) and rp["tau_s"].std() > 0 and np.abs(rp["F_c_s"]).max() > 0
    assert_excited(rp)
    damped = np.abs(rp["damping_m"]).max() + np.abs(rp["damping_s"]).max()
    if "passivity.tdpa" not in over:
        assert damped == 0.0
    elif name == "wave" and over in (TDPA, CAPS):  # a wave channel with a constant delay is passive: TDPA
        assert damped == 0.0 and rp["E_in_m"][-1] > 0  # watches, never acts
    elif over is LOSSY:
        assert rp["lost_ms"].sum() > 0 and np.nanmax(rp["rx_age_m"]) > 0.05 and damped > 0
    else:
        assert damped > 0
        capped = rp["capped_m"].sum() + rp["capped_s"].sum()
        assert (capped > 0) == ("passivity.a_max" in over)
    if "passivity.drift_comp" in over:
        assert np.abs(rp["drift_s"]).max() > 0
