"""teleop_mj.engine.arm_compiled (groundwork): the paper's centralised loop on a pair of arms compiled whole by
numba, MuJoCo's C functions called from the compiled code, gives the Python loop's bits (physics.arm.simulate).
numba cannot cache this loop (it holds MuJoCo's function addresses): the first test compiles it (about a minute)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from teleop_mj import params
from teleop_mj.control.observer import binomial_gains
from teleop_mj.laws import task_space as ts
from teleop_mj.laws.operator import Hand, Path as OpPath
from teleop_mj.physics import arm

pytest.importorskip("numba")
from teleop_mj.engine import arm_compiled  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name, alpha, beta, amp", [("arm2", 0.2, 0.04, 0.2), ("touch_ur5e", 0.25, 0.1, -0.02)])
def test_the_compiled_loop_gives_the_python_loops_bits(name, alpha, beta, amp):
    path = ROOT / "assets" / f"{name}.xml"
    pair = arm.load_pair(path)
    tsm, nom, op, ob, con, pl = (params.TSM(), params.Nominal(), params.Operator(), params.Observer(),
                                 params.Contact(), params.Plant())
    law = ts.constants(tsm, alpha=alpha, beta=beta, D_hn=nom.D_hn, D_en=nom.D_en, k=pair.k, k_null=2.0, k_post=20.0)
    kw = dict(L_P=binomial_gains(ob.r, ob.o_P), L_F=binomial_gains(ob.r, ob.o_F),
              hand=Hand(op.M_h, op.k_h, op.b_h, op.lambda_h - 1.0), path_params=OpPath(amp, op.t_turn, op.cycles),
              duration=0.03, K_h=con.K_h, D_h=con.D_h, K_e=con.K_e, D_e=con.D_e, tau_ext=pl.tau_ext, log_every=1)
    c = arm_compiled.simulate(path, law, da_m=pl.da_m, da_s=pl.da_s, **kw)
    # the Python loop with the demo's perturbation (scripts/arm2_demo.py's, written out: the links' masses and
    # inertias times 1 + da cos(pi t))
    base = {int(pair.model.jnt_bodyid[j]): (float(pair.model.body_mass[int(pair.model.jnt_bodyid[j])]),
                                            pair.model.body_inertia[int(pair.model.jnt_bodyid[j])].copy(), da)
            for side, da in ((pair.master, pl.da_m), (pair.slave, pl.da_s)) for j in side.joints}

    def perturb(t, model):
        cc = math.cos(math.pi * t)
        for b, (mass, inertia, da) in base.items():
            model.body_mass[b] = mass * (1.0 + da * cc)
            model.body_inertia[b] = inertia * (1.0 + da * cc)

    r = arm.simulate(path, law, plant_model=pair.model, perturb=perturb, **kw)
    assert c["steps"] == 300 and len(c["t"]) == len(r["t"]) == 300
    for n in ("e_P", "e_F", "tau_m", "tau_s", "d_P_hat", "s_e"):
        np.testing.assert_array_equal(c[n], r[n], err_msg=n)
    assert np.abs(r["tau_s"]).max() > 1.0 and np.abs(r["d_P_hat"]).max() > 1e-3  # something happened
