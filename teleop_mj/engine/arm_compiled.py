"""GROUNDWORK: the paper's centralised method on a pair of arms, the loop of teleop_mj.physics.arm.simulate
compiled by numba whole (docs/robots.md, "Speed"). Not an engine yet: the runner, the command line and the
lever's runs do not use it.

One numba function runs every step: the links' masses perturbed as the demo's (1 + da cos(pi t)), the nominal
model's MuJoCo stages on its own MjData (mj_kinematics, mj_comPos, mj_crb, mj_factorM, mj_comVel, mj_passive,
mj_rne, mj_jacSite, mj_jacDot, mj_solveM), the couplings (teleop_mj.laws.task_space.grip, push), the law
(task_space.drift, hold_torque, control_step), the operator (laws.operator), the forces on the bodies and
mj_step2 / mj_step1 of the plant. MuJoCo's C functions are called through ctypes from inside the compiled
code (pointers passed as 64-bit integers), so no Python runs between steps; the buffers the loop owns (the
Jacobians, the bias forces, the log) are allocated once, before it. The laws still allocate their small
result arrays (teleop_mj.laws.task_space: results are new arrays).

Because the compiled code holds the addresses of MuJoCo's functions, numba cannot cache it: each process
compiles it once (``compile_s`` in the result).
"""

from __future__ import annotations

import ctypes
import glob
import math
import os
import time

import mujoco
import numpy as np

from teleop_mj.laws import task_space as ts
from teleop_mj.laws.operator import base_path, muscle_force
from teleop_mj.physics.arm import Nominal, Plant

try:
    import numba
except ImportError:  # pragma: no cover - the package runs without numba; this loop needs it
    numba = None

