"""Player: a recording's encoder and applied_voltage samples, published to a running graph.

``ros2 run dc_motor_bringup player RECORDING`` (console script ``player``; also
``python -m dc_motor_bringup.player``) reads a recording with ``dc_motor_bringup.recording``
(a bag of our topics, or a MAT / CSV file with the same column options as the converter)
and publishes each sample as motor_sim does: ``applied_voltage``, ``/clock``, then
``encoder``, stamped with
the sample's time t_k (sim time; start the receivers with ``use_sim_time:=true`` if they read
their clock), with motor_sim's message types, joint name and QoS. Topic names are relative:
``--ros-args -r __ns:=/bench`` or remappings place them. It takes motor_sim's place: do not
run both on one ROS domain (``/clock`` is global). The estimator takes the record's sample
time from the stamps (the player prints it); a ``sample_time`` set for the estimator must
agree with it (``/diagnostics`` says ERROR otherwise).

Pacing:

- lock-step (default): sample k + 1 is published once ``estimator/estimate`` stamped t_k has
  come, so that the estimator node takes every sample, in order, and ends with exactly the
  estimate of the pure core run offline on the same record (``dc_motor_bringup.identify``). It
  starts once ``encoder`` and ``applied_voltage`` have ``--wait-for-subscribers``
  subscribers and ``estimator/estimate`` a publisher. A sample not answered within
  ``--resend-period`` (wall) is published again (the estimator answers a repeat with the same
  estimate); one not answered within ``--answer-timeout`` ends the run with exit code 1.
- fixed rate (``--rate R``): sample k is published at R times real time from the start, for
  receivers that do not answer (a controller, PlotJuggler). Delivery is as reliable as the
  QoS (RELIABLE, KEEP_LAST 100): a subscriber that falls more than 100 samples behind loses
  samples; the run ends once every subscriber has acknowledged every message (or after 5 s).

Progress goes to stderr about once a second (``--quiet``: only the last line). Exit codes:
0 at the end and after SIGINT or SIGTERM (the callback in progress finishes, the node is
destroyed; the graph simply sees the samples stop), 1 if the estimator did not answer a
sample in time or the run failed to start in ``--start-timeout``, 2 for bad arguments or a
recording that cannot be used (the message names the problem).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import math
import sys
import time
from typing import Any, IO, List, Optional, Sequence

from dc_motor_bringup.record import Record
from dc_motor_bringup.recording import add_source_arguments, load_from_options
from dc_motor_common.node_parts import publisher, wall_timer
from dc_motor_common.ros_common import NS_PER_S, time_msg
from dc_motor_common.ros_main import EXIT_INVALID_PARAMETER, EXIT_OK, run_node
from dc_motor_sim.node import CLOCK_QOS, SAMPLE_QOS
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.task import Future
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

__all__ = ['EXIT_FAILED', 'PlayerNode', 'PlayerSettings', 'main']

EXIT_FAILED = 1
# Wall periods [s]: the start-up check, the resend / timeout check, the shortest fixed-rate
# timer period (a faster rate publishes several samples per tick).
_STARTUP_CHECK_PERIOD = 0.01
_RESEND_CHECKS_PER_PERIOD = 5
_MIN_TICK_PERIOD = 0.001
# Fixed rate: most samples published in one tick, below the publishers' KEEP_LAST depth so
# that a late timer cannot overrun a subscriber's history in one burst.
_MAX_BURST = 50
# Wall time [s] the last fixed-rate messages get to be acknowledged.
_DRAIN_TIMEOUT = 5.0


@dataclass(frozen=True)
class PlayerSettings:
    """How the player paces and names its samples.

    Attributes
    ----------
    rate : float or None
        None: lock-step on ``estimator/estimate``. Else the real-time factor of the fixed
        rate (> 0, finite): 1.0 is real time, 10.0 ten times faster.
    resend_period : float
        Lock-step: publish an unanswered sample again after this long [s, wall], > 0.
    answer_timeout : float
        Lock-step: give up (exit 1) when a sample has had no answer for this long [s, wall],
        > 0; at least ``resend_period``.
    start_timeout : float
        Give up (exit 1) if the subscribers (and, in lock-step, the estimator) are not there
        after this long [s, wall]; 0 waits for ever.
    wait_for_subscribers : int
        Subscribers of ``encoder`` and of ``applied_voltage`` to wait for before sample 0,
        >= 0 (in lock-step the estimator is one).
    joint_name : str
        ``name[0]`` of the messages (motor_sim's default ``motor``).
    publish_clock : bool
        Publish ``/clock`` with each sample.
    progress_period : float
        Progress line period [s, wall], > 0.

    Raises
    ------
    ValueError
        Naming the field, its value and the allowed range.
    """

    rate: Optional[float] = None
    resend_period: float = 0.5
    answer_timeout: float = 10.0
    start_timeout: float = 0.0
    wait_for_subscribers: int = 1
    joint_name: str = 'motor'
    publish_clock: bool = True
    progress_period: float = 1.0

    def __post_init__(self) -> None:
        """Validate the fields (see the class docstring)."""
        if self.rate is not None and not (math.isfinite(self.rate) and self.rate > 0.0):
            raise ValueError(f'rate = {self.rate!r} is out of range: must be finite and > 0 '
                             '(a real-time factor)')
        for name in ('resend_period', 'answer_timeout', 'progress_period'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} = {value!r} is out of range: must be finite and '
                                 '> 0 [s]')
        if self.answer_timeout < self.resend_period:
            raise ValueError(f'answer_timeout = {self.answer_timeout!r} is out of range: must '
                             f'be >= resend_period = {self.resend_period!r} [s]')
        if not (math.isfinite(self.start_timeout) and self.start_timeout >= 0.0):
            raise ValueError(f'start_timeout = {self.start_timeout!r} is out of range: must '
                             'be finite and >= 0 [s] (0: wait for ever)')
        if (isinstance(self.wait_for_subscribers, bool)
                or not isinstance(self.wait_for_subscribers, int)
                or self.wait_for_subscribers < 0):
            raise ValueError(f'wait_for_subscribers = {self.wait_for_subscribers!r} is out '
                             'of range: must be an integer >= 0')
        if not self.joint_name:
            raise ValueError('joint_name must not be empty')

    @property
    def lockstep(self) -> bool:
        """True when paced by the estimator's answers."""
        return self.rate is None


class PlayerNode(Node):
    """Publish a Record's samples in lock-step with the estimator or at a fixed rate.

    Parameters
    ----------
    record : Record
        The samples (``dc_motor_bringup.record``).
    settings : PlayerSettings
        Pacing and names.
    progress : file, optional
        Where progress lines go (None: silent).
    node_name : str
        Name of the node.
    **kwargs
        Forwarded to ``rclpy.node.Node`` (``context``, ``namespace``, ``cli_args``, ...).

    Attributes
    ----------
    done : rclpy.task.Future
        Completed with the exit code (0 played to the end, 1 failed) when the run ends.
    published : int
        Samples published (first deliveries; resends are counted in ``resends``).
    answered : int
        Lock-step: samples answered by an estimate of their stamp.
    last_estimate : JointState or None
        Lock-step: the newest answering estimate.

    Notes
    -----
    Callbacks store and decide; ``_publish_sample`` is the one place that publishes. In
    lock-step the answer to sample k publishes sample k + 1 from within its callback, as
    motor_sim's lock-step does with a command.
    """

    def __init__(self, record: Record, settings: PlayerSettings = PlayerSettings(),
                 progress: Optional[IO[str]] = None, node_name: str = 'player',
                 **kwargs: Any) -> None:
        super().__init__(node_name, start_parameter_services=False, **kwargs)
        self._record = record
        self._settings = settings
        self._progress = progress
        self._stamps: List[int] = record.stamps_ns.tolist()
        self._positions: List[float] = record.position.tolist()
        self._voltages: List[float] = record.voltage.tolist()
        self.done: Future = Future()
        self.published = 0
        self.answered = 0
        self.resends = 0
        self.stale_answers = 0
        self.last_estimate: Optional[JointState] = None
        self.failure = ''
        self._current = -1  # index of the newest published sample
        self._messages: List[Any] = []
        self._created_ns = time.monotonic_ns()
        self._start_ns = 0
        self._last_publish_ns = 0
        self._first_publish_ns = 0  # of the current sample (answer timeout)
        self._last_progress_ns = 0
        self._started = False

        self._applied_publisher = publisher(self, JointState, 'applied_voltage', SAMPLE_QOS)
        self._clock_publisher = (
            publisher(self, ClockMsg, '/clock', CLOCK_QOS) if settings.publish_clock else None)
        self._encoder_publisher = publisher(self, JointState, 'encoder', SAMPLE_QOS)
        self._estimate_subscription = (
            self.create_subscription(JointState, 'estimator/estimate', self._on_estimate,
                                     SAMPLE_QOS)
            if settings.lockstep else None)
        self._startup_timer = wall_timer(self, _STARTUP_CHECK_PERIOD, self._on_startup_timer)
        if settings.lockstep:
            self._loop_timer = wall_timer(
                self, settings.resend_period / _RESEND_CHECKS_PER_PERIOD, self._on_resend_timer,
                autostart=False)
        else:
            assert settings.rate is not None
            period = max(_MIN_TICK_PERIOD, record.sample_time / settings.rate)
            self._loop_timer = wall_timer(self, period, self._on_rate_timer, autostart=False)
        self._say(f'{len(record)} samples of {record.source}, step {record.sample_time:g} s, '
                  f't = {self._stamps[0] / NS_PER_S:g} to {self._stamps[-1] / NS_PER_S:g} s; '
                  + ('lock-step on estimator/estimate' if settings.lockstep
                     else f'{settings.rate:g} x real time')
                  + f'; waiting for {self._waiting_for()}')

    # Start-up ---------------------------------------------------------------------------

    def _waiting_for(self) -> str:
        n = self._settings.wait_for_subscribers
        text = f'{n} subscriber(s) of encoder and applied_voltage'
        if self._settings.lockstep:
            text += ' and an estimator/estimate publisher'
        return text

    def _ready_to_start(self) -> bool:
        n = self._settings.wait_for_subscribers
        if (self._encoder_publisher.get_subscription_count() < n
                or self._applied_publisher.get_subscription_count() < n):
            return False
        return (self._estimate_subscription is None
                or self._estimate_subscription.get_publisher_count() >= 1)

    def _on_startup_timer(self) -> None:
        now_ns = time.monotonic_ns()
        if self._ready_to_start():
            self._startup_timer.cancel()
            self._started = True
            self._start_ns = now_ns
            self._last_progress_ns = now_ns
            self._loop_timer.reset()
            if self._settings.lockstep:
                self._publish_sample(0, now_ns)
            else:
                self._on_rate_timer()
            return
        timeout = self._settings.start_timeout
        if timeout > 0.0 and now_ns - self._created_ns > timeout * NS_PER_S:
            self._startup_timer.cancel()
            self._fail(f'nothing to play to after {timeout:g} s: waiting for '
                       f'{self._waiting_for()}'
                       + (' (start the estimator in this namespace, or pass --rate)'
                          if self._settings.lockstep else ''))

    # Publishing -------------------------------------------------------------------------

    def _publish_sample(self, index: int, now_ns: int) -> None:
        """Publish sample ``index``: applied_voltage, /clock, encoder (motor_sim's order)."""
        stamp = time_msg(self._stamps[index])
        joint = [self._settings.joint_name]
        applied = JointState(name=joint, effort=[self._voltages[index]])
        applied.header.stamp = stamp
        # The encoder message carries the voltage too (the driver contract's one sample
        # message), so that an estimator reads it with either voltage_source.
        encoder = JointState(name=joint, position=[self._positions[index]],
                             effort=[self._voltages[index]])
        encoder.header.stamp = stamp
        self._messages = [applied, ClockMsg(clock=stamp), encoder]
        self._current = index
        self.published += 1
        self._first_publish_ns = now_ns
        self._send(now_ns)

    def _send(self, now_ns: int) -> None:
        applied, clock, encoder = self._messages
        self._applied_publisher.publish(applied)
        if self._clock_publisher is not None:
            self._clock_publisher.publish(clock)
        self._encoder_publisher.publish(encoder)
        self._last_publish_ns = now_ns

    # Lock-step --------------------------------------------------------------------------

    def _on_estimate(self, msg: JointState) -> None:
        if self.done.done() or self._current < 0:
            return
        stamp_ns = msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec
        if stamp_ns != self._stamps[self._current]:
            self.stale_answers += 1  # an answer to a resend of an earlier sample
            return
        self.answered += 1
        self.last_estimate = msg
        now_ns = time.monotonic_ns()
        if self._current + 1 == len(self._stamps):
            self._finish(now_ns)
            return
        self._publish_sample(self._current + 1, now_ns)
        self._report(now_ns)

    def _on_resend_timer(self) -> None:
        if self.done.done():
            return
        now_ns = time.monotonic_ns()
        settings = self._settings
        if now_ns - self._first_publish_ns > settings.answer_timeout * NS_PER_S:
            stamp = self._stamps[self._current] / NS_PER_S
            self._fail(f'no estimator/estimate for sample {self._current} (t = {stamp:.9f} s) '
                       f'within {settings.answer_timeout:g} s after {self.resends} resend(s) in '
                       'all: is the estimator running, with sample_time = '
                       f'{self._record.sample_time:g} s?')
            return
        if now_ns - self._last_publish_ns >= settings.resend_period * NS_PER_S:
            self.resends += 1
            self._send(now_ns)
        self._report(now_ns)

    # Fixed rate -------------------------------------------------------------------------

    def _on_rate_timer(self) -> None:
        if self.done.done():
            return
        now_ns = time.monotonic_ns()
        rate = self._settings.rate
        assert rate is not None
        elapsed_s = (now_ns - self._start_ns) / NS_PER_S * rate
        due_ns = self._stamps[0] + elapsed_s * NS_PER_S
        burst = 0
        while (self._current + 1 < len(self._stamps) and burst < _MAX_BURST
               and self._stamps[self._current + 1] <= due_ns):
            self._publish_sample(self._current + 1, now_ns)
            burst += 1
        if self._current + 1 == len(self._stamps):
            self._loop_timer.cancel()
            acknowledged = all(
                publisher.wait_for_all_acked(Duration(seconds=_DRAIN_TIMEOUT))
                for publisher in (self._applied_publisher, self._encoder_publisher))
            if not acknowledged:
                self._say(f'not every subscriber acknowledged the last samples within '
                          f'{_DRAIN_TIMEOUT:g} s')
            self._finish(time.monotonic_ns())
            return
        self._report(now_ns)

    # End --------------------------------------------------------------------------------

    def _status(self, now_ns: int) -> str:
        index = max(self._current, 0)
        sim_s = (self._stamps[index] - self._stamps[0]) / NS_PER_S
        wall_s = max((now_ns - self._start_ns) / NS_PER_S, 1e-9) if self._started else 0.0
        factor = f'{sim_s / wall_s:.2f} x real time' if wall_s > 0.0 else 'not started'
        text = (f'{self.published}/{len(self._stamps)} samples '
                f'({100.0 * self.published / len(self._stamps):.1f} %), '
                f't = {self._stamps[index] / NS_PER_S:.3f} s, {factor}')
        if self._settings.lockstep:
            text += f', answered {self.answered}, resends {self.resends}'
        return text

    def _report(self, now_ns: int) -> None:
        if now_ns - self._last_progress_ns >= self._settings.progress_period * NS_PER_S:
            self._last_progress_ns = now_ns
            self._say(self._status(now_ns))

    def _say(self, text: str) -> None:
        if self._progress is not None:
            print(f'player: {text}', file=self._progress, flush=True)

    def _finish(self, now_ns: int) -> None:
        self._loop_timer.cancel()
        self._say(f'done: {self._status(now_ns)}, '
                  f'{(now_ns - self._start_ns) / NS_PER_S:.1f} s wall')
        if not self.done.done():
            self.done.set_result(EXIT_OK)

    def _fail(self, reason: str) -> None:
        self._loop_timer.cancel()
        self.failure = reason  # main() prints it
        if not self.done.done():
            self.done.set_result(EXIT_FAILED)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='player', description="Publish a recording's encoder and applied_voltage samples "
        '(and /clock) to a running graph in sim time: in lock-step with the estimator '
        '(default) or at a fixed rate (--rate).')
    add_source_arguments(parser)
    parser.add_argument('--rate', type=float, default=None,
                        help='fixed rate, as a real-time factor (default: lock-step on '
                        'estimator/estimate)')
    defaults = PlayerSettings()
    parser.add_argument('--resend-period', type=float, default=defaults.resend_period,
                        help='lock-step: re-publish an unanswered sample after this long '
                        '[s, wall] (default: %(default)g)')
    parser.add_argument('--answer-timeout', type=float, default=defaults.answer_timeout,
                        help='lock-step: fail when a sample has no answer after this long '
                        '[s, wall] (default: %(default)g)')
    parser.add_argument('--start-timeout', type=float, default=defaults.start_timeout,
                        help='fail if the receivers are not there after this long [s, wall] '
                        '(default: 0, wait for ever)')
    parser.add_argument('--wait-for-subscribers', type=int,
                        default=defaults.wait_for_subscribers,
                        help='subscribers of encoder and applied_voltage to wait for before '
                        'the first sample (default: %(default)s)')
    parser.add_argument('--joint-name', default=defaults.joint_name,
                        help='JointState name[0] (default: %(default)s)')
    parser.add_argument('--no-clock', action='store_true', help='do not publish /clock')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    return parser


