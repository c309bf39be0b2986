"""ROS plumbing shared by every node and tool of the graph: QoS, stamps, publishers, diagnostics.

The profiles every node of the graph must agree on, and the way each publishes its
``/diagnostics`` status, are defined once here; the simulator, the estimator, the controller
and the tools depend on this package, and it depends on none of them.
"""

from __future__ import annotations

from typing import Dict, Mapping, Tuple

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions

NS_PER_S = 1_000_000_000

# Samples (encoder, applied_voltage, ground_truth, estimator/estimate, voltage_command,
# controller/state). RELIABLE: lock-step needs every sample answered and the recorder must not
# lose any (a RELIABLE subscriber never connects to a BEST_EFFORT publisher). VOLATILE: a late
# joiner has no use for old samples. KEEP_LAST 1000 (1 s at 1 kHz): a reader that falls
# behind (a recorder starved of CPU on a loaded machine) gets the samples it missed repaired
# from the publisher's history for that long; a publisher never blocks on a slow reader.
SAMPLE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# Real-time commands (voltage_command as the simulator takes it in real time): KEEP_LAST 1,
# latest wins. A reader that fell behind finds only the newest command waiting, never a queue
# of stale ones. RELIABLE, so that a RELIABLE writer (the controller, SAMPLE_QOS) matches it
# and a lost packet of the newest command is repaired.
LATEST_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# The sample subscriptions of the estimator and the controller take the standard ROS QoS
# overrides (history, depth, reliability), read-only parameters such as
# ``qos_overrides./encoder.subscription.depth``: a controller in its own process in real time
# sets depth 1 (latest wins, as LATEST_QOS), so that when it fell behind it answers the newest
# sample instead of working through a queue of old ones; the estimator keeps SAMPLE_QOS (it
# needs every sample).
SAMPLE_QOS_OVERRIDES = QoSOverridingOptions.with_default_policies()
# Latched state (ground_truth/parameters, estimator/ready). TRANSIENT_LOCAL depth 1 hands the
# state in effect to a subscriber that joins late (a recorder, a review tool); it must ask
# for TRANSIENT_LOCAL as well to get it.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# /clock: only the latest time matters. A RELIABLE writer also serves rclpy's TimeSource,
# which subscribes BEST_EFFORT depth 1.
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# ~/events: the history of mode changes is latched. TRANSIENT_LOCAL depth 20 hands a
# subscriber that joins late (a recorder, a review tool) the last 20 changes; it must ask
# for TRANSIENT_LOCAL as well to get them.
EVENTS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=20,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# /diagnostics: the default profile, as diagnostic_updater and the aggregator use it.
DIAGNOSTICS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def stamp_to_ns(stamp: TimeMsg) -> int:
    """Return the integer time [ns] of a stamp message."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def time_msg(stamp_ns: int) -> TimeMsg:
    """Return the stamp message of an integer time [ns] >= 0."""
    return TimeMsg(sec=stamp_ns // NS_PER_S, nanosec=stamp_ns % NS_PER_S)


def stamp_text(stamp_ns: int) -> str:
    """Return the exact decimal seconds of a stamp [ns], e.g. '0.024000000'."""
    seconds, nanoseconds = divmod(stamp_ns, NS_PER_S)
    return f'{seconds}.{nanoseconds:09d}'


def quiet_publisher() -> PublisherEventCallbacks:
    """Return event callbacks without rclpy's default QoS-event handler for a publisher.

    Each default handler is a waitable that every executor iteration visits: about 20 us per
    handler per sample in the lock-step loop, which doubled its cost. The subscriptions keep
    theirs: they warn about an incompatible publisher, which is where a QoS mismatch shows.
    """
    return PublisherEventCallbacks(use_default_callbacks=False)


def new_problems(problems: Mapping[str, int], reported: Mapping[str, int]) -> Dict[str, int]:
    """Return how much each problem counter grew since the last report (only those that did)."""
    return {key: value - reported.get(key, 0) for key, value in problems.items()
            if value > reported.get(key, 0)}


def with_new_problems(level: int, message: str,
                      new: Mapping[str, int]) -> Tuple[int, str]:
    """Return the status level and message once the new problems are told.

    New problems raise an OK status to WARN (an ERROR stays ERROR) and are appended to the
    message as ``key +increase``.
    """
    if not new:
        return level, message
    if level == DiagnosticStatus.OK:
        level = DiagnosticStatus.WARN
    return level, message + '; ' + ', '.join(f'{key} +{value}' for key, value in new.items())
