"""Two sites of a pair of arms over a channel, on a loop of their own: GROUNDWORK (docs/robots.md, "Over a
network") until the engines take arms; the lever's runs do not use it.

``simulate_sites``: a classic architecture (pp, pf, 4ch, wave; teleop_mj.control.arm_sites) per joint of two
alike arms (n_m = n_s), TDPA at both ports. ``simulate_applied``: the paper's method split causally
(``endob-applied``): each site runs the whole law (teleop_mj.laws.task_space.law_step) on its own reading now
and the other's as received, applies its own row, and feeds its observers only inputs real at its site: its
own applied torque's task acceleration and the other site's, which travels in that site's next packet.

Both use the groundwork plant of teleop_mj.physics.arm (the hand grips the master's end-effector, the slave
pushes the environment) and teleop_mj.network.channel.Link for each direction (delay, jitter, loss; push, then
pull, every control step; one control step per physics step).
"""

from __future__ import annotations

import math

import numpy as np

from teleop_mj.control import arm_sites
from teleop_mj.laws import task_space as ts
from teleop_mj.laws.operator import base_path, muscle_force
from teleop_mj.network.channel import Link
from teleop_mj.physics.arm import ArmModelError, Nominal, Plant


def links(dt, delay, delay_back, jitter, loss, seed):
    """(forward, backward) links; each direction draws its own stream of the seed (as the lever's)."""
    back = delay if delay_back is None else delay_back
    return (Link(delay=delay, jitter=jitter, loss=loss, every=1, period=dt, rng=np.random.default_rng([seed, 1])),
            Link(delay=back, jitter=jitter, loss=loss, every=1, period=dt, rng=np.random.default_rng([seed, 2])))


def muscles(hand, path_params, t, vert, x_h, dx_h, f_h):
    """The operator's muscle force per task axis: eq. (4) with the paper's path on the vertical axis, 0 elsewhere."""
    s_r, ds_r, dds_r = base_path(path_params, t)
    out = np.zeros(len(x_h))
    for a in range(len(x_h)):
        r = (s_r, ds_r, dds_r) if a == vert else (0.0, 0.0, 0.0)
        out[a] = muscle_force(hand, r[0], r[1], r[2], x_h[a], dx_h[a], f_h[a])
    return out


def rest_terms(pair, nominal):
    """Both sides' nominal terms at the rest pose, at rest."""
    d = pair.model.key_qpos[pair.rest]
    return nominal.evaluate(d[pair.master.qpos], np.zeros(pair.master.n), d[pair.slave.qpos],
                            np.zeros(pair.slave.n))


def similarity(pair, nominal):
    """rho, the master's size over the slave's, and the residual |J_m - rho J_s| / |J_m| at rest: alike arms
    (rho J_s = J_m on every pose) map joint angles 1:1 onto task motions x_m = rho x_s. n_m = n_s."""
    tm, tsl = rest_terms(pair, nominal)
    rho = math.sqrt(float(np.sum(tm.J**2)) / float(np.sum(tsl.J**2)))
    return rho, float(np.linalg.norm(tm.J - rho * tsl.J) / np.linalg.norm(tm.J)), tm, tsl


K_NULL, K_POST = 2.0, 20.0  # the null-space hold's damping and posture stiffness (scripts/arm2_demo.py's)


def task_torque(terms, F, f, dq, e_q, n):
    """A side's torque for the task forces F of its axes' halves, less its nominal bias: J^T F, plus on a redundant
    arm (n > k) the null-space part of the torque that holds it (task_space.hold_torque less c_n, which the caller
    adds to the whole)."""
    tau = ts.matTvec(terms.J, F)
    if n > len(F):
        tau = tau + ts.null_space(terms.J, ts.hold_torque(terms.c, terms.J, f, dq, K_NULL, e_q, K_POST) - terms.c,
                                  0.0)
    return tau


def body_height(plant):
    p = plant.pair
    return plant.d.qpos[p.model.jnt_qposadr[p.model.dof_jntid[p.body_dof]]] if p.body_dof >= 0 else 0.0


