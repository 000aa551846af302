"""Warnings of a run: what makes a finished ("ok") run's numbers suspect (summary.json -> ``warnings``,
``Result.health`` in the API: both are ``check``'s list, computed once per Result).

A run can finish without diverging and still mean nothing: with ``--set sensors.f_noise=0.5`` the
motors are saturated 71 % of the time, e_P is 0.1 m and the body never lifts. ``check`` names such
runs, one sentence per finding; the CLI prints them on stderr after the table. The thresholds, and
why (levels measured on the default 10 s lift run, dt = 1e-4 s, every method):

* **Saturation.** More than ``SATURATED_MAX`` = 5 % of the logged control steps after the first
  ``SATURATION_SKIP`` = 0.1 s have |tau| at the limit teleop.tau_max. The default run saturates
  0.4 % there (contact onset and touch-down); the first 0.1 s is left out because the start
  transient saturates for ~3 ms, which would dominate a short run.
* **A lift that never happened.** The operator's steady force on the master is at most
  b_h A / lambda_h (eq. (4) at rest with s_h = 0, A = operator.s_ref_amp), so the slave can press
  with f_e up to b_h A / (lambda_h beta). The body is expected to lift when M_e g is at most
  ``LIFT_MARGIN`` = 0.9 of what the desired path reaches before it turns, b_h A (1 - e^-t_turn) /
  (lambda_h beta), at about t_lift = -ln(1 - M_e g lambda_h beta / (b_h A)) (1.50 s in the default
  run, which lifts at 1.69 s). The warning fires when such a run lasted past t_lift + 1 s and s_e
  never crossed 1 mm. Not checked for lambda_h = 0 or A = 0.
* **Tracking far above its usual level.** RMS of |e_P| in the ``steady`` window (t >= 1 s, turns
  left out) above ``E_P_RMS_MAX`` = 1e-2 m, or RMS of |e_F| there above ``E_F_RMS_MAX`` = 1 N. The
  default run's levels are 2.2e-4 m / 1.7e-3 N (endob), 2.3e-4 m / 1.3e-2 N (ndob), 6.4e-4 m /
  7.8e-2 N (baseline, the worst): the thresholds are 15x and 13x above the worst method. Runs shorter
  than 1 s have no steady window and are not checked.
* **A passivity layer's promise** (`endob-passive`): min E_net of its ports below minus one period's port
  energy.
* **TDPA's guarantee** (passivity.tdpa on): a cap of its controllers bound, or min E_net fell below minus
  one period's port energy E_step_max_J; and the carried remainder: the deficit the controllers asked of
  saturated motors and carried (tdpa_carried_max_m_J, _s_J) grew past E_step_max_J.
* **MuJoCo warnings** of any kind, and a run that **diverged** or was **interrupted** (its metrics
  cover only the part before it stopped).
"""

from __future__ import annotations

import math

import numpy as np

from teleop_mj.metrics import BLOCK, LIFT_THRESHOLD

SATURATED_MAX = 0.05  # fraction of control steps
SATURATION_SKIP = 0.1  # s: the start transient
LIFT_MARGIN = 0.9  # M_e g at most this fraction of the force the operator's path reaches
LIFT_SLACK = 1.0  # s after the estimated lift-off before "never lifted" is said
E_P_RMS_MAX = 1e-2  # m
E_F_RMS_MAX = 1.0  # N


def expected_lift_s(scenario) -> float | None:
    """When the operator's path should lift the body (the estimate above), or None if it should not."""
    op, body, beta = scenario.operator, scenario.body, scenario.teleop.beta
    if op.lambda_h == 0 or op.s_ref_amp == 0:
        return None
    need = body.M_e * body.g * op.lambda_h * beta / (op.b_h * op.s_ref_amp)  # fraction of A the path must reach
    if need > LIFT_MARGIN * (1.0 - math.exp(-op.t_turn)):
        return None
    return -math.log(1.0 - need)


def saturated_fraction_late(result) -> float | None:
    """The fraction of logged control steps after SATURATION_SKIP at the torque limit (the saturation
    warning fires above SATURATED_MAX); None for a run that logged nothing after it."""
    n = sat = 0.0
    for b in result.blocks(("t", "saturated"), BLOCK):  # block by block: flat memory, exact (0/1 summed)
        late = b["t"] >= SATURATION_SKIP
        n += int(late.sum())
        sat += float(np.sum(b["saturated"][late]))
    return sat / n if n else None


