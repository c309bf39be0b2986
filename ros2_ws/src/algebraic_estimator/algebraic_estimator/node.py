"""ROS 2 node that runs the algebraic estimator on the motor's encoder and applied voltage.

The node only adapts ``algebraic_estimator.estimator`` (the core) to topics: the callbacks
convert a sample (and, in the two-topic form, store its halves in a small buffer keyed by
stamp), and ``EstimatorNode.process_sample`` is the one place that runs the core and
publishes. The pairing with the controller's command (``voltage_source`` 'command') is in
``algebraic_estimator.command_source``.

Topics (relative names; units rad, rad/s, rad/s^2, V, s; every stamp is the sample time t_k):

- subscribes ``encoder`` (JointState; the ``position`` of the joint ``joint_name`` in rad,
  selected by name from a message of several joints in any order) and, by
  ``voltage_source``, takes the voltage held over the interval that ends at the stamp from:
  ``effort`` -- the ``effort`` of the joint in the same ``encoder`` message (one message per
  sample, no pairing); ``applied_voltage`` -- the ``effort`` of the joint on the topic
  ``applied_voltage`` with the same stamp (the two-topic form, paired by stamp);
  ``command`` -- the controller's command that answered the previous sample, on
  ``voltage_command`` (``command_type`` JointState: paired by stamp; Float64MultiArray: the
  latest received), for a driver that reports no voltage;
- publishes ``~/estimate`` (JointState named channels, see ``ESTIMATE_CHANNELS``, one message
  per accepted sample, stamped with it), ``~/ready`` (std_msgs/Bool, latched: False at start,
  then every change) and ``/diagnostics`` (1 Hz wall time);
- serves ``~/restart`` (std_srvs/Trigger): identification starts over from A0, B0.

Every value published is finite: an unknown predicted deviation is the core's
``UNKNOWN_STD`` (1e9), and a non-finite one, which the core should never return, is published
as that too. Samples the core rejects (non-finite, duplicate, out-of-order) publish
nothing; they are counted on /diagnostics and the first of each kind is logged. A finite
position beyond ``max_abs_position`` is no position: it reaches the core as a missing one
(bridged or rejected like NaN), so that it cannot overflow the identifier's sums. A message
that does not name the joint is counted as ``missing_joint`` and dropped.
"""

from __future__ import annotations

import math
import sys
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from dc_motor_common.joint_io import (
    command_type, joint_index, joint_value)
from dc_motor_common.node_parts import Diagnostics, publisher, WarnOnce
from dc_motor_common.ros_common import (
    DIAGNOSTICS_QOS, LATCHED_QOS, NS_PER_S, SAMPLE_QOS, SAMPLE_QOS_OVERRIDES, stamp_text,
    stamp_to_ns, with_new_problems)
from dc_motor_common.ros_main import run_node
from dc_motor_common.ros_parameters import DeclaredSettings
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from .command_source import CommandSource
from .estimate_channels import ESTIMATE_CHANNELS, estimate_diagnostics, estimate_values
from .estimator import Estimate, EstimatorSettings, UNKNOWN_STD
from .settings import NodeSettings, PARAMETERS, VOLTAGE_SOURCES
from .stamped import StampedEstimator
from .warm_up import warm_up

__all__ = [
    'DIAGNOSTICS_QOS', 'LATCHED_QOS', 'SAMPLE_QOS', 'UNKNOWN_STD', 'VOLTAGE_SOURCES',
    'EstimatorNode', 'NodeSettings', 'main']


