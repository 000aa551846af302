"""The paper's method on n-DOF arms, in task space: eqs. (7), (10)-(14) and (19)-(28) as functions of arrays.

docs/robots.md derives every line. A master arm of n_m joints and a slave arm of n_s joints, each with its
end-effector at a site; k task axes (a subset of x, y, z in the world frame). Per side, with the nominal
model's joint-space mass matrix M_n, bias forces c_n (Coriolis, centrifugal, gravity, passive), site
Jacobian J (k x n) and its rate dJ dq (all evaluated at the measured state by teleop_mj.physics.arm):

    A = J M_n^-1                                  (k x n)
    a_0 = dJ dq - A (c_n + J^T f)                 the end-effector's nominal acceleration without the motor
    e_P = x_m - alpha x_s,  e_F = f_h + beta f_e  (k-vectors)
    dde_P = u_P + f_1n + d_P,  u_P = A_m tau_m - alpha A_s tau_s,          f_1n = a_m0 - alpha a_s0
     de_F = u_F + f_2n + d_F,  u_F = D_hn A_m tau_m + beta D_en A_s tau_s, f_2n = D_hn a_m0 + beta D_en a_s0

D_hn, D_en are diagonal (one contact damping per axis), held here as k-vectors. The observers and the TSM law
act per axis: k copies of the lever's scalar laws (teleop_mj.laws.observer, teleop_mj.laws.tsm), written here
over arrays; tests/laws/test_task_space.py holds each against its scalar law. The torque map (14) is per axis
the lever's 2 x 2 solve for v_m = A_m tau_m and v_s = A_s tau_s, then tau = A^+ v, with damped least squares
near a singularity and a null-space term for a redundant arm (n > k).

Rules (beyond teleop_mj.laws'): arguments are float64 numpy arrays (vectors, k x n matrices) and floats;
every product and sum is an explicit loop in a fixed order (no BLAS, no LAPACK: numba's linalg needs
SciPy, and an explicit loop gives the same bits in Python and in a kernel); square roots by math.sqrt, never
``x ** 0.5`` (numba folds a literal 0.5 power into sqrt, which libm's pow does not always match); results are
new arrays. Every function is ``jitable(inline="never")``: numba 0.68's own inlining of these array functions into one another
trips its IR checks (teleop_mj.laws.jitable says why "never" is the safe choice).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from teleop_mj.laws import jitable

# the law's constants, per axis where an array: alpha, beta; D_hn and beta D_en (k-vectors); the TSM gains
# of teleop_mj.laws.tsm (gamma2 = 2 - gamma, inv_c1g = 1 / (c_1 gamma)); the damped least squares' eps_rel
# and lam_rel (``damping``); the null-space term's joint damping k_null [N m s/rad] and posture stiffness
# k_post [N m/rad] (``hold_torque``)
Law = namedtuple("Law", (
    "alpha", "beta", "D_hn", "bD_en", "c_1", "gamma", "gamma2", "inv_c1g", "K_P", "eta_1", "rho_1", "eta_2",
    "rho_2", "K_F", "eps_rel", "lam_rel", "k_null", "k_post"))


def constants(tsm, *, alpha, beta, D_hn, D_en, k, eps_rel=0.05, lam_rel=0.05, k_null=0.0, k_post=0.0) -> Law:
    """The law's constants from the TSM gains ``tsm`` (teleop_mj.params.TSM) and the scalings; D_hn, D_en:
    a float (the same on every axis) or k floats."""
    D_h = np.broadcast_to(np.asarray(D_hn, dtype=np.float64), (k,)).copy()
    D_e = np.broadcast_to(np.asarray(D_en, dtype=np.float64), (k,)).copy()
    return Law(float(alpha), float(beta), D_h, beta * D_e, tsm.c_1, tsm.gamma, 2.0 - tsm.gamma,
               1.0 / (tsm.c_1 * tsm.gamma), tsm.K_P, tsm.eta_1, tsm.rho_1, tsm.eta_2, tsm.rho_2, tsm.K_F,
               float(eps_rel), float(lam_rel), float(k_null), float(k_post))


# ------------------------------------------------------------------ linear algebra, explicit loops
@jitable(inline="never")
def matvec(A, x):
    """A x."""
    k, n = A.shape
    y = np.zeros(k)
    for i in range(k):
        s = 0.0
        for j in range(n):
            s += A[i, j] * x[j]
        y[i] = s
    return y


@jitable(inline="never")
def matTvec(A, y):
    """A^T y."""
    k, n = A.shape
    x = np.zeros(n)
    for j in range(n):
        s = 0.0
        for i in range(k):
            s += A[i, j] * y[i]
        x[j] = s
    return x


@jitable(inline="never")
def gram(A, lam2):
    """A A^T + lam2 I (k x k, symmetric positive definite when A has full row rank or lam2 > 0)."""
    k, n = A.shape
    G = np.zeros((k, k))
    for i in range(k):
        for j in range(i + 1):
            s = 0.0
            for c in range(n):
                s += A[i, c] * A[j, c]
            G[i, j] = s
            G[j, i] = s
        G[i, i] += lam2
    return G


@jitable(inline="never")
def cholesky_solve(G, b):
    """G^-1 b for a symmetric positive definite G, by Cholesky G = L L^T (NaN if G is not positive definite)."""
    k = G.shape[0]
    L = np.zeros((k, k))
    for i in range(k):
        for j in range(i + 1):
            s = G[i, j]
            for c in range(j):
                s -= L[i, c] * L[j, c]
            if i == j:
                L[i, i] = math.sqrt(s) if s > 0.0 else np.nan
            else:
                L[i, j] = s / L[j, j]
    y = np.zeros(k)
    for i in range(k):
        s = b[i]
        for c in range(i):
            s -= L[i, c] * y[c]
        y[i] = s / L[i, i]
    x = np.zeros(k)
    for i in range(k - 1, -1, -1):
        s = y[i]
        for c in range(i + 1, k):
            s -= L[c, i] * x[c]
        x[i] = s / L[i, i]
    return x


@jitable(inline="never")
def eig_min_max(G):
    """(smallest, largest) eigenvalue of a symmetric k x k G (cyclic Jacobi rotations; k <= 6 here)."""
    k = G.shape[0]
    S = G.copy()
    for _sweep in range(50):
        off = 0.0
        for i in range(k):
            for j in range(i + 1, k):
                off += S[i, j] * S[i, j]
        scale = 0.0
        for i in range(k):
            scale += S[i, i] * S[i, i]
        if off <= 1e-30 * scale or off == 0.0:
            break
        for p in range(k):
            for q in range(p + 1, k):
                if S[p, q] == 0.0:
                    continue
                theta = (S[q, q] - S[p, p]) / (2.0 * S[p, q])
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for r in range(k):  # S <- S R (columns p, q)
                    srp, srq = S[r, p], S[r, q]
                    S[r, p] = c * srp - s * srq
                    S[r, q] = s * srp + c * srq
                for r in range(k):  # S <- R^T S (rows p, q)
                    spr, sqr = S[p, r], S[q, r]
                    S[p, r] = c * spr - s * sqr
                    S[q, r] = s * spr + c * sqr
    lo = S[0, 0]
    hi = S[0, 0]
    for i in range(1, k):
        lo = S[i, i] if S[i, i] < lo else lo
        hi = S[i, i] if S[i, i] > hi else hi
    return lo, hi


# ------------------------------------------------------------------ the error dynamics, eqs. (11)-(13)
@jitable(inline="never")
def drift(A, c, J, f, dJdq):
    """a_0 = dJ dq - A (c + J^T f): the end-effector's nominal acceleration with no motor torque, f the force
    the end-effector exerts on its contact (f_h at the master, f_e at the slave; k-vector)."""
    return dJdq - matvec(A, c + matTvec(J, f))


@jitable(inline="never")
def nominal_terms(c, a_m0, a_s0):
    """(f_1n, f_2n) of eqs. (10), (12) per axis from the sides' drifts (``drift``)."""
    f_1n = a_m0 - c.alpha * a_s0
    f_2n = c.D_hn * a_m0 + c.bD_en * a_s0
    return f_1n, f_2n