def simulate_sites(path, arch, gains, *, beta, hand, path_params, duration, K_h, D_h, K_e, D_e, delay=0.0,
                   delay_back=None, jitter=0.0, loss=0.0, seed=0, tdpa=True, plant_model=None, nominal_model=None,
                   tau_ext=0.0, perturb=None, log_every=10, space="joint", alpha=None):
    """A classic architecture per joint of two alike arms over a channel, TDPA at both ports.

    Joint space: joint i of the master with joint i of the slave, angles from the rest pose 1:1 (alpha = 1 in
    the channel), so the task motions are x_m = rho x_s (``similarity``); the joint force scale is rho beta, so
    that f_h = -beta f_e in task space. gains: the lever's tip gains (teleop_mj.params.Coupling),
    mapped to each joint by ``arm_sites.joint_gains``. Each site adds its side's nominal bias c_n(q, dq) and
    clips to its motors' limits. Returns a dict of arrays logged every ``log_every`` steps (e_P = x_m - rho x_s
    and e_F = f_h + beta f_e in task space, E_net = W_m + W_s; ``similarity_residual``: how far the arms are from
    alike, e_P being exact at 0).

    space="task" (any pair, alike or not): one axis per task axis instead, the coordinate the end-effector's x
    from rest, its rate J dq, its "force sensor" f (f_h, f_e), the scales ``alpha`` and beta as the lever's; the
    lever's tip gains as they are (the wave impedance beta D_s / alpha); each site's torque is c_n + J^T F, plus on
    a redundant arm the null-space part of the hold torque (laws.task_space.hold_torque, null_space)."""
    plant = Plant(path, K_h=K_h, D_h=D_h, K_e=K_e, D_e=D_e, model=plant_model)
    p = plant.pair
    task = space == "task"
    if space not in ("joint", "task") or (task and not (alpha or 0) > 0):
        raise ValueError(f"simulate_sites: space {space!r}, alpha {alpha!r}: space is 'joint' or 'task' (with"
                         " alpha > 0)")
    if not task and p.master.n != p.slave.n:
        raise ArmModelError(f"{path}: {arch} per joint needs alike arms (n_m = n_s), this pair has"
                            f" {p.master.n} and {p.slave.n} joints (space='task' couples the task axes)")
    nominal = Nominal(path, p, model=nominal_model)
    dt = float(p.model.opt.timestep)
    if task:
        rho, resid, k = alpha, None, p.k
        t0m, t0s = rest_terms(p, nominal)
        g = {n: [getattr(gains, n)] * k for n in ("K_s", "D_s", "K_m", "D_m", "B_m")}
        g.update(b=[beta * gains.D_s / alpha] * k, k_ff=gains.k_ff, C_2=gains.C_2, C_3=gains.C_3, z=gains.z,
                 a_filter=gains.a_filter)
        # the task-space masses at rest, 1 / (J M^-1 J^T)_aa (the 4ch Z terms')
        m_tip_m = [1.0 / float(ts.matvec(t0m.A, t0m.J[a])[a]) for a in range(k)]
        m_tip_s = [1.0 / float(ts.matvec(t0s.A, t0s.J[a])[a]) for a in range(k)]
        a_ch, b_ch = alpha, beta
    else:
        rho, resid, t0m, t0s = similarity(p, nominal)
        g = arm_sites.joint_gains(gains, t0m.J, t0s.J, t0m.M, t0s.M, 1.0, rho * beta)
        m_tip_m, m_tip_s = g.pop("m_tip_m"), g.pop("m_tip_s")
        a_ch, b_ch = 1.0, rho * beta
    cm = arm_sites.joint_constants("master", alpha=a_ch, beta=b_ch, period=dt, m_tip=m_tip_m, **g)
    cs = arm_sites.joint_constants("slave", alpha=a_ch, beta=b_ch, period=dt, m_tip=m_tip_s, **g)
    master, slave = arm_sites.make_arm_sites(arch, cm, cs, period=dt, tdpa=tdpa)
    fwd, bwd = links(dt, delay, delay_back, jitter, loss, seed)
    key = p.model.key_qpos[p.rest]
    q0_m, q0_s = key[p.master.qpos], key[p.slave.qpos]
    vert = p.axes.index("z") if "z" in p.axes else 0
    zero_m, zero_s = np.zeros(p.master.n), np.zeros(p.slave.n)
    log: dict[str, list] = {n: [] for n in ("t", "e_P", "e_F", "e_q", "x_m", "x_s", "f_h", "f_e", "tau_m", "tau_s",
                                            "saturated", "s_e", "E_net", "W_m", "W_s", "pc_m", "pc_s", "contact",
                                            "drift_s")}
    E_net_min, E_step_max, E_prev = math.inf, 0.0, 0.0
    for j in range(int(round(duration / dt))):
        t = j * dt
        if perturb is not None:
            perturb(t, plant.m)
        q_m, dq_m, q_s, dq_s = plant.state()
        # one MuJoCo pass for both sites' own terms: each chain's terms depend on its own joints only
        tm, tsl = nominal.evaluate(q_m, dq_m, q_s, dq_s)
        f_h, f_e, _, _, contact, x_h, dx_h = plant.couplings()
        if task:  # each axis's coordinate, rate and force: the end-effector's, in task space
            (qm, vm, fq_m), (qs, vs, fq_s) = (tm.x, tm.dx, f_h), (tsl.x, tsl.dx, f_e)
        else:  # each joint's angle from rest, its rate and the contact's joint torque J^T f
            (qm, vm, fq_m) = (q_m - q0_m, dq_m, ts.matTvec(tm.J, f_h))
            (qs, vs, fq_s) = (q_s - q0_s, dq_s, ts.matTvec(tsl.J, f_e))
        fwd.push(j, t, master.send(qm, vm, fq_m))
        bwd.push(j, t, slave.send(qs, vs, fq_s))
        at_m, at_s = bwd.pull(j), fwd.pull(j)
        out_m = master.step(qm, vm, fq_m, None if at_m is None else at_m.payload)
        out_s = slave.step(qs, vs, fq_s, None if at_s is None else at_s.payload)
        if task:
            out_m = task_torque(tm, out_m, f_h, dq_m, q0_m - q_m, p.master.n)
            out_s = task_torque(tsl, out_s, f_e, dq_s, q0_s - q_s, p.slave.n)
        tau_m, sat_m = ts.clip(tm.c + out_m, p.master.lo, p.master.hi)
        tau_s, sat_s = ts.clip(tsl.c + out_s, p.slave.lo, p.slave.hi)
        # the bound's terms every step (not from the decimated log): min E_net, and the largest energy one
        # control period moved through the ports (a deficit is found one step late: the lever's tolerance)
        E_net_min = min(E_net_min, master.W + slave.W)
        ps_m, ps_s = master.port.state, slave.port.state
        E_now = ps_m.E_in + ps_m.E_out + ps_s.E_in + ps_s.E_out
        E_step_max, E_prev = max(E_step_max, E_now - E_prev), E_now
        if j % log_every == 0:
            for name, v in (("t", t), ("e_P", tm.x - rho * tsl.x), ("e_F", f_h + beta * f_e), ("e_q", qm - a_ch * qs),
                            ("x_m", tm.x), ("x_s", tsl.x), ("f_h", f_h), ("f_e", f_e), ("tau_m", tau_m),
                            ("tau_s", tau_s), ("saturated", sat_m or sat_s), ("s_e", body_height(plant)),
                            ("E_net", master.W + slave.W), ("W_m", master.W), ("W_s", slave.W),
                            ("pc_m", master.port.state.damping), ("pc_s", slave.port.state.damping),
                            ("contact", contact), ("drift_s", [getattr(s, "drift", 0.0) for s in slave.half.s])):
                log[name].append(np.copy(v))
        ext = tau_ext * math.sin(2 * math.pi * t)
        plant.step(tau_m, tau_s, muscles(hand, path_params, t, vert, x_h, dx_h, f_h), ext + zero_m, ext + zero_s)
        if not np.all(np.isfinite(plant.d.qpos)):
            break
    out = {n: np.array(v) for n, v in log.items()}
    out["rho"], out["E_net_min_J"], out["E_step_max_J"] = rho, E_net_min, E_step_max
    out["similarity_residual"] = resid  # 0: x_m = rho x_s exactly on the 1:1 joint map; else e_P is approximate
    out["channel"] = {"forward": fwd.stats(), "backward": bwd.stats()}
    return out


