"""Recovery of a killed recorder's bag: read what it flushed, write a complete bag.

A recorder killed with SIGKILL leaves a bag without summary and metadata.yaml, complete up to
its last flush (``dc_motor_bringup.recorder``). ``read_partial_bag`` reads the complete MCAP
chunks or the committed sqlite3 rows of such a bag; ``reindex`` writes them again as a complete
bag in its place (``python -m dc_motor_bringup.recorder reindex BAG``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import shutil
import sqlite3
import struct
from typing import Dict, Iterator, List, Tuple

from dc_motor_bringup.bag_topics import STORAGES, TYPESTORE
from rosbags.interfaces import Qos
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.metadata import parse_qos

__all__ = ['BagMessage', 'read_partial_bag', 'reindex']


@dataclass
class BagMessage:
    """One message read back from a partial bag."""

    topic: str
    timestamp: int
    data: bytes


@dataclass
class _PartialTopic:
    name: str
    msgtype: str
    qos: List[Qos] = field(default_factory=list)
    msgdef: str = ''


def _mcap_records(data: bytes, start: int) -> Iterator[Tuple[int, bytes]]:
    """(opcode, body) of the complete records from ``start`` on; stops at a truncation."""
    offset = start
    while offset + 9 <= len(data):
        opcode = data[offset]
        (length,) = struct.unpack_from('<Q', data, offset + 1)
        end = offset + 9 + length
        if end > len(data):
            return
        yield opcode, data[offset + 9:end]
        offset = end


def _mcap_string(body: bytes, offset: int) -> Tuple[str, int]:
    (length,) = struct.unpack_from('<I', body, offset)
    return body[offset + 4:offset + 4 + length].decode(), offset + 4 + length


_RawMessages = List[Tuple[int, int, bytes]]


def _read_partial_mcap(path: Path) -> Tuple[Dict[int, _PartialTopic], _RawMessages]:
    """Read the channels and (channel, log_time, data) of the complete chunks of an MCAP."""
    from backports import zstd  # rosbags' own dependency on Python 3.11

    data = path.read_bytes()
    if not data.startswith(b'\x89MCAP0\r\n'):
        raise ValueError(f'{path} is not an MCAP file')
    schemas: Dict[int, Tuple[str, str]] = {}
    channels: Dict[int, _PartialTopic] = {}
    messages: List[Tuple[int, int, bytes]] = []

    def handle(opcode: int, body: bytes) -> None:
        if opcode == 0x03:  # Schema: id, name, encoding, data
            (schema_id,) = struct.unpack_from('<H', body, 0)
            name, offset = _mcap_string(body, 2)
            _, offset = _mcap_string(body, offset)
            definition, _ = _mcap_string(body, offset)
            schemas[schema_id] = (name, definition)
        elif opcode == 0x04:  # Channel: id, schema id, topic, encoding, metadata
            channel_id, schema_id = struct.unpack_from('<HH', body, 0)
            topic, offset = _mcap_string(body, 4)
            _, offset = _mcap_string(body, offset)
            (metadata_length,) = struct.unpack_from('<I', body, offset)
            offset += 4
            end = offset + metadata_length
            qos: List[Qos] = []
            while offset < end:
                key, offset = _mcap_string(body, offset)
                value, offset = _mcap_string(body, offset)
                if key == 'offered_qos_profiles':
                    qos = parse_qos(value)
            msgtype, msgdef = schemas.get(schema_id, ('', ''))
            channels[channel_id] = _PartialTopic(topic, msgtype, qos, msgdef)
        elif opcode == 0x05:  # Message: channel, sequence, log time, publish time, data
            channel_id, _, log_time, _ = struct.unpack_from('<HIQQ', body, 0)
            messages.append((channel_id, log_time, body[22:]))

    for opcode, body in _mcap_records(data, 8):
        if opcode == 0x06:  # Chunk: start, end, size, crc, compression, records
            offset = 28
            compression, offset = _mcap_string(body, offset)
            (length,) = struct.unpack_from('<Q', body, offset)
            records = body[offset + 8:offset + 8 + length]
            if compression == 'zstd':
                records = zstd.decompress(records)
            elif compression:
                raise ValueError(f'unsupported MCAP chunk compression {compression!r}')
            for inner, inner_body in _mcap_records(records, 0):
                handle(inner, inner_body)
        elif opcode == 0x0F:  # DataEnd: the summary follows
            break
        else:
            handle(opcode, body)
    return channels, messages


def _read_partial_sqlite3(path: Path) -> Tuple[Dict[int, _PartialTopic], _RawMessages]:
    """Read the topics and (topic id, timestamp, data) committed to a rosbag2 sqlite3 file."""
    connection = sqlite3.connect(f'file:{path}?mode=ro', uri=True)
    try:
        topics = {
            row[0]: _PartialTopic(row[1], row[2], parse_qos(row[3] or ''))
            for row in connection.execute(
                'SELECT id, name, type, offered_qos_profiles FROM topics')}
        messages = [(row[0], row[1], bytes(row[2])) for row in connection.execute(
            'SELECT topic_id, timestamp, data FROM messages ORDER BY id')]
    finally:
        connection.close()
    return topics, messages


def read_partial_bag(bag: 'str | os.PathLike[str]') -> Tuple[str, List[Tuple[str, str,
                                                                             List[Qos]]],
                                                             List[BagMessage]]:
    """Read what a killed recorder left in ``bag`` (no summary, no metadata.yaml).

    Returns
    -------
    tuple
        The storage (``'mcap'`` or ``'sqlite3'``), the topics as (name, type, offered QoS)
        and the messages in the order they were written.

    Raises
    ------
    ValueError
        If the directory holds no MCAP or sqlite3 file.
    """
    path = Path(bag)
    files = sorted(path.glob('*.mcap')) + sorted(path.glob('*.db3'))
    if not files:
        raise ValueError(f'{path} holds no .mcap or .db3 file')
    file = files[0]
    storage = 'mcap' if file.suffix == '.mcap' else 'sqlite3'
    reader = _read_partial_mcap if storage == 'mcap' else _read_partial_sqlite3
    topics, raw = reader(file)
    described = [(topic.name, topic.msgtype, topic.qos) for _, topic in sorted(topics.items())]
    messages = [BagMessage(topics[channel].name, timestamp, data)
                for channel, timestamp, data in raw if channel in topics]
    return storage, described, messages


def reindex(bag: 'str | os.PathLike[str]') -> Dict[str, int]:
    """Rebuild a complete bag (index, summary, metadata.yaml) from a killed recorder's one.

    Parameters
    ----------
    bag : path
        Bag directory without metadata.yaml (a complete bag is left alone).

    Returns
    -------
    dict
        Messages recovered per topic.
    """
    path = Path(bag)
    if (path / 'metadata.yaml').exists():
        return {}
    storage, topics, messages = read_partial_bag(path)
    staging = path.with_name(path.name + '.reindex')
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir()
    target = staging / path.name
    counts: Dict[str, int] = {}
    with Writer(target, version=Writer.VERSION_LATEST,
                storage_plugin=STORAGES[storage]) as writer:
        writer.set_custom_data('dc_motor_sim.reindexed', 'true')
        connections = {}
        for name, msgtype, qos in topics:
            connections[name] = writer.add_connection(
                name, msgtype, typestore=TYPESTORE, offered_qos_profiles=qos)
            counts[name] = 0
        for message in messages:
            writer.write(connections[message.topic], message.timestamp, message.data)
            counts[message.topic] += 1
    partial = path.with_name(path.name + '.partial')
    os.replace(path, partial)
    os.replace(target, path)
    shutil.rmtree(partial)
    staging.rmdir()
    return counts
