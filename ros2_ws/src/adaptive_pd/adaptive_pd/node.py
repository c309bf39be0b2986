"""ROS 2 node that runs the adaptive PD law on encoder samples and the estimator's output.

The node only adapts ``adaptive_pd.control`` (the law) and ``adaptive_pd.settings`` (the
parameters) to topics. Callbacks convert and store; ``ControllerNode._compute`` is the one
place that runs the law and publishes an answer. ``process_timeouts`` is the one place where
waiting samples give up on their estimate; a test can call it with a synthetic wall time.

Topics (relative names; units rad, rad/s, V, s; every stamp is the sample time t_k):

- subscribes ``encoder`` (JointState, the position of the joint ``joint_name`` in rad,
  selected by name among several joints in any order) and ``estimator/estimate``
  (JointState named channels A, B, mu, velocity, acceleration, ready, ... in position[]); the
  relative name meets the estimator's private ``~/estimate`` in the same namespace;
- publishes ``voltage_command`` (exactly one per encoder stamp: by ``command_type`` a
  JointState name=[joint_name], effort=[V], stamped with the sample it answers, or a
  Float64MultiArray data=[V] for a ros2_control forward_command_controller), ``~/state``
  (JointState named channels, see ``STATE_CHANNELS``), ``~/events`` (std_msgs/String,
  latched history of the mode changes and safety faults) and ``/diagnostics`` (1 Hz wall
  time; ERROR with the reason and the values while a safety fault is latched);
- serves ``~/clear_fault`` (std_srvs/Trigger): clears a latched safety fault, the law
  starts over from its initial gains;
- calls ``estimator/restart`` (std_srvs/Trigger, the estimator's ``~/restart`` in the same
  namespace) when a safety fault latches, so that the estimator leaves ``ready``.

Safety (``adaptive_pd.safety``, parameters ``safety.*`` and ``sign_policy``): on a breach the
law commands 0 V until ``~/clear_fault``.

Pairing. Encoder sample k is answered with the estimate stamped t_k: at once if it is already
here, else when it arrives. If it has not come within ``estimate_timeout`` wall seconds the
sample is answered without it: the law falls back to the initial gains, no compensation
(``AdaptivePD.mark_stale``), and the next usable estimate switches again. A sample the law
cannot use (no position, a non-finite one, or one beyond ``max_abs_position``) is answered at
once with the held command, so that a lock-step simulator never stalls; the mode is left
alone. A repeated encoder sample (a lock-step resend) is answered again with the very same
command, never recomputed. An encoder message that does not name the joint (another
joint's broadcaster on the same topic) is not answered: it is counted as ``missing_joint``.
"""

from __future__ import annotations

import collections
import math
import sys
import time
from typing import Any, Dict, List, NamedTuple, Optional, OrderedDict, Tuple

from dc_motor_common.joint_io import command_type, CommandMessage, joint_index, joint_value
from dc_motor_common.node_parts import Diagnostics, publisher, wall_timer, WarnOnce
from dc_motor_common.ros_common import (
    EVENTS_QOS, NS_PER_S, SAMPLE_QOS, SAMPLE_QOS_OVERRIDES, stamp_text, stamp_to_ns, time_msg,
    with_new_problems)
from dc_motor_common.ros_main import run_node
from dc_motor_common.ros_parameters import DeclaredSettings
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from .estimate_message import estimate_from_message, EstimateSample
from .settings import ControllerSettings, PARAMETERS
from .signals import ControllerState
from .warm_up import warm_up_controller

__all__ = ['STATE_CHANNELS', 'ControllerNode', 'main']

#: Channels of ~/state, in order; booleans as 1.0 / 0.0.
STATE_CHANNELS = (
    'reference_position', 'reference_velocity', 'error', 'kp', 'kv', 'compensation_voltage',
    'compensation_on', 'switched', 'switch_count', 'pd_voltage', 'voltage_unsaturated',
    'voltage', 'saturated', 'velocity_used', 'held', 'estimate_used', 'position_used')

# Wall-clock period [s] of the check for samples whose estimate timed out.
_TIMEOUT_CHECK_PERIOD = 0.005
# Bounds [entries] of the pairing buffers: estimates that came before their encoder sample,
# samples waiting for their estimate, and answers kept to repeat them for a resent sample.
# 100, the depth of SAMPLE_QOS: more cannot be in flight.
_MAX_BUFFERED = 100