class AppliedSite:
    """One site of the paper's method split causally (``endob-applied``) on a pair of arms.

    Each step it sends (before computing: a wire then pairs the readings of the same step) its reading (q, dq,
    f, contact) and the task acceleration v = A tau and torque tau it applied at its previous step. It then
    updates its observers for its previous step (deferred: it now holds the other site's v of the step whose
    reading it paired with then) with u_P, u_F of the two applied v's (teleop_mj.laws.task_space.combine),
    evaluates the pair's nominal model at its reading and the other's as received (the other at rest before the
    first packet), runs the law (task_space.law_step) and applies its own row. On a wire this is the
    centralised loop bit for bit (tests/test_arm_network.py)."""

    def __init__(self, side, law, L_P, L_F, nominal: Nominal, dt):
        self.side, self.law, self.nominal, self.dt = side, law, nominal, dt
        self.L_P, self.L_F = np.asarray(L_P, dtype=float), np.asarray(L_F, dtype=float)
        p = nominal.pair
        self.me, self.other = (p.master, p.slave) if side == "master" else (p.slave, p.master)
        key = p.model.key_qpos[p.rest]
        self.rest_other = (key[self.other.qpos].copy(), np.zeros(self.other.n), np.zeros(p.k), 0.0,
                           np.zeros(p.k), np.zeros(self.other.n))
        self.q_rest_m, self.q_rest_s = key[p.master.qpos], key[p.slave.qpos]
        k = p.k
        self.z_P, self.z_F = np.zeros((k, len(self.L_P))), np.zeros((k, len(self.L_F)))
        self.force_loop = False
        self.v = np.zeros(k)  # the task acceleration A tau of the torque applied at the previous step
        self.tau = np.zeros(self.me.n)
        self.pending = None  # the previous step's (eps_P, eps_F, contact, f_1n, f_2n), its update deferred

    def send(self, q, dq, f, contact) -> tuple:
        return (q, dq, f, 1.0 if contact else 0.0, self.v, self.tau)

    def step(self, q, dq, f, contact, remote):
        c = self.law
        q_o, dq_o, f_o, contact_o, v_o, _tau_o = remote if remote is not None else self.rest_other
        if self.pending is not None:
            eps_P, eps_F, was, f_1n, f_2n = self.pending
            v_m, v_s = (self.v, v_o) if self.side == "master" else (v_o, self.v)
            u_P_a, u_F_a = ts.combine(c, v_m, v_s)
            self.z_P, self.z_F = ts.observe(self.L_P, self.z_P, eps_P, self.L_F, self.z_F, eps_F, was,
                                            u_P_a + f_1n, u_F_a + f_2n, self.dt)
        if self.side == "master":
            q_m, dq_m, f_h, q_s, dq_s, f_e = q, dq, f, q_o, dq_o, f_o
        else:
            q_m, dq_m, f_h, q_s, dq_s, f_e = q_o, dq_o, f_o, q, dq, f
        tm, tsl = self.nominal.evaluate(q_m, dq_m, q_s, dq_s)
        a_m0 = ts.drift(tm.A, tm.c, tm.J, f_h, tm.dJdq)
        a_s0 = ts.drift(tsl.A, tsl.c, tsl.J, f_e, tsl.dJdq)
        tau0_m = ts.hold_torque(tm.c, tm.J, f_h, dq_m, c.k_null, self.q_rest_m - q_m, c.k_post)
        tau0_s = ts.hold_torque(tsl.c, tsl.J, f_e, dq_s, c.k_null, self.q_rest_s - q_s, c.k_post)
        p = self.nominal.pair
        # the hand grips, so its contact always holds: the force loop always runs (as physics.arm.simulate)
        (tau_m, tau_s, _u_P, _u_F, d_P_hat, d_F_hat, e_P, _de_P, e_F, eps_P, eps_F, self.z_F, f_1n, f_2n, lam2_m,
         lam2_s, _cm, _cs, _sat) = ts.law_step(c, self.L_P, self.z_P, self.L_F, self.z_F, self.force_loop, tm.x,
                                               tm.dx, tsl.x, tsl.dx, f_h, f_e, True, tm.A, tsl.A, tm.J, tsl.J,
                                               a_m0, a_s0, tau0_m, tau0_s, p.master.lo, p.master.hi, p.slave.lo,
                                               p.slave.hi)
        self.force_loop = True
        self.pending = (eps_P, eps_F, True, f_1n, f_2n)
        mine = tm if self.side == "master" else tsl
        self.tau = tau_m if self.side == "master" else tau_s
        self.v = ts.matvec(mine.A, self.tau)
        self.d_P_hat, self.d_F_hat, self.e_P, self.e_F = d_P_hat, d_F_hat, e_P, e_F
        self.saturated = bool(np.any(self.tau >= self.me.hi) or np.any(self.tau <= self.me.lo))
        return self.tau


