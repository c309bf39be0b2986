"""The graph's topics read back from a rosbag2 bag, sample by sample, for review.

``load_recording`` reads a bag (``rosbags`` AnyReader, MCAP or sqlite3) of the graph into a
``Recording``: one ``Series`` per sample topic, the latest ``ground_truth/parameters``, the
controller's events, the message counts and the bring-up's run info. Samples are keyed by
their header stamp; a stamp seen twice (a lock-step resend) counts once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import NDArray

__all__ = ['FloatArray', 'Recording', 'Series', 'empty_series', 'load_recording',
           'series_from_rows']

FloatArray = NDArray[np.float64]

_NS_PER_S = 1_000_000_000
_RUN_INFO_KEY = 'dc_motor_sim.run'


@dataclass
class Series:
    """Samples of one topic keyed by stamp: times [s] and named value arrays."""

    t: FloatArray
    values: Dict[str, FloatArray]

    def __len__(self) -> int:
        return len(self.t)

    def at(self, t: FloatArray, name: str) -> FloatArray:
        """Values of ``name`` at the times ``t`` (exact stamps; NaN where missing)."""
        index = {round(time * _NS_PER_S): i for i, time in enumerate(self.t)}
        column = self.values[name]
        return np.array([column[index[round(time * _NS_PER_S)]]
                         if round(time * _NS_PER_S) in index else math.nan for time in t])


def empty_series() -> Series:
    """Return a Series without samples (a topic absent from the bag)."""
    return Series(np.zeros(0), {})


@dataclass
class Recording:
    """What review reads from a bag.

    Attributes
    ----------
    encoder, applied_voltage, ground_truth, estimate, command, state : Series
        ``position`` [rad], ``voltage`` [V], ``position`` / ``velocity`` [rad, rad/s], the
        estimator's channels, ``voltage`` [V], the controller's channels. Empty if absent.
    parameters : dict
        The latest ground_truth/parameters (A, B, mu, voltage_limit); empty if absent.
    events : list of (float, str)
        controller/events: (bag time [s], text).
    counts : dict
        Messages per topic in the bag (resends included); only the topics with at least
        one message.
    run_info : dict
        The bring-up's description of the run (empty for another bag).
    """

    encoder: Series = field(default_factory=empty_series)
    applied_voltage: Series = field(default_factory=empty_series)
    ground_truth: Series = field(default_factory=empty_series)
    estimate: Series = field(default_factory=empty_series)
    command: Series = field(default_factory=empty_series)
    state: Series = field(default_factory=empty_series)
    parameters: Dict[str, float] = field(default_factory=dict)
    events: List[Tuple[float, str]] = field(default_factory=list)
    counts: Dict[str, int] = field(default_factory=dict)
    run_info: Dict[str, Any] = field(default_factory=dict)
    namespace: str = '/'


def _stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * _NS_PER_S + int(msg.header.stamp.nanosec)


def series_from_rows(rows: Dict[int, Dict[str, float]]) -> Series:
    """Build a Series from rows keyed by stamp [ns] (NaN where a row lacks a name)."""
    stamps = sorted(rows)
    names = sorted({name for row in rows.values() for name in row})
    return Series(np.array([stamp / _NS_PER_S for stamp in stamps]),
                  {name: np.array([rows[stamp].get(name, math.nan) for stamp in stamps])
                   for name in names})


def _first(values: Sequence[float]) -> float:
    return float(values[0]) if len(values) else math.nan


def load_recording(bag: Path, namespace: Optional[str] = None) -> Recording:
    """Read the graph's topics from ``bag``.

    Parameters
    ----------
    bag : Path
        rosbag2 directory (with metadata.yaml).
    namespace : str, optional
        Namespace of the graph; by default the bag's run info, else the namespace of the
        first ``.../encoder`` topic.

    Raises
    ------
    FileNotFoundError
        If there is no bag (or no metadata.yaml: a killed recorder's bag must be reindexed).
    ValueError
        If the bag has no encoder topic.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    import yaml

    if not (bag / 'metadata.yaml').is_file():
        raise FileNotFoundError(
            f'{bag} has no metadata.yaml; if its recorder was killed, recover it first with '
            f'python -m dc_motor_bringup.recorder reindex {bag}')
    recording = Recording()
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text()) or {}
    custom = metadata.get('rosbag2_bagfile_information', {}).get('custom_data') or {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        if _RUN_INFO_KEY in custom:
            recording.run_info = json.loads(custom[_RUN_INFO_KEY])
        topics = {connection.topic for connection in reader.connections}
        if namespace is None:
            namespace = recording.run_info.get('namespace')
        if namespace is None:
            encoders = sorted(topic for topic in topics if topic.rsplit('/', 1)[-1] == 'encoder')
            if not encoders:
                raise ValueError(f'{bag} has no encoder topic (topics: {sorted(topics)})')
            namespace = encoders[0].rsplit('/', 1)[0] or '/'
        recording.namespace = namespace
        prefix = namespace.rstrip('/')
        wanted = {f'{prefix}/{name}': name for name in (
            'encoder', 'applied_voltage', 'ground_truth', 'ground_truth/parameters',
            'estimator/estimate', 'voltage_command', 'controller/state', 'controller/events')}
        rows: Dict[str, Dict[int, Dict[str, float]]] = {name: {} for name in wanted.values()}
        for connection in reader.connections:
            # A topic the recorder subscribed to but that carried nothing (often
            # /parameter_events) has a connection with no message: it is not in the bag.
            if connection.msgcount > 0:
                recording.counts[connection.topic] = (
                    recording.counts.get(connection.topic, 0) + connection.msgcount)
        selected = [c for c in reader.connections if c.topic in wanted]
        for connection, timestamp, raw in reader.messages(connections=selected):
            name = wanted[connection.topic]
            msg: Any = reader.deserialize(raw, connection.msgtype)
            if name == 'controller/events':
                recording.events.append((timestamp / _NS_PER_S, str(msg.data)))
                continue
            stamp = _stamp_ns(msg)
            table = rows[name]
            if name == 'ground_truth/parameters':
                recording.parameters = {
                    str(key): float(value) for key, value in zip(msg.name, msg.position)}
                continue
            if stamp in table:
                continue  # a lock-step resend
            if name in ('estimator/estimate', 'controller/state'):
                table[stamp] = {str(key): float(value)
                                for key, value in zip(msg.name, msg.position)}
            elif name == 'encoder':
                table[stamp] = {'position': _first(msg.position)}
                if len(msg.effort):
                    # The one sample message of the driver contract carries the applied
                    # voltage: a bag without applied_voltage has it here.
                    rows['applied_voltage'].setdefault(stamp, {'voltage': _first(msg.effort)})
            elif name == 'ground_truth':
                table[stamp] = {'position': _first(msg.position),
                                'velocity': _first(msg.velocity)}
            else:  # applied_voltage, voltage_command
                table[stamp] = {'voltage': _first(msg.effort)}
    recording.encoder = series_from_rows(rows['encoder'])
    recording.applied_voltage = series_from_rows(rows['applied_voltage'])
    recording.ground_truth = series_from_rows(rows['ground_truth'])
    recording.estimate = series_from_rows(rows['estimator/estimate'])
    recording.command = series_from_rows(rows['voltage_command'])
    recording.state = series_from_rows(rows['controller/state'])
    if not len(recording.encoder):
        raise ValueError(f'{bag} has no encoder samples')
    return recording
