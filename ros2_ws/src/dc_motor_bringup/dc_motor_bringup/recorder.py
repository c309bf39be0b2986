"""Recorder node: every topic of the simulation graph into one rosbag2 bag, nothing lost.

The node subscribes with ``raw=True`` (the CDR bytes go into the bag unchanged) to the known
topics of the graph (``GRAPH_TOPICS`` of ``dc_motor_bringup.bag_topics``) and to every other
topic that appears in the graph (``get_topic_names_and_types``, polled), and writes them with
the ``rosbags`` library: MCAP by default, sqlite3 on request, type hashes from the Jazzy
typestore and the publishers' QoS as ``offered_qos_profiles``, as ``ros2 bag record`` does.

Timestamps (bag time, ns) are simulated time: the header stamp of a message that has one
(``std_msgs/Header`` or a ``builtin_interfaces/Time`` first, as ``/clock``), else the latest
``/clock``. A header stamp more than ``_SIM_TIME_MARGIN_NS`` ahead of the latest /clock is on
another time base (the motor_sim stamps its /diagnostics with its wall clock) and is replaced
by the latest /clock as well.

Nothing is lost. Every subscription keeps all samples (KEEP_ALL, so a recorder that falls
behind the lock-step loop queues instead of overwriting), and ``gate_topics`` delay the
subscription to ``last_topics`` (the encoder): the simulator waits for its encoder
subscribers before sample 0, so once the recorder's encoder subscription exists every other
subscription of the recorder is already matched. The bag is readable after SIGINT or
SIGTERM (``close`` in a finally), and after a SIGKILL up to the last flush
(``flush_period``): the pending MCAP chunk is closed and flushed, the sqlite3 transaction
committed; ``reindex`` (``dc_motor_bringup.bag_recovery``; on the command line ``python -m
dc_motor_bringup.recorder reindex BAG``) then rebuilds the index and metadata.yaml of such a
bag.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import importlib
import json
import os
from pathlib import Path
import sqlite3
import struct
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Sequence

from dc_motor_bringup.bag_recovery import reindex
from dc_motor_bringup.bag_topics import bag_qos, GRAPH_TOPICS, STORAGES, TopicSpec, TYPESTORE
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rosbags.interfaces import Qos
from rosbags.rosbag2 import Writer
from rosbags.typesys.store import Typestore

__all__ = ['Recorder', 'main']

_NS_PER_S = 1_000_000_000
# A header stamp later than the latest /clock by more than this [ns] is not simulated time
# (wall-clock stamps are ~1.7e18 ns; sample stamps may run one sample ahead of /clock,
# since applied_voltage and ground_truth are published before the /clock of their sample).
_SIM_TIME_MARGIN_NS = _NS_PER_S
# Wall periods [s]: the gate check (start-up only), the topic discovery and the flush that
# makes a killed recorder's bag recoverable up to this long before the kill.
_GATE_PERIOD = 0.01
_DISCOVERY_PERIOD = 0.2
_FLUSH_PERIOD = 0.5


def _quiet_subscription() -> SubscriptionEventCallbacks:
    """Return event callbacks without rclpy's default QoS-event handler for a subscription.

    The recorder matches each publisher's QoS itself; the default handler would only add a
    waitable that every executor iteration visits (about 20 us per topic per sample).
    """
    return SubscriptionEventCallbacks(use_default_callbacks=False)


def _message_class(msgtype: str) -> Any:
    """Import the Python message class of ``'pkg/msg/Name'`` (ImportError if unknown)."""
    package, kind, name = msgtype.split('/')
    module = importlib.import_module(f'{package}.{kind}')
    try:
        return getattr(module, name)
    except AttributeError as error:
        raise ImportError(f'{msgtype} is not in {package}.{kind}') from error


def _has_leading_stamp(typestore: Typestore, msgtype: str) -> bool:
    """Tell whether the CDR of ``msgtype`` starts with a Time (in a Header or alone)."""
    try:
        first = typestore.fielddefs[msgtype][1][0][1]
    except (KeyError, IndexError):
        return False
    return first[1] in ('std_msgs/msg/Header', 'builtin_interfaces/msg/Time')


def _leading_stamp_ns(data: bytes) -> Optional[int]:
    """Read the Time at the start of a CDR message [ns] (after the encapsulation header)."""
    if len(data) < 12:
        return None
    little = data[1] & 1  # encapsulation 0x0001 CDR_LE, 0x0000 CDR_BE
    sec, nanosec = struct.unpack_from('<iI' if little else '>iI', data, 4)
    return int(sec) * _NS_PER_S + int(nanosec)


def _subscription_qos(latched: bool, reliable: bool = True) -> QoSProfile:
    """Build what the recorder asks for: all samples (KEEP_ALL), history if latched."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


