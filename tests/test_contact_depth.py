"""A contact that cannot tunnel: the geometric plant's contact blocks hold every penetration the
motors can reach (2 tau_max / (l K)), scenarios beyond are refused up front, and a contact lost
during a run is its own, named, cause of divergence."""

import math

import mujoco
import numpy as np
import pytest

from teleop_mj import metrics
from teleop_mj.cli import main
from teleop_mj.measurement import Measurement
from teleop_mj.physics import geometry as G
from teleop_mj.physics.plant import ContactLost, LiftPlant
from teleop_mj.scenario import preset
from teleop_mj.engine import simulate
from teleop_mj.engine.step import Diverged, check_state

LIFT = preset("lift")
STILL = LIFT.replace({"operator.s_ref_amp": 0.0})
REPRO = {"body.M_e": 150.0, "teleop.tau_max": 1000.0, "teleop.beta": 0.02}
# the largest motor limit the geometry allows at the default stiffnesses, and the smallest beta at
# which the operator's full push (b_h A / lambda_h) does not ask for more than that motor can give
TAU_MAX = min(G.HAND_DEPTH * G.L_M * LIFT.contact.K_h, G.BODY_DEPTH * G.L_S * LIFT.contact.K_e) / 2
OP = LIFT.operator
BETA_MIN = OP.b_h * OP.s_ref_amp / OP.lambda_h / (TAU_MAX / G.L_S)


def test_the_geometry_numbers_are_the_models():
    """geometry.py (read by the scenario check, no MuJoCo) says what the MJCF holds."""
    m = LiftPlant(STILL).model
    assert G.depth_holds(tuple(m.geom("hand_pad").size), m.geom("master_tip").size[0]) == G.HAND_DEPTH
    assert G.depth_holds(tuple(m.geom("body_underside").size), m.geom("slave_tip").size[0]) == G.BODY_DEPTH
    # the default motor limit fits both pairs
    assert G.reachable_depth(500.0, G.L_M, LIFT.contact.K_h) < G.HAND_DEPTH
    assert G.reachable_depth(500.0, G.L_S, LIFT.contact.K_e) < G.BODY_DEPTH


@pytest.mark.parametrize("pair", ["hand", "body"])
def test_the_contact_law_holds_for_every_penetration_the_geometry_allows(pair):
    """At rest velocities the push is K delta and the normal vertical for delta up to 0.99 of what the
    block holds; just past it MuJoCo's nearest face flips and the plant raises ContactLost."""
    p = LiftPlant(STILL)
    m, d = p.model, p.data
    q = 0.05
    holds = G.HAND_DEPTH if pair == "hand" else G.BODY_DEPTH
    for delta in (*np.linspace(1e-3, 0.99 * holds, 12), 1.01 * holds, 1.3 * holds):
        if pair == "hand":  # the hand pushed up into the master tip, the body clear above the slave
            qpos = (q, 0.5 * math.sin(q) + delta, 0.0, 0.3)
        else:
            qpos = (0.0, -0.3, q, 0.5 * math.sin(q) - delta)
        d.qpos[:] = (qpos[0], qpos[1], qpos[2], qpos[3] + p.s_e0)
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        if delta > holds:
            with pytest.raises(ContactLost, match=f"the {pair} contact was lost .* went through"):
                p.sense()
            continue
        p.sense()
        K = p.scenario.contact.K_h if pair == "hand" else p.scenario.contact.K_e
        push = -p.state.f_h if pair == "hand" else p.state.f_e
        normal = p.normal_h if pair == "hand" else p.normal_e
        assert push == pytest.approx(K * delta, rel=1e-6), delta
        assert normal[2] == pytest.approx(1.0, abs=1e-9)