class EstimatorNode(CommandSource, Node):
    """The on-line algebraic estimator (``AlgebraicEstimator``) as a ROS 2 node.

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
    The core is fed t = stamp_ns / 1e9 s, the position of ``encoder`` and the voltage of
    the sample (see ``voltage_source``); all timing comes from the stamps, so the node works
    alike with and without ``use_sim_time``. With ``voltage_source = 'command'`` the voltage
    over (t_{k-1}, t_k] is the command that answered t_{k-1}: what the controller asked, not
    what the drive applied, so a clamp, a dead band or a delay of the drive is unseen and
    biases the identified A and B.

    A half stamped ``time_restart_threshold`` or more before the newest stamp seen is the
    first of a restarted time base (a restarted simulator): the pairing buffer is cleared
    (its halves counted as unpaired) and the core, which restarts identification on such a
    sample, is fed the new samples; ``~/ready`` is then published False again.
    """

    def __init__(self, node_name: str = 'estimator', **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._declared = DeclaredSettings(self, PARAMETERS)
        self._estimator = StampedEstimator(self._core_settings)
        # The core's counters after the latest sample, to tell what the next one changed.
        self._core_counts = self._estimator.counters
        # ns: the newest step between stamps of the pairing buffer, the pairing horizon's
        # period until the sample period is known.
        self._newest_step_ns = 0
        self._restart_ns = round(self._core_settings.time_restart_threshold * NS_PER_S)

        # Pairing buffer: stamp [ns] -> position [rad] / voltage [V], and the newest stamp.
        self._positions: Dict[int, float] = {}
        self._voltages: Dict[int, float] = {}
        self._newest_ns: Optional[int] = None
        self._init_command_source()

        self._node_counters = {
            'rejected_malformed': 0, 'unpaired': 0, 'duplicate_halves': 0,
            'position_out_of_range': 0, 'suppressed_non_finite': 0, 'core_errors': 0,
            'restarts': 0, 'republished': 0, 'missing_joint': 0, 'commands_missing': 0}
        self._log_once = WarnOnce(self)
        self._ready = False
        self._last_estimate: Optional[Estimate] = None
        # The newest published estimate (its values and the message that carried them) and its
        # stamp [ns], to answer a re-sent sample again.
        self._last_values: Optional[Tuple[float, ...]] = None
        self._estimate_message = JointState(name=list(ESTIMATE_CHANNELS))
        self._last_message_stamp: Optional[int] = None
        self._last_t: Optional[float] = None  # s, time of the newest accepted sample
        self._not_ready_since: Optional[float] = None  # s, sample time

        self._estimate_listeners: List[Callable[[int, Tuple[float, ...]], None]] = []
        self._estimate_publisher = publisher(self, JointState, '~/estimate', SAMPLE_QOS)
        self._ready_publisher = publisher(self, Bool, '~/ready', LATCHED_QOS)
        # The report goes out right after an estimate (or, in adaptive_loop, the command).
        self._diagnostics = Diagnostics(self, 'algebraic_estimator', self._problems,
                                        self.publish_diagnostics, wait_for_safe_point=True)
        self._encoder_subscription = self.create_subscription(
            JointState, 'encoder', self._on_encoder, SAMPLE_QOS,
            qos_overriding_options=SAMPLE_QOS_OVERRIDES)
        source = self._node_settings.voltage_source
        self._voltage_subscription = None
        if source == 'applied_voltage':
            self._voltage_subscription = self.create_subscription(
                JointState, 'applied_voltage', self._on_applied_voltage, SAMPLE_QOS,
                qos_overriding_options=SAMPLE_QOS_OVERRIDES)
        elif source == 'command':
            self._voltage_subscription = self.create_subscription(
                command_type(self._node_settings.command_type), 'voltage_command',
                self._on_command, SAMPLE_QOS)
        self._restart_service = self.create_service(Trigger, '~/restart', self._on_restart)

        self._publish_ready(False)
        settings = self._core_settings
        rate = (f'{1.0 / settings.sample_time:g} Hz' if settings.sample_time > 0.0
                else 'sample period from the stamps')
        self.get_logger().info(
            f'{rate}, A0={settings.A0:g} B0={settings.B0:g}, '
            f'states {settings.state_method}; joint {self._node_settings.joint_name!r}, '
            f'voltage from {source}; pairing horizon {self._node_settings.pairing_horizon} '
            'samples')

    # Parameters -------------------------------------------------------------------------

    @property
    def _node_settings(self) -> NodeSettings:
        """The settings in effect (pairing_horizon, ready_warn_time, max_abs_position change)."""
        return self._declared.settings

    @property
    def _core_settings(self) -> EstimatorSettings:
        """The core's settings (read-only: the core is built once)."""
        return self._declared.settings.core

    # Access for tests and tools -----------------------------------------------------------

    @property
    def estimator(self) -> StampedEstimator:
        """The core (read its counters; do not feed it directly while the node runs)."""
        return self._estimator

    @property
    def counters(self) -> Dict[str, int]:
        """The core's counters and the node's, as published on /diagnostics."""
        return {**self._estimator.counters, **self._node_counters,
                'period_changes': self._estimator.period_changes}

    @property
    def _period_ns(self) -> int:
        """The sample period [ns]: the core's, or the newest step between stamps before."""
        period = self._estimator.period.period
        return round(period * NS_PER_S) if period > 0.0 else self._newest_step_ns

    # Input ------------------------------------------------------------------------------

    def _joint_in(self, topic: str, msg: JointState) -> Optional[int]:
        """Index of the joint in a JointState, or None (counted and logged once) if absent."""
        index = joint_index(msg.name, self._node_settings.joint_name)
        if index is None:
            self._node_counters['missing_joint'] += 1
            self._log_once(f'missing_joint_{topic}', (
                f'{topic} message at {stamp_text(stamp_to_ns(msg.header.stamp))} s has no '
                f'joint {self._node_settings.joint_name!r} (joints {list(msg.name)}): dropped'))
        return index

    def _on_encoder(self, msg: JointState) -> None:
        index = self._joint_in('encoder', msg)
        if index is None:
            return
        position = joint_value(msg.position, index)
        values: Sequence[float] = () if position is None else (position,)
        limit = self._node_settings.max_abs_position
        if position is not None and math.isfinite(position) and abs(position) > limit:
            self._node_counters['position_out_of_range'] += 1
            self._log_once('position_out_of_range', (
                f'encoder sample at {stamp_text(stamp_to_ns(msg.header.stamp))} s has position '
                f'{position!r} rad, beyond max_abs_position = {limit:g} rad: taken as '
                'missing'))
            values = (math.nan,)
        source = self._node_settings.voltage_source
        if source == 'applied_voltage':
            self._store(self._positions, 'encoder', 'position', msg, values)
            return
        stamp = stamp_to_ns(msg.header.stamp)
        if len(values) == 0:
            self._malformed('encoder', 'position', stamp)
            return
        if source == 'effort':
            voltage = joint_value(msg.effort, index)
            if voltage is None:
                self._malformed('encoder', 'effort', stamp)
                return
            self.process_sample(stamp, values[0], voltage)
            return
        self._on_command_sample(stamp, values[0])

    def _on_applied_voltage(self, msg: JointState) -> None:
        index = self._joint_in('applied_voltage', msg)
        if index is None:
            return
        voltage = joint_value(msg.effort, index)
        self._store(self._voltages, 'applied_voltage', 'effort', msg,
                    () if voltage is None else (voltage,))

    def _malformed(self, topic: str, array: str, stamp: int) -> None:
        self._node_counters['rejected_malformed'] += 1
        self._log_once(f'malformed_{topic}_{array}', f'{topic} sample at {stamp_text(stamp)} s '
                       f'has no {array} for joint {self._node_settings.joint_name!r}: dropped')

    def _store(self, buffer: Dict[int, float], topic: str, array: str, msg: JointState,
               values: Sequence[float]) -> None:
        """Keep one half of a sample under its stamp, then process the sample if complete."""
        stamp = stamp_to_ns(msg.header.stamp)
        if len(values) == 0:
            self._node_counters['rejected_malformed'] += 1
            self._log_once(f'malformed_{topic}', f'{topic} sample at {stamp_text(stamp)} s '
                           f'has an empty {array}: dropped')
            return
        newest = self._newest_ns
        if newest is not None and stamp <= newest - self._restart_ns:
            # A restarted time base: nothing buffered can meet its other half any more.
            self._discard(list(self._positions) + list(self._voltages))
            self._positions.clear()
            self._voltages.clear()
            newest = None
        if newest is None or stamp > newest:
            if newest is not None:
                self._newest_step_ns = stamp - newest
            self._newest_ns = newest = stamp
        if stamp < newest - self._node_settings.pairing_horizon * self._period_ns:
            self._discard([stamp])
            return
        if stamp in buffer:
            self._node_counters['duplicate_halves'] += 1
            self._log_once(f'duplicate_{topic}', f'{topic} sample at {stamp_text(stamp)} s '
                           'came twice before its other half: the second copy is dropped')
        else:
            buffer[stamp] = float(values[0])
        self._expire(newest)
        self.process(stamp)

    def _expire(self, newest: int) -> None:
        """Discard the halves older than the pairing horizon, and bound the buffer."""
        horizon = self._node_settings.pairing_horizon
        oldest = newest - horizon * self._period_ns
        for buffer in (self._positions, self._voltages):
            stale = sorted(stamp for stamp in buffer if stamp < oldest)
            # Stamps off the sample grid could pile up inside the horizon: bound the count.
            fresh = sorted(stamp for stamp in buffer if stamp >= oldest)
            stale += fresh[:max(0, len(fresh) - 2 * horizon)]
            for stamp in stale:
                del buffer[stamp]
            self._discard(stale)

    def _discard(self, stamps: Sequence[int]) -> None:
        if stamps:
            self._node_counters['unpaired'] += len(stamps)
            self._log_once('unpaired', f'{len(stamps)} sample half(s) never met the other '
                           f'half (first at {stamp_text(min(stamps))} s): discarded')

    # The one place that runs the core ---------------------------------------------------

    def process(self, stamp_ns: int) -> Optional[Estimate]:
        """Run the core on sample ``stamp_ns`` if both of its halves are here, and publish.

        Parameters
        ----------
        stamp_ns : int
            Stamp of the sample [ns].

        Returns
        -------
        Estimate or None
            As ``process_sample``, or None if a half is missing (nothing happens then).
        """
        if stamp_ns not in self._positions or stamp_ns not in self._voltages:
            return None
        return self.process_sample(
            stamp_ns, self._positions.pop(stamp_ns), self._voltages.pop(stamp_ns))

    def process_sample(self, stamp_ns: int, position: float,
                       voltage: float) -> Optional[Estimate]:
        """Run the core on one complete sample and publish its estimate.

        Parameters
        ----------
        stamp_ns : int
            Stamp of the sample, t_k [ns].
        position : float
            Measured position at t_k [rad] (NaN: missing).
        voltage : float
            Voltage applied over the interval that ends at t_k [V].

        Returns
        -------
        Estimate or None
            The core's output (``accepted`` False for a rejected sample), or None if the core
            raised.

        Notes
        -----
        The estimate goes to the listeners (``add_estimate_listener``) right after the core,
        before anything else: in ``adaptive_loop`` the controller's command of this sample
        goes out then, and the checks of the counters, the logging, the estimate message and
        its publish follow it. Then the core identifies from the sample (``finish``: the
        identification's work, which the estimate of the next sample reports), then a due
        /diagnostics report.
        """
        try:
            return self._process_sample(stamp_ns, position, voltage)
        finally:
            self._finish_core(stamp_ns)
            self._diagnostics.safe_point()

    def _finish_core(self, stamp_ns: int) -> None:
        """Run the core's work of the newest sample that its estimate did not wait for."""
        try:
            self._estimator.finish()
        except Exception as error:  # noqa: B902 - a bug in the core must not stop the node
            self._node_counters['core_errors'] += 1
            self._log_once('core_error', f'the estimator raised {error!r} at '
                           f'{stamp_text(stamp_ns)} s identifying from the sample')

    def _process_sample(self, stamp_ns: int, position: float,
                        voltage: float) -> Optional[Estimate]:
        estimator = self._estimator
        problem = estimator.problem
        t = stamp_ns / NS_PER_S
        try:
            estimate = estimator.update(t, position, voltage)
        except Exception as error:  # noqa: B902 - a bug in the core must not stop the node
            self._core_counts = estimator.counters
            self._node_counters['core_errors'] += 1
            self._log_once('core_error', f'the estimator raised {error!r} at '
                           f'{stamp_text(stamp_ns)} s: sample dropped')
            return None
        values: Optional[Tuple[float, ...]] = None
        if estimate.accepted:
            values = estimate_values(estimate)
            if all(map(math.isfinite, values)):
                for listener in self._estimate_listeners:
                    listener(stamp_ns, values)
            else:
                values = None
        # The counts before this sample are those after the previous one: of the counts
        # compared here nothing else changes them (the core's finish counts only the
        # identification's; reset keeps them).
        before = self._core_counts
        counters = self._core_counts = estimator.counters
        if estimator.last_event or estimator.problem != problem:
            self._period_decided(stamp_ns, estimator.last_event, problem)
        if counters.get('gaps', 0) > before.get('gaps', 0):
            after = '' if self._last_t is None else f' {t - self._last_t:.6g} s after the last'
            self._log_once('gap', (
                f'sample at {stamp_text(stamp_ns)} s comes{after}, more than 1.5 sample periods '
                'after the one before it: a gap; the identification windows restart after it'))
        if counters.get('bridged', 0) > before.get('bridged', 0):
            self._log_once('bridged', f'encoder sample at {stamp_text(stamp_ns)} s has no '
                           f'usable position: {estimator.last_rejection}')
        if counters.get('time_reversals', 0) > before.get('time_reversals', 0):
            self._log_once('time_reversal', f'time went back to {stamp_text(stamp_ns)} s: '
                           'identification restarted')
            self._restart_identification(force_ready=True)
        if not estimate.accepted:
            if (self._last_values is not None
                    and counters.get('rejected_duplicate', 0) > before.get('rejected_duplicate', 0)
                    and stamp_ns == self._last_message_stamp):
                # The simulator re-sends a sample whose command did not come, maybe because
                # this estimate was lost on the way: answer again with the same estimate, as
                # the controller does with its command, so that lock-step never waits.
                for listener in self._estimate_listeners:
                    listener(stamp_ns, self._last_values)
                self._publish_estimate(stamp_ns, self._last_values)
                self._node_counters['republished'] += 1
            kinds = [key for key, value in counters.items()
                     if key.startswith('rejected') and value > before.get(key, 0)]
            for kind in kinds or ['rejected']:
                self._log_once(kind, f'sample at {stamp_text(stamp_ns)} s rejected: '
                               f'{estimator.last_rejection}')
            return estimate
        if values is None:
            self._node_counters['suppressed_non_finite'] += 1
            self._log_once('suppressed', f'the estimator returned a non-finite value at '
                           f'{stamp_text(stamp_ns)} s: {estimate_values(estimate)}; not '
                           'published')
            return estimate
        self._publish_estimate(stamp_ns, values)
        self._last_values = values
        self._last_message_stamp = stamp_ns
        self._last_estimate = estimate
        self._last_t = t
        if estimate.ready != self._ready:
            self._publish_ready(estimate.ready)
            self.get_logger().info(
                f'ready at {stamp_text(stamp_ns)} s: A={estimate.A:g} B={estimate.B:g} '
                f'mu={estimate.mu:g}' if estimate.ready
                else f'not ready any more at {stamp_text(stamp_ns)} s: {estimate.status}')
        if estimate.ready:
            self._not_ready_since = None
        elif self._not_ready_since is None:
            self._not_ready_since = t
        return estimate

    def _period_decided(self, stamp_ns: int, event: str, problem: str) -> None:
        """Log what the stamps said about the sample period; report a problem at once."""
        period = self._estimator.period
        if event == 'inferred' and not self._estimator.problem:
            self.get_logger().info(
                f'sample period {period.period:.9g} s ({1.0 / period.period:.6g} Hz), from '
                f'the stamps up to {stamp_text(stamp_ns)} s')
        elif event == 'changed':
            self._log_once('period_changed', (
                f'the stamps up to {stamp_text(stamp_ns)} s are {period.period:.9g} s apart: '
                'the driver changed its rate; identification restarted for that period'))
            self._restart_identification(force_ready=True)
        new_problem = self._estimator.problem
        if new_problem and new_problem != problem:
            self.get_logger().error(f'at {stamp_text(stamp_ns)} s: {new_problem}')
        if new_problem != problem or event == 'changed':
            # Say it now, not at the next 1 Hz tick.
            self.publish_diagnostics()

    def _restart_identification(self, force_ready: bool) -> None:
        """After a reset of the core: publish ready False and restart the readiness clock."""
        self._not_ready_since = None
        self._last_estimate = None
        if force_ready or self._ready:
            self._publish_ready(False)

    def _on_restart(self, request: Trigger.Request,
                    response: Trigger.Response) -> Trigger.Response:
        """~/restart: identification starts over from A0, B0 (counters are kept)."""
        self._estimator.reset()
        self._node_counters['restarts'] += 1
        self._restart_identification(force_ready=True)
        when = 'before any sample' if self._last_t is None else f'after t={self._last_t:.9f} s'
        response.success = True
        response.message = f'identification restarted {when}: A0, B0 again, ready False'
        self.get_logger().info(response.message)
        return response

    # Output -----------------------------------------------------------------------------

    def add_estimate_listener(self, listener: Callable[[int, Tuple[float, ...]], None]) -> None:
        """Hand every estimate also to ``listener``, in this process, before it is published.

        ``listener(stamp_ns, values)`` gets the stamp [ns] and the values of
        ``ESTIMATE_CHANNELS``, exactly what ``~/estimate`` carries, right after the core
        (``process_sample``), also for a re-sent sample answered again. A node of the same
        process (the controller of ``adaptive_pd.adaptive_loop``) takes the estimate so,
        instead of through DDS.
        """
        self._estimate_listeners.append(listener)

    def _publish_estimate(self, stamp_ns: int, values: Tuple[float, ...]) -> None:
        """Publish ~/estimate where a subscription matches, as ``publish_if_heard`` does.

        In ``adaptive_loop`` the controller takes the estimate by a direct call, and without
        a recorder or a tool nobody subscribes. One message, refilled for every estimate:
        the publish copies it.
        """
        if self._estimate_publisher.get_subscription_count() == 0:
            return
        msg = self._estimate_message
        msg.position = values
        stamp = msg.header.stamp
        stamp.sec, stamp.nanosec = divmod(stamp_ns, NS_PER_S)
        self._estimate_publisher.publish(msg)

    def _publish_ready(self, ready: bool) -> None:
        self._ready = ready
        self._ready_publisher.publish(Bool(data=ready))

    def _problems(self) -> Dict[str, int]:
        """Counters whose increase deserves a warning."""
        counters = self.counters
        return {key: counters[key] for key in sorted(counters) if key.startswith('rejected')
                or key in ('unpaired', 'duplicate_halves', 'position_out_of_range', 'gaps',
                           'period_changes',
                           'suppressed_non_finite', 'core_errors', 'time_reversals',
                           'bridged', 'missing_joint', 'commands_missing')}

    def publish_diagnostics(self) -> None:
        """Publish one DiagnosticStatus with every counter and the latest estimate."""
        new = self._diagnostics.new_problems()
        estimate = self._last_estimate
        level = DiagnosticStatus.OK
        if estimate is None:
            message = 'waiting for samples'
        else:
            message = estimate.status
        period_problem = self._estimator.problem
        if period_problem:
            level = DiagnosticStatus.ERROR
            message = period_problem
        elif 'core_errors' in new or (
                estimate is not None and estimate.status == 'numerical failure'):
            level = DiagnosticStatus.ERROR
        elif (not self._ready and self._not_ready_since is not None and self._last_t is not None
              and self._last_t - self._not_ready_since > self._node_settings.ready_warn_time):
            level = DiagnosticStatus.WARN
            message += f'; not ready after {self._last_t - self._not_ready_since:.3f} s'
        elif estimate is not None and estimate.model_mismatch:
            # The status says 'model mismatch' and why: the estimates' deviations are then the
            # scatter of the windows, not the sensor noise's.
            level = DiagnosticStatus.WARN
        level, message = with_new_problems(level, message, new)
        values = {key: str(value) for key, value in self.counters.items()}
        values.update({
            'ready': str(self._ready),
            'status': message if estimate is None else estimate.status,
            **estimate_diagnostics(estimate),
            'last_rejection': self._estimator.last_rejection,
            'last_sample_time': 'nan' if self._last_t is None else repr(self._last_t),
            'sample_time': repr(self._core_settings.sample_time),
            'sample_period': repr(self._estimator.period.period),
            'stamp_period': repr(self._estimator.period.measured),
            'period_problem': period_problem,
        })
        self._diagnostics.publish(level, message, values)


def main(args: Optional[List[str]] = None) -> int:
    """Run the estimator node until SIGINT or SIGTERM; return the exit status of ``run_node``.

    A copy of its core warms the process up first (``warm_up.warm_up``), so that the first
    samples of the real one cost no more than the later ones.
    """
    return run_node('estimator', lambda: _warmed_up(EstimatorNode()), args)


def _warmed_up(node: EstimatorNode) -> EstimatorNode:
    warm_up(node.estimator.settings)
    return node


if __name__ == '__main__':
    sys.exit(main())