@jitable(inline="never")
def virtual(c, A_m, A_s, tau_m, tau_s):
    """(u_P, u_F) that the torques produce: eqs. (11), (13), u_P = A_m tau_m - alpha A_s tau_s,
    u_F = D_hn A_m tau_m + beta D_en A_s tau_s."""
    return combine(c, matvec(A_m, tau_m), matvec(A_s, tau_s))


# ------------------------------------------------------------------ the torque map, eq. (14)
@jitable(inline="never")
def split(c, u_P, u_F):
    """(v_m, v_s) = (A_m tau_m, A_s tau_s) that give (u_P, u_F): per axis the lever's 2 x 2 solve of
    u_P = v_m - alpha v_s, u_F = D_hn v_m + beta D_en v_s."""
    den = c.bD_en + c.alpha * c.D_hn
    return (c.bD_en * u_P + c.alpha * u_F) / den, (u_F - c.D_hn * u_P) / den


@jitable(inline="never")
def damping(A, J, eps_rel, lam_rel):
    """The damped least squares' lam^2 for A, and J's conditioning sigma_min(J) / sigma_rms(J) (0 at a singularity).

    The singularity is the kinematics': J's (A = J M^-1 also carries M^-1, whose spread between heavy shoulder
    and light wrist joints makes A ill-conditioned on a sound pose). sigma_rms = sqrt(trace(J J^T) / k). lam^2 = 0
    while the conditioning is >= eps_rel; below, it rises as lam_max^2 (1 - (cond / eps_rel)^2) (Chiaverini's
    ramp, continuous at eps_rel), lam_max = lam_rel times A's own scale sqrt(trace(A A^T) / k) (A has units)."""
    k = J.shape[0]
    G = gram(J, 0.0)
    tr = 0.0
    for i in range(k):
        tr += G[i, i]
    lo, _hi = eig_min_max(G)
    smin2 = lo if lo > 0.0 else 0.0
    cond = math.sqrt(smin2 * k / tr) if tr > 0.0 else 0.0
    if cond >= eps_rel:
        return 0.0, cond
    GA = gram(A, 0.0)
    trA = 0.0
    for i in range(k):
        trA += GA[i, i]
    return lam_rel * lam_rel * (trA / k) * (1.0 - (cond / eps_rel) ** 2), cond


