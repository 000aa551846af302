"""The one stepping loop: the Python engine, the compiled engine's Python side and the Gymnasium environment
all step a run through a ``Loop``.

Control step j (``Loop.run`` for the Python engine and the ODE reference, the environment's ``step``; the
compiled kernels run the same sequence)::

    meas = loop.measure(j)                  # state j plus the seed's noise draw j
    tau_m, tau_s = controller.step(meas)    # (the environment: plus its action)
    loop.step(j, tau_m, tau_s, saturated)   # see Loop.step

``step`` checks state j against the rig's range *before* the plant advances: a run (or an episode)
ends at the control step that reads a state outside it, with that step's torques, and its row is not
logged. Every WARNING_CHECK physics steps ``check`` looks at stop requests, MuJoCo's warnings and the
progress bar; the compiled engine calls the same ``check`` between its chunks of mj_step, draws its
noise blocks from ``sensors``, and ends through ``running`` and ``result`` like the Python engine.
"""

from __future__ import annotations

import contextlib
import time
from array import array

import numpy as np

from teleop_mj.control.form import ControllerError
from teleop_mj.engine.step import (WARNING_CHECK, ComputeDelay, Diverged, Sensors, channel_hint, check_state,
                                   check_warnings, log_row, next_row, run_result)
from teleop_mj.errors import Interrupted, check_stop, show_traceback
from teleop_mj.laws.rig import in_range
from teleop_mj.physics.plant import ContactLost
from teleop_mj.result import LOG_COLUMNS, NEXT_COLUMNS, Result