@dataclass
class _Topic:
    """State of one recorded topic."""

    name: str  # fully resolved
    msgtype: str
    spec: Optional[TopicSpec]
    leading_stamp: bool
    subscription: Optional[Subscription] = None
    connection: Any = None  # rosbags Connection, added with the first message
    count: int = 0
    # Messages stamped later than every one before (a lock-step resend repeats its stamp).
    new_stamps: int = 0
    latest_stamp_ns: Optional[int] = None  # header stamp of the newest message
    latest_data: Optional[bytes] = None


class Recorder(Node):
    """Record every topic of the graph into a rosbag2 bag (see the module docstring).

    Parameters
    ----------
    bag_path : str or Path
        Bag directory to create; must not exist.
    storage : str
        ``'mcap'`` or ``'sqlite3'``.
    topics : sequence of TopicSpec
        Topics to subscribe to before they are discovered.
    gate_topics : sequence of str
        Names (as in ``topics``) whose recorder subscription must be matched to a publisher
        before the ``last_topics`` are subscribed to.
    last_topics : sequence of str
        Names subscribed to only once the gate is open (the encoder, which starts the
        lock-step simulator).
    gate : callable, optional
        Further condition for opening the gate, called with the recorder (the bring-up
        checks the other nodes' endpoints in the graph).
    custom_data : dict, optional
        ``custom_data`` of the bag's metadata (strings).
    discover : bool
        Also record every topic that appears in the graph.
    node_name : str
        Name of the node.
    **kwargs
        Forwarded to ``rclpy.node.Node``.

    Raises
    ------
    ValueError
        For an unknown storage, or if ``bag_path`` exists.
    """

    def __init__(self, bag_path: 'str | os.PathLike[str]', storage: str = 'mcap',
                 topics: Sequence[TopicSpec] = GRAPH_TOPICS,
                 gate_topics: Sequence[str] = (), last_topics: Sequence[str] = (),
                 gate: Optional[Callable[['Recorder'], bool]] = None,
                 custom_data: Optional[Dict[str, str]] = None, discover: bool = True,
                 node_name: str = 'recorder', **kwargs: Any) -> None:
        if storage not in STORAGES:
            raise ValueError(f'storage = {storage!r} is invalid: must be one of '
                             f'{sorted(STORAGES)}')
        path = Path(bag_path)
        if path.exists():
            raise ValueError(f'bag {path} exists already')
        super().__init__(node_name, start_parameter_services=False, **kwargs)
        self.bag_path = path
        self.storage = storage
        self._writer: Optional[Writer] = Writer(
            path, version=Writer.VERSION_LATEST, storage_plugin=STORAGES[storage])
        for key, value in (custom_data or {}).items():
            self._writer.set_custom_data(key, value)
        self._writer.open()
        self._topics: Dict[str, _Topic] = {}
        self._skipped: set[str] = set()
        self._latest_clock_ns: Optional[int] = None
        self._clock_topic = self.resolve_topic_name('/clock')
        self._specs = {self.resolve_topic_name(spec.name): spec for spec in topics}
        self._gate_names = [self.resolve_topic_name(name) for name in gate_topics]
        self._last_names = {self.resolve_topic_name(name) for name in last_topics}
        self._gate = gate
        self.gate_open = False
        self.opened_ns = time.monotonic_ns()

        for name, spec in self._specs.items():
            if name not in self._last_names:
                self._subscribe(name, spec.msgtype, spec, spec.latched, True)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._gate_timer = self.create_timer(_GATE_PERIOD, self._check_gate, clock=wall)
        self._discovery_timer = (
            self.create_timer(_DISCOVERY_PERIOD, self._discover, clock=wall)
            if discover else None)
        self._flush_timer = self.create_timer(_FLUSH_PERIOD, self.flush, clock=wall)
        self._check_gate()

    # Subscriptions ----------------------------------------------------------------------

    def _subscribe(self, name: str, msgtype: str, spec: Optional[TopicSpec], latched: bool,
                   reliable: bool) -> None:
        if name in self._topics or name in self._skipped:
            return
        try:
            message_class = _message_class(msgtype)
            TYPESTORE.hash_rihs01(msgtype)
        except Exception as error:  # noqa: B902 - any unknown type is skipped the same way
            self._skipped.add(name)
            self.get_logger().warning(f'not recording {name} ({msgtype}): {error}')
            return
        topic = _Topic(name=name, msgtype=msgtype, spec=spec,
                       leading_stamp=_has_leading_stamp(TYPESTORE, msgtype))
        self._topics[name] = topic
        topic.subscription = self.create_subscription(
            message_class, name, lambda data, topic=topic: self._on_message(topic, data),
            _subscription_qos(latched, reliable), raw=True, event_callbacks=_quiet_subscription())

    def _check_gate(self) -> None:
        """Subscribe to the last topics once the gate topics have their publishers."""
        if self.gate_open:
            return
        for name in self._gate_names:
            topic = self._topics.get(name)
            if topic is None or topic.subscription is None:
                continue
            if topic.subscription.get_publisher_count() < 1:
                return
        if self._gate is not None and not self._gate(self):
            return
        self.gate_open = True
        self._gate_timer.cancel()
        for name in sorted(self._last_names):
            spec = self._specs.get(name)
            if spec is not None:
                self._subscribe(name, spec.msgtype, spec, spec.latched, True)

    def _discover(self) -> None:
        """Subscribe to topics that appeared in the graph, with their publishers' QoS."""
        if not self.gate_open:
            return
        for name, types in self.get_topic_names_and_types():
            if name in self._topics or name in self._skipped or name in self._last_names:
                continue
            if any(token.startswith('_') for token in name.split('/')):
                continue  # hidden topics, as ros2 bag record -a
            publishers = self.get_publishers_info_by_topic(name)
            if not publishers:
                continue
            if len(types) != 1:
                self._skipped.add(name)
                self.get_logger().warning(f'not recording {name}: several types {types}')
                continue
            latched = all(info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                          for info in publishers)
            reliable = all(info.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                           for info in publishers)
            self._subscribe(name, types[0], self._specs.get(name), latched, reliable)

    # Writing ----------------------------------------------------------------------------

    def _on_message(self, topic: _Topic, data: bytes) -> None:
        writer = self._writer
        if writer is None:
            return
        stamp_ns = _leading_stamp_ns(data) if topic.leading_stamp else None
        if topic.name == self._clock_topic and stamp_ns is not None:
            self._latest_clock_ns = stamp_ns
        timestamp = self._timestamp(stamp_ns)
        if topic.connection is None:
            topic.connection = self._add_connection(writer, topic)
        writer.write(topic.connection, timestamp, data)
        topic.count += 1
        topic.latest_data = data
        if stamp_ns is not None:
            if topic.latest_stamp_ns is None or stamp_ns > topic.latest_stamp_ns:
                topic.new_stamps += 1
            topic.latest_stamp_ns = stamp_ns

    def _timestamp(self, stamp_ns: Optional[int]) -> int:
        """Bag time [ns] of a message with header stamp ``stamp_ns`` (None: no header)."""
        clock = self._latest_clock_ns if self._latest_clock_ns is not None else 0
        if stamp_ns is not None and 0 <= stamp_ns <= clock + _SIM_TIME_MARGIN_NS:
            return stamp_ns
        return clock

    def _offered_qos(self, topic: _Topic) -> List[Qos]:
        infos: List[TopicEndpointInfo] = self.get_publishers_info_by_topic(topic.name)
        if not infos and topic.spec is not None:
            # No publisher known (a topic that never published): the graph's profile.
            durability = (DurabilityPolicy.TRANSIENT_LOCAL if topic.spec.latched
                          else DurabilityPolicy.VOLATILE)
            return [bag_qos(QoSProfile(depth=topic.spec.depth, durability=durability,
                                       reliability=ReliabilityPolicy.RELIABLE), topic.spec)]
        return [bag_qos(info.qos_profile, topic.spec) for info in infos]

    def _add_connection(self, writer: Writer, topic: _Topic) -> Any:
        return writer.add_connection(
            topic.name, topic.msgtype, typestore=TYPESTORE, serialization_format='cdr',
            offered_qos_profiles=self._offered_qos(topic))

    def flush(self) -> None:
        """Make everything written so far survive a kill (see the module docstring).

        Notes
        -----
        Uses the storage objects of rosbags 0.11.9 (pinned): ``McapWriter.close_chunk`` and
        its file, ``Sqlite3Writer.conn``. Without this, rosbags keeps up to 1 MiB of MCAP
        chunk, and the whole sqlite3 transaction, in memory until ``close``.
        """
        writer = self._writer
        storage: Any = None if writer is None else writer.storage
        if storage is None:
            return
        chunk = getattr(storage, 'chunk', None)
        if chunk is not None and chunk.bio.tell():
            storage.close_chunk()
        bio = getattr(storage, 'bio', None)
        if bio is not None:
            bio.flush()
        conn = getattr(storage, 'conn', None)
        if conn is not None:
            conn.commit()

    def close(self) -> None:
        """Write the summary and metadata.yaml; later messages are ignored. Idempotent."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        for topic in self._topics.values():
            if topic.connection is None:
                # Subscribed but silent: listed with 0 messages, as ros2 bag does.
                topic.connection = self._add_connection(writer, topic)
        writer.close()

    @property
    def closed(self) -> bool:
        """True once ``close`` has run."""
        return self._writer is None

    # Queries ----------------------------------------------------------------------------

    @property
    def latest_clock_ns(self) -> Optional[int]:
        """Latest /clock received [ns], None before the first."""
        return self._latest_clock_ns

    def counts(self) -> Dict[str, int]:
        """Messages recorded per topic (fully resolved names)."""
        return {name: topic.count for name, topic in sorted(self._topics.items())}

    def stamps(self, name: str) -> int:
        """Messages of ``name`` stamped later than every one before (resends not counted)."""
        topic = self._topics.get(self.resolve_topic_name(name))
        return 0 if topic is None else topic.new_stamps

    def latest_stamp_ns(self, name: str) -> Optional[int]:
        """Header stamp [ns] of the newest message of ``name`` (relative names resolved)."""
        topic = self._topics.get(self.resolve_topic_name(name))
        return None if topic is None else topic.latest_stamp_ns

    def latest_data(self, name: str) -> Optional[bytes]:
        """CDR bytes of the newest message of ``name``, None before the first."""
        topic = self._topics.get(self.resolve_topic_name(name))
        return None if topic is None else topic.latest_data

    def destroy_node(self) -> None:
        """Close the bag, then destroy the node."""
        self.close()
        super().destroy_node()


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m dc_motor_bringup.recorder reindex BAG``: recover a killed recorder's bag."""
    parser = argparse.ArgumentParser(
        prog='python -m dc_motor_bringup.recorder',
        description='Tools for bags of the dc_motor_sim recorder.')
    commands = parser.add_subparsers(dest='command', required=True)
    recover = commands.add_parser(
        'reindex', help='rebuild the index and metadata.yaml of a bag whose recorder was '
        'killed (messages up to its last flush)')
    recover.add_argument('bag', type=Path)
    options = parser.parse_args(argv)
    try:
        counts = reindex(options.bag)
    except (OSError, ValueError, sqlite3.Error) as error:
        print(f'reindex: {error}', file=sys.stderr)
        return 1
    if not counts:
        print(f'{options.bag} is complete (it has a metadata.yaml): nothing to do')
    else:
        json.dump(counts, sys.stdout, indent=1)
        sys.stdout.write('\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
