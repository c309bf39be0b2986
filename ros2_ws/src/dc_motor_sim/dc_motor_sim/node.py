"""ROS 2 node that runs the DC motor core in lock-step with its controller or in real time.

The node only adapts ``dc_motor_sim.motor`` (the model) and ``dc_motor_sim.settings`` (the
parameters) to topics: callbacks convert and store, ``MotorSimNode._advance`` is the one
place that steps the motor and publishes a sample.

Topics (relative names; units rad, rad/s, V; every stamp is the sample time t_k):

- publishes ``encoder``, ``applied_voltage`` (unless ``publish_applied_voltage`` is false),
  ``ground_truth``, ``/clock`` (in that order for each sample: the one the loop answers
  first), ``ground_truth/parameters`` (latched) and
  ``/diagnostics`` (1 Hz wall time). ``encoder`` is the one sample message of the driver
  contract: ``position`` (the encoder reading at t_k, rad) and ``effort`` (the voltage
  applied over (t_{k-1}, t_k], V) of the joint; ``applied_voltage`` repeats that voltage for
  drivers of the two-topic form;
- subscribes ``voltage_command`` (JointState: the effort of the joint ``joint_name`` in V,
  stamp = the encoder sample it answers).
"""

from __future__ import annotations

import collections
import math
import sys
import time
from typing import Any, Counter, Deque, List, Optional, Sequence, Tuple

from dc_motor_common.joint_io import joint_index, joint_value
from dc_motor_common.node_parts import Diagnostics, publish_if_heard, publisher, wall_timer
from dc_motor_common.ros_common import (
    CLOCK_QOS, LATCHED_QOS, LATEST_QOS, NS_PER_S, SAMPLE_QOS, time_msg, with_new_problems)
from dc_motor_common.ros_main import run_node
from dc_motor_common.ros_parameters import DeclaredSettings
from dc_motor_sim.command_counters import (
    CommandCounters, histogram_percentile, LATENCY_BIN_NS, percentile)
from dc_motor_sim.encoder import Encoder
from dc_motor_sim.motor import DCMotor
from dc_motor_sim.settings import LOCKSTEP, PARAMETERS, SimSettings
from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

__all__ = ['MotorSimNode', 'main']

# Wall-clock periods [s] of the housekeeping timers (never in the lock-step hot path).
_STARTUP_CHECK_PERIOD = 0.01
# The resend check runs this many times per resend_period, so a resend comes between 1 and
# 1.2 resend periods after the last publish.
_RESEND_CHECKS_PER_PERIOD = 5
# Publish times [ns, monotonic] kept for latency and lateness, per sample index modulo this.
_PUBLISH_TIME_RING = 256
# Latencies [ns] kept for one diagnostics window (1 s of 1 kHz, with a margin).
_LATENCY_WINDOW = 10000
_PARAMETER_NAMES = ('A', 'B', 'mu', 'voltage_limit')