def main(args: Optional[List[str]] = None) -> int:
    """Run the player (see the module docstring); returns the exit code.

    Parameters
    ----------
    args : list of str, optional
        The whole command line, program name first (``sys.argv`` if None); ROS arguments
        after ``--ros-args`` go to rclpy.
    """
    argv = list(sys.argv if args is None else args)
    options = _parser().parse_args(remove_ros_args(argv)[1:])
    try:
        settings = PlayerSettings(
            rate=options.rate, resend_period=options.resend_period,
            answer_timeout=options.answer_timeout, start_timeout=options.start_timeout,
            wait_for_subscribers=options.wait_for_subscribers, joint_name=options.joint_name,
            publish_clock=not options.no_clock)
        record = load_from_options(options)
    except (OSError, ValueError) as error:
        print(f'player: {error}', file=sys.stderr)
        return EXIT_INVALID_PARAMETER
    return _run(argv, record, settings, None if options.quiet else sys.stderr)


def _run(argv: Sequence[str], record: Record, settings: PlayerSettings,
         progress: Optional[IO[str]]) -> int:
    """Spin the player until it is done or SIGINT / SIGTERM (``ros_main.run_node``)."""
    def outcome(node: PlayerNode) -> Optional[int]:
        if not node.done.done():
            return None
        code = int(node.done.result())
        if code != EXIT_OK:
            print(f'player: {node.failure}', file=sys.stderr)
        return code

    def on_signal(node: PlayerNode) -> None:
        if progress is not None:
            print(f'player: stopped after {node.published} of {len(record)} samples',
                  file=progress, flush=True)

    return run_node('player', lambda: PlayerNode(record, settings, progress), list(argv),
                    outcome=outcome, on_signal=on_signal)


if __name__ == '__main__':
    sys.exit(main())