@jitable(inline="never")
def pinv_apply(A, v, lam2):
    """A^+ v = A^T (A A^T + lam^2 I)^-1 v: the least-norm torque giving A tau = v (damped when lam^2 > 0)."""
    return matTvec(A, cholesky_solve(gram(A, lam2), v))


@jitable(inline="never")
def null_space(A, tau0, lam2):
    """(I - A^+ A) tau0: the part of tau0 that changes no task acceleration (A of it is 0 when lam^2 = 0)."""
    return tau0 - pinv_apply(A, matvec(A, tau0), lam2)


@jitable(inline="never")
def hold_torque(c_n, J, f, dq, k_null, e_q, k_post):
    """tau_0 = c_n + J^T f - k_null dq + k_post e_q: the torque that holds an arm still against its bias and contact
    forces, damped, and pulled back to its rest posture (e_q = q_rest - q); its null-space part keeps a redundant
    arm's self-motion at rest and from drifting under disturbances (``side_torque``)."""
    return c_n + matTvec(J, f) - k_null * dq + k_post * e_q


@jitable(inline="never")
def side_torque(A, J, v, tau0, eps_rel, lam_rel):
    """One side's torque for its task acceleration v: (tau, lam^2, conditioning). tau = A^+ v, damped near a
    singularity (``damping``), plus on a redundant arm (n > k) the null-space term (I - A^+ A) tau0."""
    lam2, ratio = damping(A, J, eps_rel, lam_rel)
    tau = pinv_apply(A, v, lam2)
    if A.shape[1] > A.shape[0]:
        tau = tau + null_space(A, tau0, lam2)
    return tau, lam2, ratio


@jitable(inline="never")
def clip(tau, lo, hi):
    """The motors' limits per joint: (clipped torques, any clipped)."""
    out = tau.copy()
    sat = False
    for i in range(tau.shape[0]):
        if tau[i] > hi[i]:
            out[i] = hi[i]
            sat = True
        elif tau[i] < lo[i]:
            out[i] = lo[i]
            sat = True
    return out, sat


# ------------------------------------------------------------------ the contact laws, eqs. (2)-(3), per axis
@jitable(inline="never")
def grip(K, D, x_m, dx_m, x_h, dx_h):
    """f_h per axis for a hand that grips the master's end-effector: D_h (dx_m - dx_h) + K_h (x_m - x_h), both
    signs (a grip pulls as well as pushes), with x_h, x_m the displacements from the rest pose."""
    return D * (dx_m - dx_h) + K * (x_m - x_h)