def _mode(switched: bool) -> str:
    """Name of the mode for events and diagnostics."""
    return 'identified' if switched else 'initial'


class _Waiting(NamedTuple):
    """An encoder sample waiting for its estimate."""

    position: float  # rad
    arrival_ns: int  # monotonic wall time of its arrival [ns]
    applied: Optional[float]  # the drive's applied voltage [V] (applied_voltage_source)
    answer: bool  # False: superseded, its command is not published (take_sample)


class _Counters:
    """Counts since the start, published on /diagnostics."""

    def __init__(self) -> None:
        self.samples = 0  # encoder messages received
        self.commands = 0  # voltage_command messages published (repeats included)
        self.estimates = 0  # estimate messages received
        self.estimate_timeouts = 0
        self.late_estimates = 0
        self.unmatched_estimates = 0
        self.rejected_non_finite = 0
        self.rejected_malformed = 0
        self.position_out_of_range = 0
        self.missing_joint = 0
        self.duplicates = 0
        # Samples run through the law but not answered: a newer sample had already arrived
        # (``take_sample(answer=False)``), so their command could only come stale.
        self.superseded = 0
        # Queued samples a process that fell behind skipped (``skip_samples``).
        self.skipped = 0
        self.out_of_order = 0
        self.time_reversals = 0
        self.core_errors = 0

    def as_dict(self) -> Dict[str, int]:
        return dict(vars(self))

    def problems(self) -> Dict[str, int]:
        """Counters whose increase deserves a warning."""
        return {key: value for key, value in vars(self).items()
                if key not in ('samples', 'commands', 'estimates', 'duplicates',
                               'superseded')}