class Loop:
    """One run of ``plant`` under ``controller`` (what the log row reads: u_P, u_F, d_P_hat, d_F_hat, and for
    two sites NETWORK_COLUMNS and network_row()), its sensor noise from ``seed``.

    log_every: log every this many control steps (None: sim.log_every; 0: keep no log); stops: stop
    requests and Ctrl-C end the run (status "interrupted"), else they propagate (the environment);
    stream: a teleop_mj.result.LogStream the log goes to as the run goes (CHUNK rows at a time: memory stays
    flat), else it is kept in memory."""

    CHUNK = 4096  # rows the Python engine keeps before it hands them to the stream

    def __init__(self, scenario, plant, controller, seed: int, *, progress=None, log_every: int | None = None,
                 stops: bool = True, stream=None):
        sim = scenario.sim
        self.scenario, self.plant, self.controller, self.seed = scenario, plant, controller, seed
        self.n_steps = int(round(sim.duration / sim.dt))
        self.N = sim.steps_per_control
        self.n_control = -(-self.n_steps // self.N)  # control steps (the last may hold for fewer physics steps)
        self.L = sim.log_every if log_every is None else log_every
        self.sensors = Sensors(scenario, seed, plant.state)
        self.noisy, self.meas = self.sensors.noisy, self.sensors.meas  # without noise: the plant's state itself
        self.delay = ComputeDelay(sim.compute_delay)
        self.net_columns = tuple(getattr(controller, "NETWORK_COLUMNS", ()))
        self.hint = channel_hint(scenario) if self.net_columns else ""
        # decimated rows also carry the next control step's values; undecimated rows have them in the next row
        self.decimated = self.L > 1
        self.width = len(LOG_COLUMNS) + (len(NEXT_COLUMNS) if self.decimated else 0)
        self.log, self.net_log = array("d"), array("d")
        self.tau_m = self.tau_s = 0.0  # the torques computed at the last control step
        self.tv_m = self.tv_s = self.n_sat = 0.0  # over every control step, for a decimated log
        self.progress, self.tick, self.stops = progress, max(1, self.n_steps // 200), stops
        self.status, self.message, self.stop_signal = "ok", "", ""
        self.stream = stream
        if stream is not None:
            stream.open(scenario=scenario, controller=controller.name, seed=seed, plant=plant,
                        decimated=self.decimated, net_columns=self.net_columns)

    def measure(self, j: int):
        """The Measurement of control step j (state j sensed, steps in order from 0); closes the row a
        decimated log opened at the previous control step."""
        if self.decimated and len(self.log) % self.width:
            self.log.extend(next_row(self.plant.state))
        return self.sensors.measure(j) if self.noisy else self.meas

    def step(self, j: int, tau_m: float, tau_s: float, saturated: float) -> None:
        """Control step j with the torques computed from measure(j): the computation delay (sim.compute_delay),
        the range check of state j (Diverged), the log row, then the plant held at the applied torques for
        N physics steps (to the run's end at most), with ``check`` every WARNING_CHECK of them."""
        p, c, st = self.plant, self.controller, self.plant.state
        a_m, a_s = self.delay.apply(tau_m, tau_s)
        if self.decimated:  # what the decimated log cannot tell afterwards: every control step counts
            self.tv_m += abs(tau_m - self.tau_m)
            self.tv_s += abs(tau_s - self.tau_s)
            self.n_sat += saturated
        self.tau_m, self.tau_s = tau_m, tau_s
        if not in_range(st.q_m, st.q_s, p.s_h, p.s_e, st.dq_m, st.dq_s, st.f_h, st.f_e, tau_m, tau_s):
            check_state(st, p, tau_m, tau_s, self.hint)
        L = self.L
        if L and j % L == 0:
            self.log.extend(log_row(st, p, c.u_P, c.u_F, tau_m, tau_s, c.d_P_hat, c.d_F_hat, saturated, a_m, a_s))
            if self.net_columns:
                self.net_log.extend(c.network_row())
            if self.stream is not None and len(self.log) >= self.CHUNK * self.width:
                self.flush()
        k = p.k
        end = k + self.N
        for k in range(k, end if end < self.n_steps else self.n_steps):
            p.advance(a_m, a_s)
            if k % WARNING_CHECK == 0:
                self.check(k)

    def run(self) -> float:
        """The whole run, control step after control step, the controller reading each Measurement (the Python
        engine, the ODE reference): its wall time [s]; how it ended is in status and message."""
        c = self.controller
        measure, control, step = self.measure, c.step, self.step
        wall0 = time.perf_counter()
        with self.running():
            for j in range(self.n_control):
                tau_m, tau_s = control(measure(j))
                step(j, tau_m, tau_s, c.saturated)
        return time.perf_counter() - wall0

    def check(self, k: int) -> None:
        """After physics step k (every WARNING_CHECK): a stop request (Interrupted), MuJoCo's warnings
        (Diverged), the progress bar."""
        if self.stops:
            check_stop()
        check_warnings(self.plant)
        if self.progress is not None and k % self.tick == 0:
            self.progress(k / self.n_steps)

    @contextlib.contextmanager
    def running(self, on_interrupt=None):
        """Run the body; how it ended into status, message and stop_signal: "diverged" (the range, a lost
        contact, MuJoCo's warnings), "failed" (a user's controller), "interrupted" (``on_interrupt()`` first)."""
        try:
            yield
        except (Diverged, ContactLost) as exc:
            self.status, self.message = "diverged", str(exc)
        except ControllerError as exc:  # a user's controller misbehaved: its message names it
            self.status, self.message = "failed", str(exc)
            show_traceback(exc)
        except (KeyboardInterrupt, Interrupted) as exc:
            if not self.stops:
                raise
            if on_interrupt is not None:
                on_interrupt()
            self.status, self.stop_signal = "interrupted", getattr(exc, "signal_name", "SIGINT")
            self.message = f"interrupted by {self.stop_signal} at t = {self.plant.t:.4f} s"

    def keep(self, rows: np.ndarray, net: np.ndarray | None) -> None:
        """Complete rows of the log (the compiled engine's, between its chunks): to the stream, else kept."""
        if self.stream is not None:
            self.stream.write(rows, net)
            return
        self.log.frombytes(np.ascontiguousarray(rows).tobytes())
        if net is not None:
            self.net_log.frombytes(np.ascontiguousarray(net[: len(rows)]).tobytes())

    def flush(self) -> None:
        """The complete rows kept so far to the stream (an open decimated row, still short of its next values,
        stays until measure() closes it)."""
        n = len(self.log) // self.width
        if n <= 0:
            return
        w, nw = self.width, len(self.net_columns)
        rows = np.frombuffer(self.log, dtype=np.float64, count=n * w).reshape(n, w).copy()
        net = np.frombuffer(self.net_log, dtype=np.float64, count=n * nw).reshape(n, nw).copy() if nw else None
        del self.log[:n * w]
        if nw:
            del self.net_log[:n * nw]
        self.stream.write(rows, net)

    def rows(self) -> tuple[np.ndarray, np.ndarray | None]:
        """The log so far (rows of LOG_COLUMNS [+ NEXT_COLUMNS]) and the network's rows; at the run's end: an
        open decimated row is closed with the state the run ended in."""
        if len(self.log) % self.width:
            self.log.extend(next_row(self.plant.state))
        rows = np.frombuffer(self.log, dtype=np.float64).reshape(-1, self.width)
        net = (np.frombuffer(self.net_log, dtype=np.float64).reshape(-1, len(self.net_columns))
               if self.net_columns else None)
        if self.stream is not None:  # the rest to the stream: the Result reads its file
            self.stream.write(rows.copy(), None if net is None else net.copy())
            del rows, net
            del self.log[:], self.net_log[:]
            return np.empty((0, self.width)), None
        return rows, net

    def result(self, rows: np.ndarray, net: np.ndarray | None, *, wall_s: float, engine: dict,
               totals: tuple[float, float, float] | None = None) -> Result:
        """The run's Result (teleop_mj.engine.step.run_result); the progress bar completes on a run that ended
        ok. totals: the compiled engine's (sum |d tau_m|, sum |d tau_s|, saturated steps), else this loop's."""
        if self.status == "ok" and self.progress is not None:
            self.progress(1.0)
        if totals is None and self.decimated:
            totals = (self.tv_m, self.tv_s, self.n_sat)
        if self.stream is not None:
            rows, net = self.stream, None
        return run_result(rows, net, scenario=self.scenario, controller=self.controller, plant=self.plant,
                          wall_s=wall_s, seed=self.seed, status=self.status, message=self.message,
                          stop_signal=self.stop_signal, totals=totals if self.decimated else None, engine=engine)