@jitable(inline="never")
def push(K, D, n, p_s, v_s, p_e, v_e):
    """f_e (world 3-vector) of a one-sided contact along the unit normal n (the direction the slave pushes the
    environment): delta = n . (p_s - p_e) > 0 in contact, P = K delta + D d(delta)/dt, clipped at 0 (a contact
    cannot pull), f_e = P n. Returns (f_e, in contact)."""
    delta = n[0] * (p_s[0] - p_e[0]) + n[1] * (p_s[1] - p_e[1]) + n[2] * (p_s[2] - p_e[2])
    f = np.zeros(3)
    if delta <= 0.0:
        return f, False
    ddelta = n[0] * (v_s[0] - v_e[0]) + n[1] * (v_s[1] - v_e[1]) + n[2] * (v_s[2] - v_e[2])
    P = K * delta + D * ddelta
    if P > 0.0:
        f[0], f[1], f[2] = P * n[0], P * n[1], P * n[2]
    return f, True


# ------------------------------------------------------------------ the observers (19)-(20), per axis
@jitable(inline="never")
def observer_reset(L, y):
    """Restart each axis so that d_hat starts from 0 at its output y: z = -L y (rows: axes, columns: orders)."""
    k, r = y.shape[0], L.shape[0]
    z = np.zeros((k, r))
    for a in range(k):
        for i in range(r):
            z[a, i] = -L[i] * y[a]
    return z


@jitable(inline="never")
def observer_estimate(L, z, y):
    """eps = z + L y per axis (eq. 19); d_hat is eps[:, 0]."""
    k, r = z.shape
    eps = np.zeros((k, r))
    for a in range(k):
        for i in range(r):
            eps[a, i] = z[a, i] + L[i] * y[a]
    return eps


@jitable(inline="never")
def observer_update(L, z, eps, v, dt):
    """z <- z + dt (eps[i + 1] - l^i (eps[0] + v)) per axis (eq. 20), eps[r] = 0, v = u + f_n applied."""
    k, r = z.shape
    out = np.zeros((k, r))
    for a in range(k):
        w = eps[a, 0] + v[a]
        for i in range(r):
            nxt = eps[a, i + 1] if i + 1 < r else 0.0
            out[a, i] = z[a, i] + dt * (nxt - L[i] * w)
    return out


# ------------------------------------------------------------------ the TSM law (26)-(28), per axis
@jitable(inline="never")
def position_law(c, e_P, de_P, f_1n, d_P_hat):
    """(u_P, sigma) per axis: eqs. (26)-(27), |x|^p sign(x) written out (continuous through 0)."""
    k = e_P.shape[0]
    u = np.zeros(k)
    sig = np.zeros(k)
    for a in range(k):
        de = de_P[a]
        m = abs(de)
        sigma = e_P[a] + c.c_1 * (m**c.gamma if de >= 0.0 else -(m**c.gamma))
        reach = c.inv_c1g * (m**c.gamma2 if de >= 0.0 else -(m**c.gamma2))
        tsm = c.eta_1 * (sigma**c.rho_1 if sigma >= 0.0 else -((-sigma) ** c.rho_1))
        u[a] = -f_1n[a] - d_P_hat[a] - reach - c.K_P * sigma - tsm
        sig[a] = sigma
    return u, sig


@jitable(inline="never")
def force_law(c, e_F, f_2n, d_F_hat):
    """u_F per axis: eq. (28)."""
    k = e_F.shape[0]
    u = np.zeros(k)
    for a in range(k):
        e = e_F[a]
        tsm = c.eta_2 * (e**c.rho_2 if e >= 0.0 else -((-e) ** c.rho_2))
        u[a] = -f_2n[a] - d_F_hat[a] - tsm - c.K_F * e
    return u


# ------------------------------------------------------------------ one control step, centralised
@jitable(inline="never")
def combine(c, v_m, v_s):
    """(u_P, u_F) of the sides' task accelerations v_m = A_m tau_m, v_s = A_s tau_s: eqs. (11), (13)
    (``virtual`` on torques; a split site receives the other side's v in its packets)."""
    return v_m - c.alpha * v_s, c.D_hn * v_m + c.bD_en * v_s


