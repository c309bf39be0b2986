"""The pieces every node of the graph is built from: publishers, wall timers, diagnostics.

- :func:`publisher`: a publisher without rclpy's default QoS-event handler
  (:func:`~dc_motor_common.ros_common.quiet_publisher`); :func:`publish_if_heard`: its
  publish only where a subscription matches;
- :func:`wall_timer`: a timer on the steady wall clock, for housekeeping that must run
  whatever ``use_sim_time`` says;
- :class:`Diagnostics`: the node's one ``/diagnostics`` status every second of wall time, and
  the problem counters that grew since the last report (``with_new_problems`` raises the
  status to WARN for them); a node on a real-time path publishes it at its safe point;
- :class:`WarnOnce`: a warning for the first problem of each kind, the later ones only
  counted.
"""

from __future__ import annotations

from typing import Any, Callable, Dict, Mapping, Optional, Set

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rclpy.timer import Timer

from .ros_common import DIAGNOSTICS_QOS, new_problems, quiet_publisher

__all__ = ['DIAGNOSTICS_MAX_WAIT', 'DIAGNOSTICS_PERIOD', 'Diagnostics', 'WarnOnce',
           'publish_if_heard', 'publisher', 'wall_timer']

#: Wall-clock period [s] of /diagnostics: the rate diagnostic_updater uses by default.
DIAGNOSTICS_PERIOD = 1.0
#: Longest wall time [s] a due report waits for its node's safe point before it goes out
#: anyway (a node whose samples stopped still reports): 50 periods of a 1 kHz loop, a
#: twentieth of the report period.
DIAGNOSTICS_MAX_WAIT = 0.05


def publisher(node: Node, msg_type: Any, topic: str, qos: QoSProfile) -> Publisher:
    """Create a publisher of ``node`` without the default QoS-event handler."""
    return node.create_publisher(msg_type, topic, qos, event_callbacks=quiet_publisher())


def publish_if_heard(topic_publisher: Publisher, msg: Any) -> bool:
    """Publish ``msg`` if a subscription matches the publisher; return whether it did.

    For the per-sample topics that tools read (a recorder, a plot) and the loop does not: a
    publish costs 20-25 us of CPU here even when nobody subscribes (rclpy converts the
    message first), the count of matched subscriptions 3 us. A VOLATILE topic gives a
    subscriber nothing published before it matched, so a publish to nobody is lost anyway.
    """
    if topic_publisher.get_subscription_count() == 0:
        return False
    topic_publisher.publish(msg)
    return True


def wall_timer(node: Node, period_s: float, callback: Callable[[], None],
               autostart: bool = True) -> Timer:
    """Create a timer of ``node`` on the steady wall clock (period in wall seconds)."""
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME),
                             autostart=autostart)


class Diagnostics:
    """The node's one DiagnosticStatus on ``/diagnostics``, every second of wall time.

    Parameters
    ----------
    node : rclpy.node.Node
        The node; the status is named after it and stamped with its clock.
    hardware_id : str
        ``hardware_id`` of the status (the package).
    problems : callable
        Returns the counters whose increase deserves a warning.
    report : callable
        Publishes the status (calls :meth:`publish`); run by the timer.
    wait_for_safe_point : bool
        A node on a real-time path: a due report waits for the node's next
        :meth:`safe_point` (right after its answer to a sample), at most
        ``DIAGNOSTICS_MAX_WAIT``, so that it never delays a sample or a command.

    Notes
    -----
    A report costs 0.1-0.3 ms of CPU here (about 30 values): as long as the round trip of a
    1 kHz sample's answer, and more than its slack. The messages are built once and refilled
    (a KeyValue's constructor costs several microseconds; the publish copies them).
    """

    def __init__(self, node: Node, hardware_id: str, problems: Callable[[], Mapping[str, int]],
                 report: Callable[[], None], wait_for_safe_point: bool = False) -> None:
        self._node = node
        self._problems = problems
        self._report = report
        self._reported: Dict[str, int] = dict(problems())
        self.publisher = publisher(node, DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self._status = DiagnosticStatus(name=node.get_fully_qualified_name(),
                                        hardware_id=hardware_id)
        self._array = DiagnosticArray(status=[self._status])
        self._key_values: Dict[str, KeyValue] = {}
        self._due = False
        self._fallback: Optional[Timer] = (
            wall_timer(node, DIAGNOSTICS_MAX_WAIT, self._on_fallback, autostart=False)
            if wait_for_safe_point else None)
        self.timer = wall_timer(node, DIAGNOSTICS_PERIOD, self._on_timer)

    def _on_timer(self) -> None:
        if self._fallback is None:
            self._report()
            return
        self._due = True
        self._fallback.reset()

    @property
    def due(self) -> bool:
        """Whether a report waits for the node's safe point."""
        return self._due

    def safe_point(self) -> None:
        """Publish the report that waits for this moment, if one does (cheap otherwise)."""
        if self._due:
            self._release()

    def _on_fallback(self) -> None:
        if self._due:
            self._release()
        elif self._fallback is not None:
            self._fallback.cancel()

    def _release(self) -> None:
        self._due = False
        if self._fallback is not None:
            self._fallback.cancel()
        self._report()

    def new_problems(self) -> Dict[str, int]:
        """Return how much each problem counter grew since the last call (only those)."""
        problems = dict(self._problems())
        grown = new_problems(problems, self._reported)
        self._reported = problems
        return grown

    def publish(self, level: int, message: str, values: Mapping[str, str]) -> None:
        """Publish the status (``with_new_problems`` tells the new problems in it).

        Stamped with the node's clock; ``values`` become the KeyValue pairs, in order.
        """
        status = self._status
        status.level = level
        status.message = message
        pairs = []
        for key, value in values.items():
            pair = self._key_values.get(key)
            if pair is None:
                pair = self._key_values[key] = KeyValue(key=key)
            pair.value = value
            pairs.append(pair)
        status.values = pairs
        self._array.header.stamp = self._node.get_clock().now().to_msg()
        self.publisher.publish(self._array)


class WarnOnce:
    """A warning for the first problem of each kind; the later ones are only counted.

    Parameters
    ----------
    node : rclpy.node.Node
        The node whose logger warns.
    """

    def __init__(self, node: Node) -> None:
        self._node = node
        self._kinds: Set[str] = set()

    def __call__(self, kind: str, text: str) -> None:
        """Warn with ``text`` if this is the first problem of ``kind``."""
        if kind not in self._kinds:
            self._kinds.add(kind)
            self._node.get_logger().warning(
                f'{text} (later ones are only counted on /diagnostics)')