def check(result, metrics: dict) -> list[str]:
    """The warnings of ``result`` (with its computed ``metrics``), as sentences; [] for a sound run."""
    out: list[str] = []
    if result.status != "ok":
        out.append(f"the run {result.status} ({result.message}): its metrics cover only the part before it stopped")
    if result.mujoco_warnings:
        names = ", ".join(f"{k} x{v}" for k, v in result.mujoco_warnings.items())
        out.append(f"MuJoCo warned ({names}): the simulation was reset or clamped somewhere")
    frac = saturated_fraction_late(result)
    if frac is not None:
        if frac > SATURATED_MAX:
            tau_max = result.scenario.teleop.tau_max
            out.append(f"the motors were saturated (|tau| = teleop.tau_max = {tau_max:g} N m) {frac:.0%} of the"
                       f" control steps after t = {SATURATION_SKIP:g} s (more than {SATURATED_MAX:.0%}): the"
                       " controller did not act as designed")
    t_lift = expected_lift_s(result.scenario)
    simulated = result.value("t", -1) if result.samples else 0.0
    if t_lift is not None and metrics.get("lifts") == 0 and simulated > t_lift + LIFT_SLACK:
        out.append(f"the body never lifted (s_e stayed below {LIFT_THRESHOLD * 1e3:g} mm), though the operator's"
                   f" path should lift it at t ~ {t_lift:.2f} s (the force scale beta lets f_e reach M_e g)")
    for sig, limit, unit in (("e_P", E_P_RMS_MAX, "m"), ("e_F", E_F_RMS_MAX, "N")):
        rms = metrics.get(f"{sig}_rms_steady")
        if rms is not None and rms > limit:
            out.append(f"{sig} is far above its usual level: RMS {rms:.3g} {unit} in the steady window"
                       f" (more than {limit:g} {unit})")
    out.extend(passivity_warnings(result, metrics))
    return out


def passivity_warnings(result, metrics: dict) -> list[str]:
    """TDPA on: a cap of its controllers bound (passivity.a_max at the impedance ports, coupling.dv_max at
    the admittance ones), or min E_net fell below minus one control period's port energy (E_step_max_J);
    and, apart, the carried remainder grew: the deficit the motors' clip left in W (tdpa_carried_max_*_J,
    teleop_mj.laws.passivity.book) past E_step_max_J."""
    from teleop_mj.control.registry import PASSIVE

    if getattr(result, "controller", None) in PASSIVE and not result.scenario.passivity.tdpa:  # a layer of its own
        e_min, e_step = metrics.get("E_net_min_J"), metrics.get("E_step_max_J", 0.0)
        if e_min is not None and e_min < -e_step:
            return [f"passivity was not kept: {result.controller}'s layer let its ports' balance fall to E_net ="
                    f" {e_min:.3g} J (one period's port energy: {e_step:.3g} J; min E_2port ="
                    f" {metrics.get('E_2port_min_J', float('nan')):.3g} J): its damping is capped"
                    f" (passivity.a_max, docs/passivity_layer.md)"]
        return []
    if not result.scenario.passivity.tdpa or metrics.get("tdpa_capped_fraction_m") is None:
        return []
    fm, fs = metrics["tdpa_capped_fraction_m"], metrics["tdpa_capped_fraction_s"]
    e_min, e_step = metrics.get("E_net_min_J"), metrics.get("E_step_max_J", 0.0)
    out = []
    if (fm > 0 or fs > 0) or (e_min is not None and e_min < -e_step):
        out.append(f"passivity was not guaranteed: TDPA's controllers hit their cap (passivity.a_max,"
                   f" coupling.dv_max) in {fm:.1%} (master) and {fs:.1%} (slave) of the control steps; worst"
                   f" E_net = {e_min:.3g} J (one period's port energy: {e_step:.3g} J)")
    cm, cs = metrics.get("tdpa_carried_max_m_J") or 0.0, metrics.get("tdpa_carried_max_s_J") or 0.0
    if max(cm, cs) > e_step:
        out.append(f"TDPA's dissipation was cut by the motors' torque limit and the remainder grew: up to {cm:.3g} J"
                   f" (master) and {cs:.3g} J (slave) carried in the observers' balance, more than one period's port"
                   f" energy ({e_step:.3g} J); the motors could not keep the channel passive (worst E_net = {e_min:.3g} J)")
    return out
