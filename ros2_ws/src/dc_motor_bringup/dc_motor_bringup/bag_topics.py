"""The recorder's topics and bag settings: what the graph publishes, with which QoS.

``GRAPH_TOPICS`` lists the topics of the closed-loop graph with their publishers' QoS,
``bag_qos`` converts an offered rclpy QoS profile into what rosbag2 writes as
``offered_qos_profiles``, and ``STORAGES`` and ``TYPESTORE`` are the storage plugins and the
Jazzy typestore that the recorder (``dc_motor_bringup.recorder``), the recovery of its bags
(``dc_motor_bringup.bag_recovery``) and ``dc_motor_bringup.recording.write_bag`` write with.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

from dc_motor_common.ros_common import SAMPLE_QOS
from rclpy.qos import QoSProfile
from rosbags.interfaces import (
    Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)
from rosbags.rosbag2 import StoragePlugin
from rosbags.typesys import get_typestore, Stores

__all__ = ['GRAPH_TOPICS', 'STORAGES', 'TYPESTORE', 'TopicSpec', 'bag_qos']

#: Storage plugins by their ``ros2 bag record -s`` name.
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}

_NS_PER_S = 1_000_000_000
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


@dataclass(frozen=True)
class TopicSpec:
    """A topic the recorder subscribes to before it is discovered.

    Attributes
    ----------
    name : str
        Topic name, relative (resolved in the recorder's namespace) or absolute.
    msgtype : str
        ROS type, e.g. ``'sensor_msgs/msg/JointState'``.
    latched : bool
        True if its publishers are TRANSIENT_LOCAL: the recorder then asks for the history.
    depth : int
        History depth of its publishers (KEEP_LAST), written to the bag's QoS metadata when
        discovery does not report it.
    per_sample : bool
        True if the graph publishes one message per simulator sample, stamped with it.
    """

    name: str
    msgtype: str
    latched: bool = False
    depth: int = SAMPLE_QOS.depth
    per_sample: bool = False


_JOINT_STATE = 'sensor_msgs/msg/JointState'

#: The topics of the closed-loop graph (README, "The node graph"), with their publishers'
#: QoS: dc_motor_sim.node, algebraic_estimator.node and adaptive_pd.node define the profiles.
GRAPH_TOPICS: Tuple[TopicSpec, ...] = (
    TopicSpec('applied_voltage', _JOINT_STATE, per_sample=True),
    TopicSpec('ground_truth', _JOINT_STATE, per_sample=True),
    TopicSpec('/clock', 'rosgraph_msgs/msg/Clock', depth=1, per_sample=True),
    TopicSpec('encoder', _JOINT_STATE, per_sample=True),
    TopicSpec('ground_truth/parameters', _JOINT_STATE, latched=True, depth=1),
    TopicSpec('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', depth=10),
    TopicSpec('estimator/estimate', _JOINT_STATE, per_sample=True),
    TopicSpec('estimator/ready', 'std_msgs/msg/Bool', latched=True, depth=1),
    TopicSpec('voltage_command', _JOINT_STATE, per_sample=True),
    TopicSpec('controller/state', _JOINT_STATE, per_sample=True),
    TopicSpec('controller/events', 'std_msgs/msg/String', latched=True, depth=20),
    # rcl's own topics: /rosout is latched with depth 1000 (rcl's rosout QoS), and
    # /parameter_events uses the parameter-events profile (depth 1000).
    TopicSpec('/rosout', 'rcl_interfaces/msg/Log', latched=True, depth=1000),
    TopicSpec('/parameter_events', 'rcl_interfaces/msg/ParameterEvent', depth=1000),
)


def _qos_time(duration_ns: int) -> QosTime:
    return QosTime(*divmod(int(duration_ns), _NS_PER_S))


def bag_qos(profile: QoSProfile, spec: Optional[TopicSpec]) -> Qos:
    """Convert the offered QoS of one publisher to what rosbag2 writes in the metadata.

    Discovery does not carry the history (DDS does not announce it): it comes back UNKNOWN
    with depth 0, and is then taken from ``spec``, the profile the graph's node uses.
    """
    history = QosHistory.__members__.get(profile.history.name, QosHistory.UNKNOWN)
    depth = int(profile.depth)
    if spec is not None and (history in (QosHistory.UNKNOWN, QosHistory.SYSTEM_DEFAULT)
                             or depth == 0):
        history, depth = QosHistory.KEEP_LAST, spec.depth
    return Qos(
        history=history, depth=depth,
        reliability=QosReliability.__members__.get(
            profile.reliability.name, QosReliability.UNKNOWN),
        durability=QosDurability.__members__.get(
            profile.durability.name, QosDurability.UNKNOWN),
        deadline=_qos_time(profile.deadline.nanoseconds),
        lifespan=_qos_time(profile.lifespan.nanoseconds),
        liveliness=QosLiveliness.__members__.get(
            profile.liveliness.name, QosLiveliness.UNKNOWN),
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration.nanoseconds),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))