def simulate_applied(path, law, *, L_P, L_F, hand, path_params, duration, K_h, D_h, K_e, D_e, delay=0.0,
                     delay_back=None, jitter=0.0, loss=0.0, seed=0, plant_model=None, nominal_model=None,
                     tau_ext=0.0, perturb=None, log_every=10):
    """The paper's method split causally over a channel (``AppliedSite`` at each end); the arguments as
    teleop_mj.physics.arm.simulate's. Returns a dict of arrays logged every ``log_every`` steps: the true
    task-space e_P, e_F (from the plant's state, not a site's view) and each site's estimates."""
    plant = Plant(path, K_h=K_h, D_h=D_h, K_e=K_e, D_e=D_e, model=plant_model)
    p = plant.pair
    dt = float(p.model.opt.timestep)
    sites = {s: AppliedSite(s, law, L_P, L_F, Nominal(path, p, model=nominal_model), dt) for s in ("master", "slave")}
    truth = Nominal(path, p, model=nominal_model)  # only for the logged task positions (the same x as the sites')
    fwd, bwd = links(dt, delay, delay_back, jitter, loss, seed)
    vert = p.axes.index("z") if "z" in p.axes else 0
    zero_m, zero_s = np.zeros(p.master.n), np.zeros(p.slave.n)
    log: dict[str, list] = {n: [] for n in ("t", "e_P", "e_F", "x_m", "x_s", "f_h", "f_e", "tau_m", "tau_s",
                                            "d_P_hat_m", "d_P_hat_s", "d_F_hat_m", "d_F_hat_s", "saturated", "s_e",
                                            "contact", "q_m", "q_s")}
    M, S = sites["master"], sites["slave"]
    for j in range(int(round(duration / dt))):
        t = j * dt
        if perturb is not None:
            perturb(t, plant.m)
        q_m, dq_m, q_s, dq_s = plant.state()
        f_h, f_e, _, _, contact, x_h, dx_h = plant.couplings()
        fwd.push(j, t, M.send(q_m, dq_m, f_h, True))
        bwd.push(j, t, S.send(q_s, dq_s, f_e, contact))
        at_m, at_s = bwd.pull(j), fwd.pull(j)
        tau_m = M.step(q_m, dq_m, f_h, True, None if at_m is None else at_m.payload)
        tau_s = S.step(q_s, dq_s, f_e, contact, None if at_s is None else at_s.payload)
        if j % log_every == 0:
            tm, tsl = truth.evaluate(q_m, dq_m, q_s, dq_s)
            for name, v in (("t", t), ("e_P", tm.x - law.alpha * tsl.x), ("e_F", f_h + law.beta * f_e),
                            ("x_m", tm.x), ("x_s", tsl.x), ("f_h", f_h), ("f_e", f_e), ("tau_m", tau_m),
                            ("tau_s", tau_s), ("d_P_hat_m", M.d_P_hat), ("d_P_hat_s", S.d_P_hat),
                            ("d_F_hat_m", M.d_F_hat), ("d_F_hat_s", S.d_F_hat),
                            ("saturated", M.saturated or S.saturated), ("s_e", body_height(plant)),
                            ("contact", contact), ("q_m", q_m), ("q_s", q_s)):
                log[name].append(np.copy(v))
        ext = tau_ext * math.sin(2 * math.pi * t)
        plant.step(tau_m, tau_s, muscles(hand, path_params, t, vert, x_h, dx_h, f_h), ext + zero_m, ext + zero_s)
        if not np.all(np.isfinite(plant.d.qpos)):
            break
    out = {n: np.array(v) for n, v in log.items()}
    out["channel"] = {"forward": fwd.stats(), "backward": bwd.stats()}
    return out