# the library the bindings load (the same handle): libmujoco.so.<version> on Linux, libmujoco.<version>.dylib on macOS
_LIB = ctypes.CDLL(sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco*")))[0])
_P, _I = ctypes.c_int64, ctypes.c_int


def _fn(name, *args):
    f = getattr(_LIB, name)
    f.argtypes, f.restype = list(args), None
    return f


mj_step1, mj_step2 = _fn("mj_step1", _P, _P), _fn("mj_step2", _P, _P)
mj_kinematics, mj_comPos, mj_crb = _fn("mj_kinematics", _P, _P), _fn("mj_comPos", _P, _P), _fn("mj_crb", _P, _P)
mj_factorM, mj_comVel, mj_passive = _fn("mj_factorM", _P, _P), _fn("mj_comVel", _P, _P), _fn("mj_passive", _P, _P)
mj_rne = _fn("mj_rne", _P, _P, _I, _P)
mj_jacSite = _fn("mj_jacSite", _P, _P, _P, _P, _I)
mj_jacDot = _fn("mj_jacDot", _P, _P, _P, _P, _P, _I)
mj_solveM = _fn("mj_solveM", _P, _P, _P, _P, _I)


def _loop(pm, pd, nm, nd, steps, dt, log_every, vert, law, L_P, L_F, hand, path_params, K_h, D_h, K_e, D_e, tau_ext,
          # plant arrays
          qpos, qvel, ctrl, xfrc, qfrc, site_xpos, xipos, body_mass, body_inertia,
          # nominal arrays
          n_qpos, n_qvel, n_site_xpos, n_passive,
          # the pair's indices
          ax, m_qpos, m_dofs, s_qpos, s_dofs, m_motors, s_motors, hand_dofs, m_site, s_site, m_body, s_body,
          hand_site, hand_body, body_site, body_body, body_qpos, normal, lo_m, hi_m, lo_s, hi_s, q_rest_m,
          q_rest_s, x0_nm, x0_ns, x0_m, x0_h,
          # the perturbation: bodies, their masses and inertias, da
          pb, mass0, inertia0, da,
          # work buffers and their addresses
          jp, jp_adr, bias, bias_adr, Jfull, Jfull_adr, MinvJT, MinvJT_adr, point, point_adr,
          # the log
          L_t, L_eP, L_eF, L_taum, L_taus, L_dP, L_se, L_sat):
    k = ax.shape[0]
    nv = qvel.shape[0]
    nm_ = m_dofs.shape[0]
    ns_ = s_dofs.shape[0]
    z_P = np.zeros((k, L_P.shape[0]))
    z_F = np.zeros((k, L_F.shape[0]))
    force_loop = False
    row = 0
    vel = np.zeros((4, 3))
    pos = np.zeros((4, 3))
    # the nominal terms' buffers, filled in place every step
    J_m, Jd_m, A_m = np.zeros((k, nm_)), np.zeros((k, nm_)), np.zeros((k, nm_))
    J_s, Jd_s, A_s = np.zeros((k, ns_)), np.zeros((k, ns_)), np.zeros((k, ns_))
    x_m, x_s, c_m, c_s = np.zeros(k), np.zeros(k), np.zeros(nm_), np.zeros(ns_)
    xm_p, vm, xh, vh = np.zeros(k), np.zeros(k), np.zeros(k), np.zeros(k)
    f_e, f_h3, mus, F = np.zeros(k), np.zeros(3), np.zeros(k), np.zeros(3)
    done = 0
    for i in range(steps):
        t = i * dt
        c = math.cos(math.pi * t)
        for j in range(pb.shape[0]):
            b = pb[j]
            body_mass[b] = mass0[j] * (1.0 + da[j] * c)
            for r in range(3):
                body_inertia[b, r] = inertia0[j, r] * (1.0 + da[j] * c)
        q_m = qpos[m_qpos].copy()
        dq_m = qvel[m_dofs].copy()
        q_s = qpos[s_qpos].copy()
        dq_s = qvel[s_dofs].copy()
        # ---- the nominal model at the measured state (Nominal.evaluate)
        n_qpos[m_qpos] = q_m
        n_qpos[s_qpos] = q_s
        n_qvel[:] = 0.0
        n_qvel[m_dofs] = dq_m
        n_qvel[s_dofs] = dq_s
        mj_kinematics(nm, nd)
        mj_comPos(nm, nd)
        mj_crb(nm, nd)
        mj_factorM(nm, nd)
        mj_comVel(nm, nd)
        mj_passive(nm, nd)
        mj_rne(nm, nd, 0, bias_adr)
        for side in range(2):
            site = m_site if side == 0 else s_site
            body = m_body if side == 0 else s_body
            dofs = m_dofs if side == 0 else s_dofs
            dq = dq_m if side == 0 else dq_s
            x0 = x0_nm if side == 0 else x0_ns
            J, Jd, A, x, cc = (J_m, Jd_m, A_m, x_m, c_m) if side == 0 else (J_s, Jd_s, A_s, x_s, c_s)
            n = dofs.shape[0]
            mj_jacSite(nm, nd, jp_adr, 0, site)
            for a in range(k):
                for jj in range(n):
                    J[a, jj] = jp[ax[a], dofs[jj]]
            for r in range(3):
                point[r] = n_site_xpos[site, r]
            mj_jacDot(nm, nd, jp_adr, 0, point_adr, body)
            for a in range(k):
                for jj in range(n):
                    Jd[a, jj] = jp[ax[a], dofs[jj]]
            Jfull[:, :] = 0.0
            for a in range(k):
                for jj in range(n):
                    Jfull[a, dofs[jj]] = J[a, jj]
            mj_solveM(nm, nd, MinvJT_adr, Jfull_adr, k)
            for a in range(k):
                for jj in range(n):
                    A[a, jj] = MinvJT[a, dofs[jj]]
            for a in range(k):
                x[a] = n_site_xpos[site, ax[a]] - x0[a]
            for jj in range(n):
                cc[jj] = bias[dofs[jj]] - n_passive[dofs[jj]]
        dx_m, dJdq_m = ts.matvec(J_m, dq_m), ts.matvec(Jd_m, dq_m)
        dx_s, dJdq_s = ts.matvec(J_s, dq_s), ts.matvec(Jd_s, dq_s)
        # ---- the couplings (Plant.couplings) at the plant's state
        for si in range(4):
            site = m_site if si == 0 else (hand_site if si == 1 else (s_site if si == 2 else body_site))
            mj_jacSite(pm, pd, jp_adr, 0, site)
            for r in range(3):
                pos[si, r] = site_xpos[site, r]
                s = 0.0
                for jj in range(nv):
                    s += jp[r, jj] * qvel[jj]
                vel[si, r] = s
        for a in range(k):
            xm_p[a] = pos[0, ax[a]] - x0_m[ax[a]]
            xh[a] = pos[1, ax[a]] - x0_h[ax[a]]
            vm[a] = vel[0, ax[a]]
            vh[a] = vel[1, ax[a]]
        f_h = ts.grip(K_h, D_h, xm_p, vm, xh, vh)
        f_e3, contact = ts.push(K_e, D_e, normal, pos[2], vel[2], pos[3], vel[3])
        f_h3[:] = 0.0
        for a in range(k):
            f_e[a] = f_e3[ax[a]]
            f_h3[ax[a]] = f_h[a]
        # ---- the law
        a_m0 = ts.drift(A_m, c_m, J_m, f_h, dJdq_m)
        a_s0 = ts.drift(A_s, c_s, J_s, f_e, dJdq_s)
        tau0_m = ts.hold_torque(c_m, J_m, f_h, dq_m, law.k_null, q_rest_m - q_m, law.k_post)
        tau0_s = ts.hold_torque(c_s, J_s, f_e, dq_s, law.k_null, q_rest_s - q_s, law.k_post)
        (tau_m, tau_s, _u_P, _u_F, d_P_hat, _d_F_hat, e_P, _de_P, e_F, z_P, z_F, force_loop, _l2m, _l2s, _cm, _cs,
         sat) = ts.control_step(law, L_P, z_P, L_F, z_F, force_loop, dt, x_m, dx_m, x_s, dx_s, f_h, f_e, True, A_m,
                                A_s, J_m, J_s, a_m0, a_s0, tau0_m, tau0_s, lo_m, hi_m, lo_s, hi_s)
        s_r, ds_r, dds_r = base_path(path_params, t)
        for a in range(k):
            if a == vert:
                mus[a] = muscle_force(hand, s_r, ds_r, dds_r, xh[a], vh[a], f_h[a])
            else:
                mus[a] = muscle_force(hand, 0.0, 0.0, 0.0, xh[a], vh[a], f_h[a])
        ext = tau_ext * math.sin(2 * math.pi * t)
        if i % log_every == 0:
            L_t[row] = t
            L_eP[row, :] = e_P
            L_eF[row, :] = e_F
            L_taum[row, :] = tau_m
            L_taus[row, :] = tau_s
            L_dP[row, :] = d_P_hat
            L_se[row] = qpos[body_qpos] if body_qpos >= 0 else 0.0
            L_sat[row] = 1.0 if sat else 0.0
            row += 1
        # ---- the plant's step (Plant.step)
        for jj in range(nm_):
            ctrl[m_motors[jj]] = tau_m[jj]
        for jj in range(ns_):
            ctrl[s_motors[jj]] = tau_s[jj]
        xfrc[:, :] = 0.0
        for w in range(4):
            body = m_body if w == 0 else (hand_body if w == 1 else (s_body if w == 2 else body_body))
            site = m_site if w == 0 else (hand_site if w == 1 else (s_site if w == 2 else body_site))
            sign = -1.0 if (w == 0 or w == 2) else 1.0
            if body == 0:
                continue
            for r in range(3):
                F[r] = sign * (f_h3[r] if w < 2 else f_e3[r])
                xfrc[body, r] += F[r]
            rx = site_xpos[site, 0] - xipos[body, 0]
            ry = site_xpos[site, 1] - xipos[body, 1]
            rz = site_xpos[site, 2] - xipos[body, 2]
            xfrc[body, 3] += ry * F[2] - rz * F[1]
            xfrc[body, 4] += rz * F[0] - rx * F[2]
            xfrc[body, 5] += rx * F[1] - ry * F[0]
        qfrc[:] = 0.0
        for a in range(k):
            qfrc[hand_dofs[a]] = mus[a]
        for jj in range(nm_):
            qfrc[m_dofs[jj]] = -ext
        for jj in range(ns_):
            qfrc[s_dofs[jj]] = -ext
        mj_step2(pm, pd)
        mj_step1(pm, pd)
        done = i + 1
        finite = True
        for jj in range(qpos.shape[0]):
            if not np.isfinite(qpos[jj]):
                finite = False
        if not finite:
            break
    return row, done


_compiled = None


def compiled_loop():
    """The numba-compiled loop (compiled on first use in this process: ``compile_s``)."""
    global _compiled
    if numba is None:
        raise RuntimeError("teleop_mj.engine.arm_compiled needs numba (pip install numba)")
    if _compiled is None:
        _compiled = numba.njit(cache=False, error_model="numpy")(_loop)
    return _compiled


def simulate(path, law, *, L_P, L_F, hand, path_params, duration, K_h, D_h, K_e, D_e, nominal_model=None,
             plant_model=None, tau_ext=0.0, log_every=10, da_m=0.0, da_s=0.0):
    """physics.arm.simulate's run, compiled: the same arguments, the perturbation given as da_m, da_s (the links'
    masses and inertias (1 + da cos(pi t)) times the plant model's, the demo's). Returns the log (t, e_P, e_F,
    tau_m, tau_s, d_P_hat, s_e, saturated), the steps run, the loop's seconds and its compile seconds."""
    plant = Plant(path, K_h=K_h, D_h=D_h, K_e=K_e, D_e=D_e, model=plant_model)
    p = plant.pair
    nominal = Nominal(path, p, model=nominal_model)
    m, d, nm, nd = plant.m, plant.d, nominal.m, nominal.d
    dt = float(m.opt.timestep)
    steps = int(round(duration / dt))
    rows = int(math.ceil(steps / log_every))
    k = p.k
    pb, mass0, inertia0, da = [], [], [], []
    for side, x in ((p.master, da_m), (p.slave, da_s)):
        for j in side.joints:
            b = int(m.jnt_bodyid[j])
            pb.append(b)
            mass0.append(float(m.body_mass[b]))
            inertia0.append(m.body_inertia[b].copy())
            da.append(x)
    jp, bias = np.zeros((3, m.nv)), np.zeros(m.nv)
    Jfull, MinvJT, point = np.zeros((k, m.nv)), np.zeros((k, m.nv)), np.zeros(3)
    log = {"t": np.zeros(rows), "e_P": np.zeros((rows, k)), "e_F": np.zeros((rows, k)),
           "tau_m": np.zeros((rows, p.master.n)), "tau_s": np.zeros((rows, p.slave.n)),
           "d_P_hat": np.zeros((rows, k)), "s_e": np.zeros(rows), "saturated": np.zeros(rows)}
    body_qpos = int(m.jnt_qposadr[m.dof_jntid[p.body_dof]]) if p.body_dof >= 0 else -1
    key = m.key_qpos[p.rest]
    i64 = lambda a: np.asarray(a, dtype=np.int64)  # noqa: E731
    vert = p.axes.index("z") if "z" in p.axes else 0
    args = (m._address, d._address, nm._address, nd._address, steps, dt, log_every, vert, law,
            np.asarray(L_P, dtype=float), np.asarray(L_F, dtype=float), hand, path_params, K_h, D_h, K_e, D_e,
            float(tau_ext), d.qpos, d.qvel, d.ctrl, d.xfrc_applied, d.qfrc_applied, d.site_xpos, d.xipos,
            m.body_mass, m.body_inertia, nd.qpos, nd.qvel, nd.site_xpos, nd.qfrc_passive,
            i64(p.axis_index), i64(p.master.qpos), i64(p.master.dofs), i64(p.slave.qpos), i64(p.slave.dofs),
            i64(p.master.motors), i64(p.slave.motors), i64(p.hand_dofs), p.master.site, p.slave.site,
            p.master.body, p.slave.body, p.hand_site, p.hand_body, p.body_site, p.body_body, body_qpos,
            p.body_normal.copy(), p.master.lo, p.master.hi, p.slave.lo, p.slave.hi, key[p.master.qpos].copy(),
            key[p.slave.qpos].copy(), nominal.x0["master"].copy(), nominal.x0["slave"].copy(),
            plant.x0["master"].copy(), plant.x0["hand"].copy(), i64(pb), np.array(mass0), np.array(inertia0),
            np.array(da, dtype=float), jp, jp.ctypes.data, bias, bias.ctypes.data, Jfull, Jfull.ctypes.data,
            MinvJT, MinvJT.ctypes.data, point, point.ctypes.data, log["t"], log["e_P"], log["e_F"], log["tau_m"],
            log["tau_s"], log["d_P_hat"], log["s_e"], log["saturated"])
    t0 = time.perf_counter()
    fn = compiled_loop()
    compile_s = 0.0
    if not fn.signatures:
        fn.compile(tuple(numba.typeof(a) for a in args))
        compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    row, done = fn(*args)
    wall = time.perf_counter() - t0
    out = {n: v[:row] for n, v in log.items()}
    out.update(steps=done, wall_s=wall, compile_s=compile_s)
    return out


def _floor(pm, pd, nm, nd, steps, sites_n, bodies_n, sites_p, jp_adr, bias_adr, Jfull_adr, MinvJT_adr, point_adr, k):
    """Only the MuJoCo calls of one step of ``_loop`` (the nominal stages, its Jacobians and solves, the plant's
    site Jacobians, mj_step2 / mj_step1): what the loop costs before any law runs."""
    for _i in range(steps):
        mj_kinematics(nm, nd)
        mj_comPos(nm, nd)
        mj_crb(nm, nd)
        mj_factorM(nm, nd)
        mj_comVel(nm, nd)
        mj_passive(nm, nd)
        mj_rne(nm, nd, 0, bias_adr)
        for s in range(sites_n.shape[0]):
            mj_jacSite(nm, nd, jp_adr, 0, sites_n[s])
            mj_jacDot(nm, nd, jp_adr, 0, point_adr, bodies_n[s])
            mj_solveM(nm, nd, MinvJT_adr, Jfull_adr, k)
        for s in range(sites_p.shape[0]):
            mj_jacSite(pm, pd, jp_adr, 0, sites_p[s])
        mj_step2(pm, pd)
        mj_step1(pm, pd)


_compiled_floor = None


def mujoco_floor_us(path, steps) -> float:
    """Microseconds a step of the MuJoCo calls alone that the compiled loop makes (``_floor``), from the rest pose
    of ``path`` with no torques: the part of its time no law can remove."""
    global _compiled_floor
    if _compiled_floor is None:
        _compiled_floor = numba.njit(cache=False)(_floor)
    plant = Plant(path, K_h=0.0, D_h=0.0, K_e=0.0, D_e=0.0)
    p = plant.pair
    nominal = Nominal(path, p)
    m, d, nm, nd = plant.m, plant.d, nominal.m, nominal.d
    jp, bias = np.zeros((3, m.nv)), np.zeros(m.nv)
    Jfull, MinvJT, point = np.zeros((p.k, m.nv)), np.zeros((p.k, m.nv)), np.zeros(3)
    args = (m._address, d._address, nm._address, nd._address, 0, np.array([p.master.site, p.slave.site]),
            np.array([p.master.body, p.slave.body]), np.array([p.master.site, p.hand_site, p.slave.site, p.body_site]),
            jp.ctypes.data, bias.ctypes.data, Jfull.ctypes.data, MinvJT.ctypes.data, point.ctypes.data, p.k)
    _compiled_floor(*args)
    args = args[:4] + (steps,) + args[5:]
    t0 = time.perf_counter()
    _compiled_floor(*args)
    return 1e6 * (time.perf_counter() - t0) / steps
