"""A position-force controller in two site halves: an example of your own controller.

    teleop-mj run --controller scripts/my_controller.py:factory --no-video

The slave tracks the master's tip position (scaled by 1/alpha) with PD control and cancels the
body's measured push; the master displays the body's force scaled by beta. Both cancel their own
lever's nominal b and g. Gains in tip coordinates: K_P [N/m], K_D [N s/m].
"""

K_P, K_D = 2.0e4, 1.8e3


class Master:
    side, PAYLOAD = "master", ("q_m", "dq_m")

    def __init__(self, sc, l_m):
        self.sc, self.l = sc, l_m

    def reset(self):
        self.saturated = 0.0

    def send(self, local):
        return (local.q, local.dq)

    def step(self, local, remote):
        n, f_e = self.sc.nominal, (remote[0] if remote else 0.0)
        tau = n.b_mn_q * local.q + n.b_mn_dq * local.dq + n.g_mn - self.sc.teleop.beta * f_e * self.l
        return _clip(self, tau, self.sc.teleop.tau_max)


class Slave:
    side, PAYLOAD = "slave", ("f_e",)

    def __init__(self, sc, l_s, l_m):
        self.sc, self.l, self.l_m = sc, l_s, l_m

    def reset(self):
        self.saturated = 0.0

    def send(self, local):
        return (local.f,)

    def step(self, local, remote):
        n, a = self.sc.nominal, self.sc.teleop.alpha
        q_m, dq_m = remote if remote else (0.0, 0.0)
        push = K_P * (self.l_m * q_m / a - self.l * local.q) + K_D * (self.l_m * dq_m / a - self.l * local.dq)
        tau = n.b_sn_q * local.q + n.b_sn_dq * local.dq + n.g_sn + (local.f + push) * self.l
        return _clip(self, tau, self.sc.teleop.tau_max)


def _clip(half, tau, limit):
    half.saturated = float(abs(tau) > limit)
    return max(-limit, min(limit, tau))


def factory(scenario, *, l_m, l_s, dt):
    return Master(scenario, l_m), Slave(scenario, l_s, l_m)