class MotorSimNode(Node):
    """Simulated DC motor with amplifier and encoder, as a ROS 2 node.

    Parameters
    ----------
    node_name : str
        Name of the node.
    **kwargs
        Forwarded to ``rclpy.node.Node`` (``context``, ``namespace``,
        ``parameter_overrides``, ``cli_args``, ...).

    Raises
    ------
    ValueError
        If a parameter value is invalid (the message names the parameter), or if
        ``use_sim_time`` is true: this node is the clock source.
    rclpy.exceptions.ParameterException
        If a parameter override has the wrong type or is outside its descriptor range.

    Notes
    -----
    Sample k holds the true state at t_k = k * sample_time, the voltage applied over
    (t_{k-1}, t_k] (0 V for k = 0) and the encoder reading of the true position at t_k. The
    command answering sample k is held (zero-order hold, clamped by the amplifier) over
    (t_k, t_{k+1}]; in lock-step mode this makes the run independent of the wall clock.
    """

    def __init__(self, node_name: str = 'motor_sim', **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        if self.get_parameter('use_sim_time').value:
            self.destroy_node()
            raise ValueError(
                'use_sim_time = True is not allowed: motor_sim is the source of /clock and '
                'runs on the wall clock')
        self._declared = DeclaredSettings(self, PARAMETERS, self._on_settings_change)
        self.add_on_set_parameters_callback(self._refuse_sim_time)
        settings = self._settings
        self._motor = DCMotor(settings.plant_motor, settings.initial_position,
                              settings.initial_velocity, settings.plant)
        self._encoder = Encoder(settings.encoder)
        self._lockstep = settings.mode == LOCKSTEP
        self._final_sample = settings.final_sample
        self._period_ns = settings.sample_period_ns

        # State of the loop.
        self._sample = 0  # k of the latest published sample
        self._started = False
        self._finished = False
        self._applied_voltage = 0.0  # V applied over (t_{k-1}, t_k]
        self._held_voltage = 0.0  # V, last valid command after clamping
        self._start_ns = 0  # monotonic time [ns] of sample 0 (real-time deadlines)
        self._last_publish_ns = 0  # monotonic time [ns] of the latest (re)publish
        self._last_command_ns: Optional[int] = None  # monotonic [ns] of the last valid command
        self._timed_out = False
        self._publish_ns = [0] * _PUBLISH_TIME_RING
        self._latencies_ns: Deque[int] = collections.deque(maxlen=_LATENCY_WINDOW)
        # Every latency since the start, in bins of LATENCY_BIN_NS, and the largest [ns].
        self._latency_histogram: Counter[int] = collections.Counter()
        self._latency_max_ns = 0
        # Per sample index modulo _PUBLISH_TIME_RING: the index of the latest sample that had a
        # command (-1: none), so that only the first answer of a sample counts as in time.
        self._answered = [-1] * _PUBLISH_TIME_RING
        self._latest_step_ns = 0  # monotonic time [ns] of the latest sample's publish
        self._first_answered: Optional[int] = None  # k of the first sample with a command
        self._in_time_sample = -1  # k of the latest sample whose command came in time
        joint = [settings.joint_name]
        self._messages = (
            JointState(name=joint, effort=[0.0]),
            JointState(name=joint, position=[0.0], effort=[0.0]),
            JointState(name=joint, position=[0.0], velocity=[0.0], effort=[0.0]),
            ClockMsg())
        # The messages of the current sample (applied, encoder, truth, clock; None: not due).
        self._sample_messages: Tuple[JointState, JointState, Optional[JointState],
                                     Optional[ClockMsg]] = (JointState(), JointState(), None, None)
        self._counters = CommandCounters()
        self._logged_rejection = False
        self._logged_clamp = False
        self._logged_timeout = False

        self._applied_publisher = (
            publisher(self, JointState, 'applied_voltage', SAMPLE_QOS)
            if settings.publish_applied_voltage else None)
        self._truth_publisher = publisher(self, JointState, 'ground_truth', SAMPLE_QOS)
        self._clock_publisher = (
            publisher(self, ClockMsg, '/clock', CLOCK_QOS) if settings.publish_clock else None)
        self._encoder_publisher = publisher(self, JointState, 'encoder', SAMPLE_QOS)
        self._parameters_publisher = publisher(
            self, JointState, 'ground_truth/parameters', LATCHED_QOS)
        # Real time: the report goes out right after a tick's publishes, while the loop
        # computes its answer, never in the way of a tick or a command.
        self._diagnostics = Diagnostics(self, 'dc_motor_sim', self._counters.problems,
                                        self._publish_diagnostics,
                                        wait_for_safe_point=not self._lockstep)
        # Real time: only the latest command may wait (latest wins), so that no backlog of
        # stale commands can form; lock-step needs every answer.
        self._command_subscription = self.create_subscription(
            JointState, 'voltage_command', self._on_voltage_command,
            SAMPLE_QOS if self._lockstep else LATEST_QOS)

        self._resend_timer = None
        if self._lockstep:
            self._loop_timer = wall_timer(self, _STARTUP_CHECK_PERIOD, self._on_startup_timer)
            self._resend_timer = wall_timer(
                self, settings.resend_period / _RESEND_CHECKS_PER_PERIOD, self._on_resend_timer,
                autostart=False)
        else:
            self._loop_timer = wall_timer(self, settings.sample_time, self._on_realtime_timer)

        self._publish_parameters()
        self.get_logger().info(
            f'{settings.mode} at {1.0 / settings.sample_time:g} Hz, '
            f'A={settings.motor.A:g} B={settings.motor.B:g} mu={settings.motor.mu:g}, '
            + (f'duration {settings.duration:g} s' if settings.duration else 'no duration')
            + (f'; waiting for {settings.wait_for_subscribers} encoder subscriber(s) and a '
               'voltage_command publisher' if self._lockstep else ''))

    # Parameters -------------------------------------------------------------------------

    @property
    def _settings(self) -> SimSettings:
        """The settings in effect."""
        return self._declared.settings

    def _refuse_sim_time(self, parameters: List[Parameter]) -> SetParametersResult:
        """Refuse use_sim_time at run time: this node is the clock source."""
        if any(item.name == 'use_sim_time' and item.value for item in parameters):
            return SetParametersResult(
                successful=False,
                reason='use_sim_time cannot be enabled: motor_sim is the clock source')
        return SetParametersResult(successful=True)

    def _on_settings_change(self, old: SimSettings, settings: SimSettings) -> None:
        """Adopt an accepted change; a new load takes effect at the next step."""
        if settings.plant_motor != old.plant_motor:
            self._motor.set_parameters(settings.plant_motor)
            self._publish_parameters()
            self.get_logger().info(
                f'load change at t={self._sample * self._period_ns / NS_PER_S:.6f} s: '
                f'A={settings.motor.A:g} B={settings.motor.B:g} mu={settings.motor.mu:g}')

    # Commands ---------------------------------------------------------------------------

    def _on_voltage_command(self, msg: JointState) -> None:
        self.receive_command(msg, time.monotonic_ns())

    def receive_command(self, msg: JointState, now_ns: int) -> None:
        """Act on the command of the current sample; count and drop any other.

        Parameters
        ----------
        msg : sensor_msgs.msg.JointState
            ``effort[0]`` the command [V], ``header.stamp`` the sample it answers.
        now_ns : int
            Monotonic wall time of its arrival [ns].

        Notes
        -----
        In lock-step the answer of sample k steps the motor. In real time the command of the
        current sample is held from now on; a command of an older sample is stale: counted
        and dropped, never applied (``CommandCounters`` says what counts as in time and late).
        """
        counters = self._counters
        counters.commands_received += 1
        if self._finished:
            return
        stamp_ns = msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec
        answered, remainder = divmod(stamp_ns, self._period_ns)
        if not self._started or remainder or answered > self._sample:
            counters.commands_unmatched += 1
            return
        slot = answered % _PUBLISH_TIME_RING
        first = self._answered[slot] != answered
        if first and self._sample - answered < _PUBLISH_TIME_RING:
            # The first command of each sample, stale or not, is the loop's latency.
            self._record_latency(now_ns - self._publish_ns[slot])
            self._answered[slot] = answered
            if self._first_answered is None:
                self._first_answered = answered
        if answered < self._sample:
            counters.commands_stale += 1
            return
        index = joint_index(msg.name, self._settings.joint_name)
        effort = None if index is None else joint_value(msg.effort, index)
        voltage, valid = self._command_voltage(() if effort is None else (effort,))
        if self._lockstep:
            self._advance(voltage)
            return
        if now_ns > self._start_ns + (answered + 1) * self._period_ns:
            counters.late_commands += 1
        elif first:
            counters.commands_in_time += 1
            self._in_time_sample = answered
        if valid:
            self._last_command_ns = now_ns
            self._timed_out = False

    def _record_latency(self, latency_ns: int) -> None:
        """Keep a sample-to-command latency [ns] for the window and for the whole run."""
        self._latencies_ns.append(latency_ns)
        self._latency_histogram[latency_ns // LATENCY_BIN_NS] += 1
        if latency_ns > self._latency_max_ns:
            self._latency_max_ns = latency_ns

    def _command_voltage(self, effort: Sequence[float]) -> tuple[float, bool]:
        """Voltage to hold for a command: clamped if valid, else the last valid one [V]."""
        if len(effort) == 0:
            reason = f'no effort for joint {self._settings.joint_name!r}'
        elif not math.isfinite(effort[0]):
            reason = f'effort[0] = {effort[0]!r} is not finite'
        else:
            requested = float(effort[0])
            self._held_voltage = self._motor.saturate(requested)
            if self._held_voltage != requested:
                self._counters.commands_clamped += 1
                if not self._logged_clamp:
                    self._logged_clamp = True
                    self.get_logger().warning(
                        f'voltage_command {requested:g} V is beyond the amplifier: clamped to '
                        f'{self._held_voltage:g} V. Later clamps are only counted on '
                        '/diagnostics.')
            return self._held_voltage, True
        self._counters.commands_rejected_nonfinite += 1
        if not self._logged_rejection:
            self._logged_rejection = True
            self.get_logger().warning(
                f'rejected voltage_command ({reason}); holding {self._held_voltage:g} V. '
                'Later rejections are only counted on /diagnostics.')
        return self._held_voltage, False

    # The loop ---------------------------------------------------------------------------

    def _advance(self, voltage_v: float) -> None:
        """Hold ``voltage_v`` over one sample time, then publish the next sample."""
        self._applied_voltage = self._motor.step(voltage_v, self._settings.sample_time)
        self._sample += 1
        self._publish_sample()
        if self._sample == self._final_sample:
            self._finish()

    def _publish_sample(self) -> None:
        """Publish sample k: encoder (position and the voltage applied), then the rest.

        The encoder message goes first: it is the sample the loop answers, and its publish
        time starts the latency. applied_voltage (the two-topic form), ground_truth and
        /clock follow, while the loop computes its answer. In real time ground_truth and
        /clock carry every ``realtime.*_decimation``-th sample and the last one (none for 0):
        they are for review and tools, and every publish costs the simulator's process time
        (0.02-0.2 ms each here).
        """
        k = self._sample
        stamp_ns = k * self._period_ns
        sec, nanosec = divmod(stamp_ns, NS_PER_S)
        voltage = self._applied_voltage
        # One message per topic, refilled for every sample: a message's constructor costs
        # more than its publish's conversion, and the publish copies the message.
        applied, encoder, truth, clock = self._messages
        encoder.position[0] = self._encoder.measure(self._motor.position, stamp_ns / NS_PER_S)
        encoder.effort[0] = voltage
        encoder.header.stamp.sec, encoder.header.stamp.nanosec = sec, nanosec
        applied.effort[0] = voltage
        applied.header.stamp.sec, applied.header.stamp.nanosec = sec, nanosec
        truth_due: Optional[JointState] = None
        clock_due: Optional[ClockMsg] = None
        if self._due(k, self._settings.ground_truth_decimation):
            truth.position[0] = self._motor.position
            truth.velocity[0] = self._motor.velocity
            truth.effort[0] = voltage
            truth.header.stamp.sec, truth.header.stamp.nanosec = sec, nanosec
            truth_due = truth
        if self._clock_publisher is not None and self._due(k, self._settings.clock_decimation):
            clock.clock.sec, clock.clock.nanosec = sec, nanosec
            clock_due = clock
        self._sample_messages = (applied, encoder, truth_due, clock_due)
        now_ns = time.monotonic_ns()
        self._publish_ns[k % _PUBLISH_TIME_RING] = now_ns
        self._latest_step_ns = now_ns
        self._publish_cached_sample(now_ns)

    def _due(self, k: int, decimation: int) -> bool:
        """Tell whether sample k goes out on a decimated topic (always in lock-step)."""
        if self._lockstep:
            return True
        if decimation == 0:
            return False
        return k % decimation == 0 or k == self._final_sample

    def _publish_cached_sample(self, now_ns: int) -> None:
        """(Re)publish the messages of the current sample, unchanged.

        The encoder message, which the loop answers, goes first; applied_voltage (the other
        half of the sample in the two-topic form), the review-only ground truth and the clock
        after it, each only where a subscription matches (``publish_if_heard``: in the
        recommended deployment without a recorder none does).
        """
        applied, encoder, truth, clock = self._sample_messages
        self._encoder_publisher.publish(encoder)
        if self._applied_publisher is not None:
            publish_if_heard(self._applied_publisher, applied)
        if truth is not None:
            publish_if_heard(self._truth_publisher, truth)
        if clock is not None and self._clock_publisher is not None:
            publish_if_heard(self._clock_publisher, clock)
        self._last_publish_ns = now_ns

    def _start(self, now_ns: int) -> None:
        """Publish sample 0 and start counting deadlines from now."""
        self._started = True
        self._start_ns = now_ns
        self._publish_sample()
        if self._final_sample == 0:
            self._finish()

    def _finish(self) -> None:
        """Stop stepping, report once, and keep idling until shut down."""
        self._finished = True
        self._loop_timer.cancel()
        if self._resend_timer is not None:
            self._resend_timer.cancel()
        self.get_logger().info(
            f'finished at t={self._sample * self._period_ns / NS_PER_S:.6f} s after '
            f'{self._sample + 1} samples (k = 0..{self._sample})')
        self._publish_diagnostics()

    def _on_startup_timer(self) -> None:
        """Lock-step: start once the encoder has its subscribers and commands a publisher."""
        if self._subscribers_ready(self._settings.wait_for_subscribers):
            self._loop_timer.cancel()
            self._start(time.monotonic_ns())
            if not self._finished and self._resend_timer is not None:
                self._resend_timer.reset()

    def _on_resend_timer(self) -> None:
        """Lock-step safety net: publish sample k again if its answer has not come."""
        now_ns = time.monotonic_ns()
        if now_ns - self._last_publish_ns >= self._settings.resend_period * NS_PER_S:
            self._counters.resends += 1
            self._publish_cached_sample(now_ns)

    def _on_realtime_timer(self) -> None:
        if not self._started and not self._subscribers_ready(
                self._settings.realtime_wait_for_subscribers):
            return
        self.realtime_tick(time.monotonic_ns())

    def _subscribers_ready(self, encoder_subscribers: int) -> bool:
        """Tell whether the encoder has its subscribers (and commands a publisher, if any)."""
        return encoder_subscribers == 0 or (
            self._encoder_publisher.get_subscription_count() >= encoder_subscribers
            and self._command_subscription.get_publisher_count() >= 1)

    def realtime_tick(self, now_ns: int) -> None:
        """Real-time mode: step every sample that is due at ``now_ns`` [ns, monotonic].

        Parameters
        ----------
        now_ns : int
            Monotonic wall time [ns]. The first call publishes sample 0 and starts the
            deadlines; sample k is due at start + k * sample_time.

        Notes
        -----
        A timer that fires late steps all the samples that fell due meanwhile, with the
        command held, and counts each sample that was not stepped at its own tick as a missed
        deadline. The command timeout is checked at the deadline of each step, so a late timer
        does not change which samples get 0 V.

        The first call also restarts the loop timer, so that its ticks fall just after the
        deadlines (start + k * sample_time plus the wake-up delay) instead of at the phase of
        the node's construction: with that phase a tick that woke a little earlier than the
        first one found nothing due, and the next tick stepped two samples at once, one of
        them a whole period late (half the samples at 1 kHz here).
        """
        if self._finished:
            return
        if not self._started:
            self._loop_timer.reset()
            self._start(now_ns)
            return
        due = (now_ns - self._start_ns) // self._period_ns
        if self._final_sample is not None:
            due = min(due, self._final_sample)
        if due <= self._sample:
            return
        counters = self._counters
        counters.missed_ticks += due - self._sample - 1
        while self._sample < due and not self._finished:
            if self._first_answered is not None:
                counters.deadlines += 1
                if self._in_time_sample != self._sample:
                    counters.deadline_misses += 1
            # The step to k + 1 belongs to the deadline of sample k + 1, however late it runs.
            self._check_command_timeout(self._start_ns + (self._sample + 1) * self._period_ns)
            self._advance(self._held_voltage)
        self._diagnostics.safe_point()

    def _check_command_timeout(self, now_ns: int) -> None:
        """Drop the held voltage to 0 V if no valid command came for command_timeout.

        Parameters
        ----------
        now_ns : int
            Monotonic wall time [ns] at which the check is due. A command that arrived after
            it (a late timer catching up) counts as in time.
        """
        timeout_s = self._settings.command_timeout
        if timeout_s <= 0.0 or self._last_command_ns is None or self._timed_out:
            return
        if now_ns - self._last_command_ns > timeout_s * NS_PER_S:
            self._timed_out = True
            self._held_voltage = 0.0
            self._counters.command_timeouts += 1
            if not self._logged_timeout:
                self._logged_timeout = True
                self.get_logger().warning(
                    f'no valid voltage_command for {timeout_s:g} s: applying 0 V until the '
                    'next one (later timeouts are only counted on /diagnostics)')

    # Reporting --------------------------------------------------------------------------

    def _publish_parameters(self) -> None:
        """Latch the motor parameters in effect from the current sample time on."""
        motor = self._settings.plant_motor
        msg = JointState(
            name=list(_PARAMETER_NAMES),
            position=[float(getattr(motor, name)) for name in _PARAMETER_NAMES])
        msg.header.stamp = time_msg(self._sample * self._period_ns)
        self._parameters_publisher.publish(msg)

    def _publish_diagnostics(self) -> None:
        """Publish one DiagnosticStatus with the counters and the latency.

        ``latency_*``: sample-to-command latency over the window since the previous report;
        ``run_latency_*``: over the whole run (10 us bins; p99 is the upper edge of its bin).
        The latency is that of the first command of each sample, stale ones included.
        Real time (see ``CommandCounters``): ``commands_in_time``, ``late_commands`` (applied),
        ``commands_stale`` (dropped), ``deadlines`` (samples whose deadline passed, from
        ``first_answered_sample`` on) and ``deadline_misses`` (those without a command in
        time), ``missed_ticks`` (samples the simulator stepped more than a period late);
        ``loop_wall_time``: monotonic seconds from sample 0 to the latest sample
        (``sample / loop_wall_time`` is the rate).
        """
        counters = self._counters
        settings = self._settings
        new = self._diagnostics.new_problems()
        sim_time = self._sample * self._period_ns / NS_PER_S
        level = DiagnosticStatus.OK
        if self._finished:
            message = f'finished at t={sim_time:.6f} s after {self._sample + 1} samples'
        elif not self._started:
            message = 'waiting for encoder subscribers and a voltage_command publisher'
        elif self._timed_out:
            level = DiagnosticStatus.ERROR
            message = 'no voltage_command: applying 0 V'
        elif self._lockstep and 'resends' in new:
            level = DiagnosticStatus.ERROR
            message = f'stalled: no answer to sample {self._sample}'
        else:
            message = 'running'
        level, message = with_new_problems(level, message, new)
        latencies = sorted(self._latencies_ns)
        self._latencies_ns.clear()
        if latencies:
            latency = {
                'latency_median_ms': f'{percentile(latencies, 0.5) / 1e6:.3f}',
                'latency_p99_ms': f'{percentile(latencies, 0.99) / 1e6:.3f}',
                'latency_max_ms': f'{latencies[-1] / 1e6:.3f}',
            }
        else:
            latency = dict.fromkeys(
                ('latency_median_ms', 'latency_p99_ms', 'latency_max_ms'), 'nan')
        total = sum(self._latency_histogram.values())
        if total:
            latency.update({
                'run_latency_median_ms':
                    f'{histogram_percentile(self._latency_histogram, total, 0.5) / 1e6:.3f}',
                'run_latency_p99_ms':
                    f'{histogram_percentile(self._latency_histogram, total, 0.99) / 1e6:.3f}',
                'run_latency_max_ms': f'{self._latency_max_ns / 1e6:.3f}',
            })
        else:
            latency.update(dict.fromkeys(
                ('run_latency_median_ms', 'run_latency_p99_ms', 'run_latency_max_ms'), 'nan'))
        loop_wall_s = ((self._latest_step_ns - self._start_ns) / NS_PER_S
                       if self._started else 0.0)
        values = {
            'mode': settings.mode,
            'sample': str(self._sample),
            'sim_time': repr(sim_time),
            'applied_voltage': repr(self._applied_voltage),
            'commands_received': str(counters.commands_received),
            'commands_rejected_nonfinite': str(counters.commands_rejected_nonfinite),
            'commands_clamped': str(counters.commands_clamped),
            'commands_in_time': str(counters.commands_in_time),
            'late_commands': str(counters.late_commands),
            'commands_stale': str(counters.commands_stale),
            'commands_unmatched': str(counters.commands_unmatched),
            'deadlines': str(counters.deadlines),
            'deadline_misses': str(counters.deadline_misses),
            'missed_ticks': str(counters.missed_ticks),
            'command_timeouts': str(counters.command_timeouts),
            'resends': str(counters.resends),
            'first_answered_sample': str(
                -1 if self._first_answered is None else self._first_answered),
            'loop_wall_time': repr(loop_wall_s),
            'latency_samples': str(len(latencies)),
            'run_latency_samples': str(total),
            **latency,
            'A': repr(settings.motor.A),
            'B': repr(settings.motor.B),
            'mu': repr(settings.motor.mu),
            'voltage_limit': repr(settings.motor.voltage_limit),
        }
        self._diagnostics.publish(level, message, values)


def main(args: Optional[List[str]] = None) -> int:
    """Run the motor_sim node until SIGINT or SIGTERM; return the exit status of ``run_node``."""
    return run_node('motor_sim', MotorSimNode, args)


if __name__ == '__main__':
    sys.exit(main())
