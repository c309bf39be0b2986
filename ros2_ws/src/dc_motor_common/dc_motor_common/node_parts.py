"""The pieces every node of the graph is built from: publishers, wall timers, diagnostics.

- :func:`publisher`: a publisher without rclpy's default QoS-event handler
  (:func:`~dc_motor_common.ros_common.quiet_publisher`);
- :func:`wall_timer`: a timer on the steady wall clock, for housekeeping that must run
  whatever ``use_sim_time`` says;
- :class:`Diagnostics`: the node's one ``/diagnostics`` status every second of wall time, and
  the problem counters that grew since the last report (``with_new_problems`` raises the
  status to WARN for them);
- :class:`WarnOnce`: a warning for the first problem of each kind, the later ones only
  counted.
"""

from __future__ import annotations

from typing import Any, Callable, Dict, Mapping, Set

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rclpy.timer import Timer

from .ros_common import DIAGNOSTICS_QOS, new_problems, publish_status, quiet_publisher

__all__ = ['DIAGNOSTICS_PERIOD', 'Diagnostics', 'WarnOnce', 'publisher', 'wall_timer']

#: Wall-clock period [s] of /diagnostics: the rate diagnostic_updater uses by default.
DIAGNOSTICS_PERIOD = 1.0


def publisher(node: Node, msg_type: Any, topic: str, qos: QoSProfile) -> Publisher:
    """Create a publisher of ``node`` without the default QoS-event handler."""
    return node.create_publisher(msg_type, topic, qos, event_callbacks=quiet_publisher())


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
    """

    def __init__(self, node: Node, hardware_id: str, problems: Callable[[], Mapping[str, int]],
                 report: Callable[[], None]) -> None:
        self._node = node
        self._hardware_id = hardware_id
        self._problems = problems
        self._reported: Dict[str, int] = dict(problems())
        self.publisher = publisher(node, DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self.timer = wall_timer(node, DIAGNOSTICS_PERIOD, report)

    def new_problems(self) -> Dict[str, int]:
        """Return how much each problem counter grew since the last call (only those)."""
        problems = dict(self._problems())
        grown = new_problems(problems, self._reported)
        self._reported = problems
        return grown

    def publish(self, level: int, message: str, values: Mapping[str, str]) -> None:
        """Publish the status (``with_new_problems`` tells the new problems in it)."""
        publish_status(self._node, self.publisher, level, message, self._hardware_id, values)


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