class ControllerNode(Node):
    """Adaptive pole-placement PD position controller (``AdaptivePD``) as a ROS 2 node.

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
        If a parameter value is invalid (the message names the parameter).
    rclpy.exceptions.ParameterException
        If a parameter override has the wrong type or is outside its descriptor range.

    Notes
    -----
    The law is evaluated at t = stamp_ns / 1e9 s; nothing here reads the node's clock for
    control, so it works alike with and without ``use_sim_time``. Only the estimate timeout
    and the diagnostics use wall (steady) time.

    A stamp older than the newest encoder stamp by at least ``time_restart_threshold`` is a
    restarted simulator: the law is reset (initial gains, 0 V held, switch count 0), the
    buffers are cleared and the sample is answered as a new one. A smaller step back is an
    out-of-order sample: answered once with the held command, the law untouched.
    """

    def __init__(self, node_name: str = 'controller', **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._declared = DeclaredSettings(self, PARAMETERS)
        self._controller = self._settings.make_controller()
        self._counters = _Counters()
        self._log_once = WarnOnce(self)

        # Pairing state; every key is a stamp [ns].
        self._newest_encoder_ns: Optional[int] = None
        # Samples waiting for their estimate.
        self._pending: OrderedDict[int, _Waiting] = collections.OrderedDict()
        # Estimates that came before their sample: estimate, monotonic arrival time [ns].
        self._estimates: OrderedDict[int, Tuple[EstimateSample, int]] = (
            collections.OrderedDict())
        # Answers [V] already sent, to repeat for a resent sample.
        self._answered: OrderedDict[int, float] = collections.OrderedDict()
        self._last_answer_timed_out = False
        # Answers since the last ~/state (state_decimation); the first answer publishes one.
        self._answers_since_state = self._settings.state_decimation - 1

        self._command_publisher = publisher(
            self, command_type(self._settings.command_type), 'voltage_command', SAMPLE_QOS)
        self._command = CommandMessage(self._settings.command_type, self._settings.joint_name)
        self._state_publisher = publisher(self, JointState, '~/state', SAMPLE_QOS)
        self._events_publisher = publisher(self, String, '~/events', EVENTS_QOS)
        # The report goes out right after a command, never between a sample and its answer.
        self._diagnostics = Diagnostics(self, 'adaptive_pd', self._counters.problems,
                                        self.publish_diagnostics, wait_for_safe_point=True)
        self._encoder_subscription = self.create_subscription(
            JointState, 'encoder', self._on_encoder, SAMPLE_QOS,
            qos_overriding_options=SAMPLE_QOS_OVERRIDES)
        self._estimate_subscription = self.create_subscription(
            JointState, 'estimator/estimate', self._on_estimate, SAMPLE_QOS)
        self._clear_fault_service = self.create_service(
            Trigger, '~/clear_fault', self._on_clear_fault)
        self._estimator_restart = self.create_client(Trigger, 'estimator/restart')

        self._timeout_timer = wall_timer(self, _TIMEOUT_CHECK_PERIOD, self._on_timeout_timer)

        self._publish_event(None, 'start')
        law = self._settings.law
        kp0, kv0 = law.initial_gains
        self.get_logger().info(
            f'a={law.a:g} 1/s, A0={law.A0:g}, B0={law.B0:g}: kp0={kp0:g} V/rad, '
            f'kv0={kv0:g} V s/rad; limit {law.voltage_limit:g} V; estimate timeout '
            f'{self._settings.estimate_timeout:g} s')

    # Parameters -------------------------------------------------------------------------

    @property
    def _settings(self) -> ControllerSettings:
        """The settings in effect (only estimate_timeout may change at run time)."""
        return self._declared.settings

    @property
    def settings(self) -> ControllerSettings:
        """The settings in effect."""
        return self._settings

    @property
    def controller_state(self) -> ControllerState:
        """The law's state after the latest answered sample."""
        return self._controller.state

    @property
    def counters(self) -> Dict[str, int]:
        """Copy of the counters published on /diagnostics."""
        return self._counters.as_dict()

    @property
    def commands(self) -> int:
        """voltage_command messages published so far (``counters['commands']``, no copy)."""
        return self._counters.commands

    # Input ------------------------------------------------------------------------------

    def take_sample(self, msg: JointState, answer: bool = True) -> None:
        """Take an encoder sample as the ``encoder`` subscription would.

        For a node of the same process that receives the samples (``adaptive_pd.adaptive_loop``
        hands over the estimator's), so that both nodes take the same samples.

        Parameters
        ----------
        msg : JointState
            The sample.
        answer : bool
            False for a sample that a newer one has already followed: the law runs on it
            (its state and safety checks see every sample) but its command is not published,
            and it counts as ``superseded``. Its command could only reach the driver after
            the newer sample, stale.
        """
        self._on_encoder(msg, answer)

    def skip_samples(self, count: int, newest: int) -> None:
        """Count ``count`` samples skipped before the one stamped ``newest`` [ns].

        For a process that fell behind and skips the oldest of a queue of samples
        (``adaptive_pd.adaptive_loop``): neither the estimator nor the law sees them.
        """
        self._counters.skipped += count
        self._log_once('skipped', f'{count} queued encoder sample(s) before '
                       f'{stamp_text(newest)} s skipped: the loop fell behind')

    def _on_encoder(self, msg: JointState, answer: bool = True) -> None:
        """Store an encoder sample, or answer it at once if it can be answered now.

        ``answer`` False: the command is not published (``take_sample``).
        """
        counters = self._counters
        stamp = stamp_to_ns(msg.header.stamp)
        index = joint_index(msg.name, self._settings.joint_name)
        if index is None:
            counters.missing_joint += 1
            self._log_once('missing_joint', (
                f'encoder message at {stamp_text(stamp)} s has no joint '
                f'{self._settings.joint_name!r} (joints {list(msg.name)}): not answered'))
            return
        counters.samples += 1
        newest = self._newest_encoder_ns
        threshold_ns = round(self._settings.time_restart_threshold * NS_PER_S)
        if newest is not None and stamp <= newest - threshold_ns:
            counters.time_reversals += 1
            self._log_once('time_reversal', (
                f'encoder time went back from {stamp_text(newest)} s to '
                f'{stamp_text(stamp)} s: restarted the controller'))
            self._restart(stamp, newest, threshold_ns)
            newest = None
        elif stamp in self._answered:
            counters.duplicates += 1
            self._publish_command(stamp, self._answered[stamp])
            return
        elif stamp in self._pending:
            counters.duplicates += 1  # answered once its estimate comes
            if not answer:  # a newer sample has followed it since
                self._pending[stamp] = self._pending[stamp]._replace(answer=False)
            return
        elif newest is not None and stamp < newest:
            counters.out_of_order += 1
            self._log_once('out_of_order', (
                f'encoder sample at {stamp_text(stamp)} s came after {stamp_text(newest)} s: '
                'answered with the held command'))
            self._answer(stamp, self._controller.state.voltage, answer)
            return
        self._newest_encoder_ns = stamp
        applied = (joint_value(msg.effort, index)
                   if self._settings.applied_voltage_source == 'effort' else None)
        if self._estimates:
            # Estimates of earlier stamps can no longer meet their sample.
            for old in [key for key in self._estimates if key < stamp]:
                del self._estimates[old]
                counters.unmatched_estimates += 1

        position_or_none = joint_value(msg.position, index)
        if position_or_none is None:
            counters.rejected_malformed += 1
            self._log_once('malformed', f'encoder sample at {stamp_text(stamp)} s has no '
                           'position: answered with the held command')
            self._compute(stamp, math.nan, None, applied, answer, used_estimate=False)
            return
        position = position_or_none
        if not math.isfinite(position):
            counters.rejected_non_finite += 1
            self._log_once('non_finite', f'encoder sample at {stamp_text(stamp)} s has '
                           f'position {position!r}: answered with the held command')
            self._compute(stamp, position, None, applied, answer, used_estimate=False)
            return
        limit = self._settings.max_abs_position
        if abs(position) > limit:
            counters.position_out_of_range += 1
            self._log_once('position_out_of_range', (
                f'encoder sample at {stamp_text(stamp)} s has position {position!r} rad, '
                f'beyond max_abs_position = {limit:g} rad: answered with the held command'))
            self._compute(stamp, math.nan, None, applied, answer, used_estimate=False)
            return
        buffered = self._estimates.pop(stamp, None)
        if buffered is not None:
            self._compute(stamp, position, buffered[0], applied, answer, used_estimate=True)
            return
        self._pending[stamp] = _Waiting(position, time.monotonic_ns(), applied, answer)
        while len(self._pending) > _MAX_BUFFERED:
            # Cannot happen with a live estimator; bounds the memory without one.
            self._answer_without_estimate(*self._pending.popitem(last=False))

    def take_estimate(self, msg: JointState) -> None:
        """Take an estimate message as the ``estimator/estimate`` subscription would."""
        self._on_estimate(msg)

    def take_estimate_sample(self, stamp: int, estimate: EstimateSample) -> None:
        """Take the estimate of sample ``stamp`` [ns], read as ``estimate_from_message`` does.

        For an estimator in the same process (``adaptive_pd.adaptive_loop``), which hands
        each estimate over by a direct call, without a message.
        """
        self._counters.estimates += 1
        self._pair_estimate(stamp, estimate)

    def _on_estimate(self, msg: JointState) -> None:
        """Answer the sample waiting for this estimate, or keep it for its sample."""
        self._counters.estimates += 1
        self._pair_estimate(stamp_to_ns(msg.header.stamp), estimate_from_message(msg))

    def _pair_estimate(self, stamp: int, estimate: EstimateSample) -> None:
        """Answer the sample waiting for the estimate of ``stamp``, or keep it for its sample."""
        counters = self._counters
        waiting = self._pending.pop(stamp, None)
        if waiting is not None:
            self._compute(stamp, waiting.position, estimate, waiting.applied, waiting.answer,
                          used_estimate=True)
            return
        newest = self._newest_encoder_ns
        threshold_ns = round(self._settings.time_restart_threshold * NS_PER_S)
        if newest is not None and newest - threshold_ns < stamp <= newest:
            counters.late_estimates += 1  # its sample is answered (or was never received)
            return
        # Kept: a future sample's, or (far behind the newest sample) the first of a restarted
        # time base that reached the estimator before it reached this node.
        self._estimates[stamp] = (estimate, time.monotonic_ns())
        while len(self._estimates) > _MAX_BUFFERED:
            self._estimates.popitem(last=False)
            counters.unmatched_estimates += 1

    def _on_timeout_timer(self) -> None:
        self.process_timeouts(time.monotonic_ns())

    def process_timeouts(self, now_ns: int) -> None:
        """Answer the samples that waited ``estimate_timeout`` for their estimate.

        Parameters
        ----------
        now_ns : int
            Monotonic wall time [ns]. Samples that arrived ``estimate_timeout`` or more before
            it are answered without an estimate, oldest first; buffered estimates that waited
            as long for their sample are dropped.
        """
        timeout_ns = round(self._settings.estimate_timeout * NS_PER_S)
        expired = [stamp for stamp, waiting in self._pending.items()
                   if now_ns - waiting.arrival_ns >= timeout_ns]
        for stamp in sorted(expired):
            self._answer_without_estimate(stamp, self._pending.pop(stamp))
        for stamp in [key for key, (_, arrival) in self._estimates.items()
                      if now_ns - arrival >= timeout_ns]:
            del self._estimates[stamp]
            self._counters.unmatched_estimates += 1

    def _answer_without_estimate(self, stamp: int, waiting: _Waiting) -> None:
        """Answer a sample whose estimate never came: the law falls back to initial gains."""
        self._counters.estimate_timeouts += 1
        timeout = self._settings.estimate_timeout
        self._log_once('timeout', f'no estimate for the sample at {stamp_text(stamp)} s '
                       f'within {timeout:g} s: answered with the initial gains')
        self._compute(stamp, waiting.position, None, waiting.applied, waiting.answer,
                      used_estimate=False, stale_reason=f'no estimate within {timeout:g} s')

    def _restart(self, stamp: int, newest: int, threshold_ns: int) -> None:
        """Start over for a new time base that begins at ``stamp``.

        The law is reset and the samples of the old time base are forgotten. Of the buffered
        estimates only those far behind the old newest sample are kept: they belong to the
        new time base (the estimator saw its samples first); the others were ahead of the old
        one.
        """
        switched = self._controller.state.switched
        self._controller.reset()
        self._pending.clear()
        self._answered.clear()
        for old in [key for key in self._estimates if key > newest - threshold_ns]:
            del self._estimates[old]
            self._counters.unmatched_estimates += 1
        if switched:
            self._publish_event(stamp, 'restart')

    # The one place that runs the law ------------------------------------------------------

    def _compute(self, stamp: int, position: float, estimate: Optional[EstimateSample],
                 applied: Optional[float], answer: bool, *, used_estimate: bool,
                 stale_reason: str = '') -> None:
        """Run the law for sample ``stamp`` and publish its command, state and mode change.

        ``applied`` is the drive's applied voltage [V] if it reports one (the safety checks
        take it), ``answer`` False keeps the command unpublished (``take_sample``). A non-empty
        ``stale_reason`` (the estimate timed out) first makes the law fall back to the
        initial gains with that reason.
        """
        before = self._controller.state
        if stale_reason:
            self._controller.mark_stale(stale_reason)
        try:
            voltage = self._controller.update(stamp / NS_PER_S, position, estimate, applied)
        except Exception as error:  # noqa: B902 - a bug in the law must not stall the loop
            self._counters.core_errors += 1
            self._log_once('core_error', f'the control law raised {error!r} at '
                           f'{stamp_text(stamp)} s: held the previous command')
            voltage = before.voltage
        if not math.isfinite(voltage):
            self._counters.core_errors += 1
            self._log_once('core_non_finite', f'the control law returned {voltage!r} at '
                           f'{stamp_text(stamp)} s: held the previous command')
            voltage = before.voltage if math.isfinite(before.voltage) else 0.0
        self._last_answer_timed_out = bool(stale_reason)
        self._answer(stamp, voltage, answer)
        state = self._controller.state
        decimation = self._settings.state_decimation
        if decimation:
            self._answers_since_state += 1
            if self._answers_since_state >= decimation:
                self._answers_since_state = 0
                self._publish_state(stamp, state, used_estimate)
        if (state.switched != before.switched or state.switch_count != before.switch_count):
            self._publish_event(stamp, 'change')
        if state.fault and not before.fault:
            self._on_fault(stamp)
        self._diagnostics.safe_point()

    # Safety -----------------------------------------------------------------------------

    def _on_fault(self, stamp: int) -> None:
        """Report a newly latched fault and have the estimator leave ``ready``."""
        fault = self._controller.fault
        if fault is None:
            return
        values = ', '.join(f'{name}={value:.6g}' for name, value in fault.values)
        text = (f'stamp={stamp_text(stamp)} fault={fault.check} cause=fault: {fault.reason}'
                f' [{values}]')
        self._events_publisher.publish(String(data=text))
        self.get_logger().error(text)
        if self._estimator_restart.service_is_ready():
            self._estimator_restart.call_async(Trigger.Request())
        else:
            self.get_logger().warning(
                'estimator/restart is not available: the estimator stays ready')
        self.publish_diagnostics()

    def _on_clear_fault(self, request: Trigger.Request,
                        response: Trigger.Response) -> Trigger.Response:
        """~/clear_fault: clear the latched fault; the law starts over."""
        fault = self._controller.fault
        self._controller.clear_fault()
        response.success = True
        response.message = (f'cleared: {fault.reason}' if fault is not None
                            else 'no fault was latched')
        self._publish_event(None, 'clear_fault')
        return response

    def _answer(self, stamp: int, voltage: float, answer: bool) -> None:
        """Publish the one command of sample ``stamp`` and remember it for a resend.

        A superseded sample's command (``answer`` False, ``take_sample``) is only remembered.
        """
        if answer:
            self._publish_command(stamp, voltage)
        else:
            self._counters.superseded += 1
        self._answered[stamp] = voltage
        while len(self._answered) > _MAX_BUFFERED:
            self._answered.popitem(last=False)

    # Output -----------------------------------------------------------------------------

    def _publish_command(self, stamp: int, voltage: float) -> None:
        self._command_publisher.publish(self._command.fill(stamp, voltage))
        self._counters.commands += 1

    def _publish_state(self, stamp: int, state: ControllerState, used_estimate: bool) -> None:
        """Publish ~/state; skipped while the law has no finite state (before any update).

        Also skipped where no subscription matches (as ``publish_if_heard``): the state is
        for review and tools.
        """
        if self._state_publisher.get_subscription_count() == 0:
            return
        values = (
            state.reference_position, state.reference_velocity, state.error, state.kp,
            state.kv, state.compensation_voltage, float(state.compensation_on),
            float(state.switched), float(state.switch_count), state.pd_voltage,
            state.voltage_unsaturated, state.voltage, float(state.saturated), state.velocity,
            float(state.held), float(used_estimate), state.position)
        if not all(math.isfinite(value) for value in values):
            return
        msg = JointState(name=list(STATE_CHANNELS), position=[float(v) for v in values])
        msg.header.stamp = time_msg(stamp)
        self._state_publisher.publish(msg)

    def _publish_event(self, stamp: Optional[int], cause: str) -> None:
        """Publish the mode after a change (or at start) with the law's reason."""
        state = self._controller.state
        when = 'now' if stamp is None and self._counters.samples else (
            'start' if stamp is None else stamp_text(stamp))
        text = (f'stamp={when} mode={_mode(state.switched)} switch_count={state.switch_count}'
                f' cause={cause}: {state.reason}')
        self._events_publisher.publish(String(data=text))
        self.get_logger().info(text)

    def publish_diagnostics(self) -> None:
        """Publish one DiagnosticStatus with the counters and the mode of the law."""
        counters = self._counters
        new = self._diagnostics.new_problems()
        state = self._controller.state
        level = DiagnosticStatus.OK
        fault = self._controller.fault
        if fault is not None:
            level = DiagnosticStatus.ERROR
            message = f'safety fault ({fault.check}), 0 V until ~/clear_fault: {fault.reason}'
        elif counters.samples == 0:
            message = 'waiting for encoder samples'
        elif self._last_answer_timed_out:
            level = DiagnosticStatus.ERROR
            message = 'no estimate: answering with the initial gains after the timeout'
        else:
            message = f'{_mode(state.switched)} gains'
        level, message = with_new_problems(level, message, new)
        values = {key: str(value) for key, value in counters.as_dict().items()}
        values.update({
            'switch_count': str(state.switch_count),
            'mode': _mode(state.switched),
            'reason': state.reason,
            'kp': repr(state.kp),
            'kv': repr(state.kv),
            'voltage': repr(state.voltage),
            'estimate_timeout': repr(self._settings.estimate_timeout),
            'waiting_samples': str(len(self._pending)),
            'plant_sign': repr(state.plant_sign),
            'fault': state.fault,
        })
        if fault is not None:
            values.update({f'fault.{name}': repr(value) for name, value in fault.values})
        self._diagnostics.publish(level, message, values)


def main(args: Optional[List[str]] = None) -> int:
    """Run the controller node until SIGINT or SIGTERM; return the exit status of ``run_node``.

    A copy of its core warms the process up first (``warm_up.warm_up_controller``), so that
    the first samples of the real one cost no more than the later ones.
    """
    return run_node('controller', lambda: warm_up_controller(ControllerNode()), args)


if __name__ == '__main__':
    sys.exit(main())