def test_a_scenario_past_the_geometry_is_refused_naming_the_keys():
    with pytest.raises(ValueError, match=r"teleop.tau_max = 1000 N m with contact.K_h .* 0.147 m deep"):
        LIFT.replace(REPRO)
    with pytest.raises(ValueError, match=r"contact.K_e = 5000 N/m .*body's underside block.*contact.K_e >= "):
        LIFT.replace({"contact.K_e": 5000.0})
    LIFT.replace({**REPRO, "plant.kinematics": "ideal"})  # no geometry: the paper's s = l q
    LIFT.replace({"teleop.tau_max": 0.99 * TAU_MAX})


def test_the_repro_exits_2_before_simulating(tmp_path, capsys):
    out = tmp_path / "x"
    argv = ["run", "--no-video", "--no-rerun", "--no-figures", "--out", str(out)]
    for key, value in REPRO.items():
        argv += ["--set", f"{key}={value:g}"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "teleop.tau_max" in err and "contact.K_h" in err and "Traceback" not in err and not out.exists()


@pytest.mark.parametrize("M_e", [80.0, 120.0, 160.0])
def test_heavy_bodies_lift_on_the_geometric_plant_as_on_the_ideal_one(M_e):
    """Bodies up to near the heaviest the operator can lift (tau_max / (l_s g) = 180 kg at the largest
    tau_max the geometry allows, 885.6 N m, and beta = b_h A l_s / (lambda_h tau_max) = 0.0228, below
    which the operator's push saturates the slave): no tunnelling, and the same lift-off as the ideal
    kinematics (the issue's M_e = 150 kg repro failed here: the tip went through the 5 mm plate)."""
    sc = LIFT.replace({"body.M_e": M_e, "teleop.tau_max": TAU_MAX, "teleop.beta": BETA_MIN, "sim.duration": 4.5})
    geo, ideal = simulate(sc, "endob"), simulate(sc.replace({"plant.kinematics": "ideal"}), "endob")
    assert geo.status == ideal.status == "ok", geo.message
    off_geo, off_ideal = metrics.lifts(geo.t, geo["s_e"])[0][0], metrics.lifts(ideal.t, ideal["s_e"])[0][0]
    assert off_geo == pytest.approx(off_ideal, abs=5e-3)
    assert geo["f_e"].max() > M_e * LIFT.body.g
    assert (geo.l_s * np.sin(geo["q_s"]) - geo["s_e"]).max() < G.BODY_DEPTH


def test_a_contact_lost_in_a_run_is_named_not_blamed_on_the_hand():
    """The issue's failure, planted: the 5 mm plate of before under the repro's 150 kg body. The tip goes
    through it while the hand is on the master; the run says so."""
    sc = LIFT.replace({**REPRO, "teleop.tau_max": 880.0, "sim.duration": 2.0})
    plant = LiftPlant(sc)
    g = plant.model.geom("body_underside")
    g.size[2], g.pos[2] = 0.005, 0.335
    plant.depth_holds["body"] = G.depth_holds(tuple(g.size))
    plant.reset()
    r = simulate(sc, "endob", plant=plant)
    assert r.status == "diverged"
    assert "the body contact was lost" in r.message and "went through body_underside" in r.message
    assert "hand" not in r.message
    assert r["contact_h"][-1] == 1 and metrics.lifts(r.t, r["s_e"]) == []


def _state(**kw):
    base = dict(t=2.0, q_m=0.05, dq_m=0.0, q_s=1.6, dq_s=0.0, f_h=-20.0, f_e=900.0, contact_h=True, contact_e=True)
    return Measurement(**{**base, **kw})


def test_check_state_blames_the_hand_only_when_it_is_off_or_the_path_ended():
    plant = LiftPlant(STILL)
    with pytest.raises(Diverged) as exc:
        check_state(_state(), plant, 0.0, 0.0)
    assert "q_s = 1.6" in str(exc.value) and "hand" not in str(exc.value) and "operator" not in str(exc.value)
    with pytest.raises(Diverged, match="hand is off the master while its path still runs"):
        check_state(_state(contact_h=False), plant, 0.0, 0.0)
    with pytest.raises(Diverged, match="path ended at t = 10 s: its hand no longer holds the master .*pressed down"):
        check_state(_state(t=12.0), plant, 0.0, 0.0)