@jitable(inline="never")
def law_step(c, L_P, z_P, L_F, z_F, force_loop, x_m, dx_m, x_s, dx_s, f_h, f_e, contact, A_m, A_s, J_m, J_s,
             a_m0, a_s0, tau0_m, tau0_s, lo_m, hi_m, lo_s, hi_s):
    """The law of a step without the observers' update: errors (7) and f_1n, f_2n (10), (12); the observers'
    estimates (an empty L: no observer, d_hat = 0; the force observer restarted at contact onset); the law
    (26)-(28), u_F = 0 out of contact; the torque map (14) per side with its damping and null-space term; the
    motors' limits. ``observe`` then updates the observers with the virtual inputs really applied.

    Returns (tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, e_P, de_P, e_F, eps_P, eps_F, z_F, f_1n, f_2n, lam2_m,
    lam2_s, cond_m, cond_s, saturated); z_F is the force observer's state after a restart at contact onset."""
    k = x_m.shape[0]
    e_P = x_m - c.alpha * x_s
    de_P = dx_m - c.alpha * dx_s
    e_F = f_h + c.beta * f_e
    f_1n, f_2n = nominal_terms(c, a_m0, a_s0)
    d_P_hat = np.zeros(k)
    eps_P = z_P
    if L_P.shape[0] > 0:
        eps_P = observer_estimate(L_P, z_P, de_P)
        d_P_hat = eps_P[:, 0].copy()
    u_P, _sigma = position_law(c, e_P, de_P, f_1n, d_P_hat)
    d_F_hat = np.zeros(k)
    u_F = np.zeros(k)
    eps_F = z_F
    if contact:
        if L_F.shape[0] > 0:
            if not force_loop:
                z_F = observer_reset(L_F, e_F)
            eps_F = observer_estimate(L_F, z_F, e_F)
            d_F_hat = eps_F[:, 0].copy()
        u_F = force_law(c, e_F, f_2n, d_F_hat)
    v_m, v_s = split(c, u_P, u_F)
    tau_m, lam2_m, cond_m = side_torque(A_m, J_m, v_m, tau0_m, c.eps_rel, c.lam_rel)
    tau_s, lam2_s, cond_s = side_torque(A_s, J_s, v_s, tau0_s, c.eps_rel, c.lam_rel)
    tau_m, sat_m = clip(tau_m, lo_m, hi_m)
    tau_s, sat_s = clip(tau_s, lo_s, hi_s)
    return (tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, e_P, de_P, e_F, eps_P, eps_F, z_F, f_1n, f_2n, lam2_m,
            lam2_s, cond_m, cond_s, sat_m or sat_s)


@jitable(inline="never")
def observe(L_P, z_P, eps_P, L_F, z_F, eps_F, contact, v_P, v_F, dt):
    """The observers' update (20) of a step: v_P = u_P + f_1n, v_F = u_F + f_2n with the virtual inputs of the
    torques really applied; the force observer only in contact. Returns (z_P, z_F)."""
    if L_P.shape[0] > 0:
        z_P = observer_update(L_P, z_P, eps_P, v_P, dt)
    if contact and L_F.shape[0] > 0:
        z_F = observer_update(L_F, z_F, eps_F, v_F, dt)
    return z_P, z_F


@jitable(inline="never")
def control_step(c, L_P, z_P, L_F, z_F, force_loop, dt, x_m, dx_m, x_s, dx_s, f_h, f_e, contact, A_m, A_s, J_m,
                 J_s, a_m0, a_s0, tau0_m, tau0_s, lo_m, hi_m, lo_s, hi_s):
    """The paper's centralised step on arrays, as teleop_mj.laws.tsm.step for the lever: ``law_step``, then
    ``observe`` with the virtual inputs the applied torques really produce (eqs. 11, 13 on them: clipping and
    damping both change them).

    Returns (tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, e_P, de_P, e_F, z_P, z_F, in_contact, lam2_m, lam2_s,
    cond_m, cond_s, saturated)."""
    (tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, e_P, de_P, e_F, eps_P, eps_F, z_F, f_1n, f_2n, lam2_m, lam2_s,
     cond_m, cond_s, sat) = law_step(c, L_P, z_P, L_F, z_F, force_loop, x_m, dx_m, x_s, dx_s, f_h, f_e, contact,
                                     A_m, A_s, J_m, J_s, a_m0, a_s0, tau0_m, tau0_s, lo_m, hi_m, lo_s, hi_s)
    u_P_a, u_F_a = virtual(c, A_m, A_s, tau_m, tau_s)
    z_P, z_F = observe(L_P, z_P, eps_P, L_F, z_F, eps_F, contact, u_P_a + f_1n, u_F_a + f_2n, dt)
    return (tau_m, tau_s, u_P, u_F, d_P_hat, d_F_hat, e_P, de_P, e_F, z_P, z_F, contact, lam2_m, lam2_s, cond_m,
            cond_s, sat)
