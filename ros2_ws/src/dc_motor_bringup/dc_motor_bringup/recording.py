"""Recordings of a motor as arrays, validated, and their conversion to a rosbag2 bag.

A recording is a uniformly sampled sequence of (time, position, voltage). It is read from

- a MAT file (``scipy.io.loadmat``, MATLAB v5/v7) or a CSV file with a header row, whose
  variables or columns the caller names (``time``, ``position``, ``voltage``; for the EMPS
  benchmark ``t``, ``qm``, ``vir``), or
- a rosbag2 bag (MCAP or sqlite3) of this project's topics: ``encoder`` (JointState,
  ``position[0]``, and ``effort[0]`` the applied voltage) and ``applied_voltage`` (JointState,
  ``effort[0]``; the encoder's effort where the bag has none), read with the review's bag
  reader (``dc_motor_bringup.review.load_recording``).

and held as a :class:`Record`: integer stamps [ns], positions and voltages. Units are the
recording's own (rad for our bags, m for EMPS): nothing here assumes radians.

The voltage convention
----------------------
``Record.voltage[k]`` is the voltage held over the interval (t_{k-1}, t_k] that ends at the
sample's time t_k. It is what motor_sim publishes on ``applied_voltage`` with stamp t_k
(0 V for its first sample), and what the estimator pairs with the ``encoder`` sample of the
same stamp (``AlgebraicEstimator.update(t_k, position_k, voltage_k)``).

A MAT or CSV file of a real drive records at sample k the command the controller issued at
t_k, which the drive then holds until t_{k+1} (zero-order hold). With the default
``voltage_timing='command'`` the voltage over the interval that ends at t_k is therefore the
command recorded at sample k - 1: ``voltage[k] = command[k - 1]``. Nothing is known about the
interval before the first sample; ``voltage[0]`` is 0 V, as motor_sim's first sample (the
estimator never uses the voltage of the first sample of a record: it only starts its
integrals there). The last command, held after the last sample, is not used.
``voltage_timing='applied'`` takes the column as it is, for a file whose value at t_k is
already the voltage over the interval that ends at t_k (an export of ``applied_voltage``).
A bag's ``applied_voltage`` is always taken as it is.

Validation
----------
Every sample must be finite, time must increase strictly, and the sampling must be uniform:
each step within ``tolerance`` (relative, default 1e-3) of the median step, and each time
within ``tolerance`` steps of the uniform grid t_0 + k h (so that a record whose rate drifts
is refused too). A gap (missing samples), a repeated or reversed time, a NaN: a
:class:`RecordError` that names the sample. The stamps are the recording's times rounded to
the nanosecond (sim time: a recording may not start before t = 0); ``sample_time`` is the
mean step rounded to the nanosecond. The EMPS files pass: their times deviate from the 1 ms
grid by at most 3.2e-5 of a step (the rounding of the stored times).

The bag
-------
``write_bag`` (``python -m dc_motor_bringup.recording convert RECORDING OUT_BAG``) writes, for
each sample in order, ``applied_voltage``, ``/clock`` and ``encoder`` (with the voltage as its
effort), as motor_sim publishes them: the same message types, the joint name (``motor``), an
empty frame_id, the stamp t_k, bag time = the stamp (sim time). It uses the recorder's pieces
(``dc_motor_bringup.recorder``): its storages (MCAP by default, or sqlite3), its Jazzy
typestore for the RIHS01 type hashes, and its conversion of the offered QoS of motor_sim's
publishers (encoder and applied_voltage RELIABLE, VOLATILE, KEEP_LAST 100; /clock KEEP_LAST 1)
into the metadata. The CDR bytes come from rosbags' serializer, which reproduces what DDS
carries (and the recorder records) byte for byte; rclpy's ``serialize_message`` leaves
uninitialized padding and trailing bytes in this install. A bag the recorder makes of the
player's output is identical to the converted one, message for message (tested).
"""

from __future__ import annotations

import argparse
import csv
from dataclasses import dataclass, field, replace
import json
import math
import os
from pathlib import Path
import shutil
import sys
from typing import Any, Dict, Iterator, List, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import NDArray

__all__ = [
    'DEFAULT_TOLERANCE', 'VOLTAGE_TIMINGS', 'Record', 'RecordError', 'add_source_arguments',
    'check_uniform', 'load', 'load_bag', 'load_file', 'load_from_options', 'main',
    'write_bag']

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Largest relative deviation of a step from the median step, and of a time from the uniform
#: grid (in steps), that still counts as uniform sampling.
DEFAULT_TOLERANCE = 1e-3
#: Meanings of a file's voltage column (module docstring): ``command`` is held from t_k to
#: t_{k+1}; ``applied`` is the voltage over (t_{k-1}, t_k].
VOLTAGE_TIMINGS = ('command', 'applied')
_NS_PER_S = 1_000_000_000
_CSV_SUFFIXES = ('.csv', '.txt', '.tsv')
_CUSTOM_DATA_KEY = 'dc_motor_sim.recording'


class RecordError(ValueError):
    """A recording that cannot be used as it is (the message says which sample and why)."""


@dataclass(frozen=True, eq=False)
class Record:
    """A validated, uniformly sampled recording (see the module docstring).

    Attributes
    ----------
    stamps_ns : numpy.ndarray of int64
        Sample times t_k [ns], >= 0, strictly increasing, uniform within the tolerance.
    position : numpy.ndarray of float64
        Measured position at t_k, in the recording's unit (rad, m, ...).
    voltage : numpy.ndarray of float64
        Voltage held over the interval (t_{k-1}, t_k] that ends at t_k [V]; voltage[0] is
        what the source says (0 V for a file read with ``voltage_timing='command'``).
    sample_time : float
        Step h [s]: the mean step rounded to the nanosecond.
    source : str
        Where it was read from.
    info : dict
        How it was read (format, variable names, voltage timing, tolerance); JSON-ready.
    """

    stamps_ns: IntArray
    position: FloatArray
    voltage: FloatArray
    sample_time: float
    source: str = ''
    info: Dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        """Check that the arrays are one-dimensional and of the same length (>= 2)."""
        lengths = {len(self.stamps_ns), len(self.position), len(self.voltage)}
        if len(lengths) != 1 or len(self.stamps_ns) < 2:
            raise RecordError(f'a record needs >= 2 samples with a time, a position and a '
                              f'voltage each, got lengths {sorted(lengths)}')

    def __len__(self) -> int:
        return len(self.stamps_ns)

    @property
    def t(self) -> FloatArray:
        """Sample times [s] (stamp / 1e9, as the estimator node computes them)."""
        return np.array([int(stamp) / _NS_PER_S for stamp in self.stamps_ns])

    @property
    def duration(self) -> float:
        """Time from the first to the last sample [s]."""
        return int(self.stamps_ns[-1] - self.stamps_ns[0]) / _NS_PER_S

    def samples(self) -> Iterator[Tuple[float, float, float]]:
        """(t [s], position, voltage over the interval ending at t [V]) of each sample.

        Exactly what the estimator node passes to ``AlgebraicEstimator.update`` for the
        encoder and applied_voltage messages of a bag written by ``write_bag``.
        """
        for stamp, position, voltage in zip(self.stamps_ns.tolist(), self.position.tolist(),
                                            self.voltage.tolist()):
            yield stamp / _NS_PER_S, position, voltage

    def piece(self, start_s: Optional[float] = None,
              duration_s: Optional[float] = None) -> 'Record':
        """Return the samples with start <= t <= start + duration [s] (the record's clock).

        Raises
        ------
        RecordError
            If fewer than two samples remain.
        """
        t = self.stamps_ns / _NS_PER_S
        start = float(t[0]) if start_s is None else float(start_s)
        keep = t >= start - 0.5 * self.sample_time
        if duration_s is not None:
            keep &= t <= start + float(duration_s) + 0.5 * self.sample_time
        if int(np.count_nonzero(keep)) < 2:
            raise RecordError(f'{self.source}: fewer than two samples between t = {start:g} s '
                              f'and {duration_s} s later (record: {t[0]:g} to {t[-1]:g} s)')
        info = dict(self.info, start=start, duration=duration_s)
        return replace(self, stamps_ns=self.stamps_ns[keep], position=self.position[keep],
                       voltage=self.voltage[keep], info=info)

    def summary(self) -> Dict[str, Any]:
        """Return the samples, step, time span and ranges, JSON-ready."""
        return {
            'source': self.source, 'samples': len(self), 'sample_time': self.sample_time,
            'start': int(self.stamps_ns[0]) / _NS_PER_S,
            'end': int(self.stamps_ns[-1]) / _NS_PER_S, 'duration': self.duration,
            'position_range': [float(np.min(self.position)), float(np.max(self.position))],
            'voltage_range': [float(np.min(self.voltage)), float(np.max(self.voltage))],
            **{key: value for key, value in self.info.items() if key != 'source'}}


# Validation -----------------------------------------------------------------------------


def _first_non_finite(source: str, names: Sequence[str], arrays: Sequence[FloatArray],
                      t: FloatArray) -> None:
    for name, values in zip(names, arrays):
        bad = np.flatnonzero(~np.isfinite(values))
        if len(bad):
            k = int(bad[0])
            when = f' (t = {float(t[k])!r} s)' if math.isfinite(t[k]) else ''
            raise RecordError(f'{source}: sample {k}{when}: {name} = {float(values[k])!r} is not '
                              f'finite ({len(bad)} such sample(s)); a record must be finite')


def check_uniform(t: FloatArray, tolerance: float = DEFAULT_TOLERANCE,
                  source: str = 'record') -> float:
    """Check that the times ``t`` [s] increase uniformly; return the mean step [s].

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s], finite, at least two.
    tolerance : float
        Largest relative deviation of a step from the median step, and of a time from the
        grid t_0 + k h, in steps (dimensionless, in (0, 0.5)).
    source : str
        Named in the messages.

    Returns
    -------
    float
        The mean step (t[-1] - t[0]) / (n - 1) [s].

    Raises
    ------
    RecordError
        Naming the first sample whose time does not increase, whose step differs from the
        median step (a gap, a repeated sample, jitter), or that is off the grid.
    """
    if not 0.0 < tolerance < 0.5:
        raise ValueError(f'tolerance = {tolerance!r} is out of range: must be in (0, 0.5)')
    steps = np.diff(t)
    not_increasing = np.flatnonzero(steps <= 0.0)
    if len(not_increasing):
        k = int(not_increasing[0]) + 1
        raise RecordError(f'{source}: sample {k}: time {float(t[k])!r} s is not after the '
                          f"previous sample's {float(t[k - 1])!r} s; time must increase "
                          'strictly (sort the '
                          'record and drop repeated samples)')
    median = float(np.median(steps))
    off = np.flatnonzero(np.abs(steps - median) > tolerance * median)
    if len(off):
        k = int(off[0]) + 1
        step = float(steps[k - 1])
        ratio = step / median
        what = (f'about {round(ratio) - 1} sample(s) missing (a gap)'
                if ratio > 1.5 else 'non-uniform sampling')
        raise RecordError(
            f'{source}: sample {k} (t = {float(t[k])!r} s): the step from the previous sample is '
            f'{step!r} s, {ratio:.6g} times the median step {median!r} s: {what}. Only '
            f'uniformly sampled records are accepted (tolerance {tolerance:g} of a step); cut '
            'the record at the gap or resample it')
    mean = float(t[-1] - t[0]) / (len(t) - 1)
    grid = t[0] + mean * np.arange(len(t))
    drift = np.abs(t - grid)
    worst = int(np.argmax(drift))
    if drift[worst] > tolerance * mean:
        raise RecordError(
            f'{source}: sample {worst} (t = {float(t[worst])!r} s) is '
            f'{drift[worst] / mean:.3g} steps '
            f'off the uniform grid t_0 + k h (h = {mean!r} s): the sampling rate drifts; '
            f'tolerance {tolerance:g} of a step')
    return mean


def _validated(source: str, t: FloatArray, position: FloatArray, voltage: FloatArray,
               tolerance: float, info: Dict[str, Any],
               stamps_ns: Optional[IntArray] = None) -> Record:
    """Build a Record from times [s], positions and voltages after every check."""
    t = np.asarray(t, dtype=np.float64)
    if len(t) < 2:
        raise RecordError(f'{source}: {len(t)} sample(s); a record needs at least two')
    _first_non_finite(source, ('time', 'position', 'voltage'), (t, position, voltage), t)
    step = check_uniform(t, tolerance, source)
    if t[0] < 0.0:
        raise RecordError(f'{source}: starts at t = {float(t[0])!r} s; stamps in sim time '
                          'cannot be '
                          "negative (shift the record's time to start at t >= 0)")
    if stamps_ns is None:
        stamps_ns = np.array([round(float(value) * _NS_PER_S) for value in t], dtype=np.int64)
    sample_time = round(step * _NS_PER_S) / _NS_PER_S
    if sample_time <= 0.0:
        raise RecordError(f'{source}: the step {step!r} s is below a nanosecond')
    info = dict(info, tolerance=tolerance)
    return Record(stamps_ns=np.asarray(stamps_ns, dtype=np.int64),
                  position=np.asarray(position, dtype=np.float64),
                  voltage=np.asarray(voltage, dtype=np.float64), sample_time=sample_time,
                  source=source, info=info)


# Files ----------------------------------------------------------------------------------


def _mat_columns(path: Path, names: Sequence[str]) -> List[FloatArray]:
    import scipy.io

    try:
        available = [entry[0] for entry in scipy.io.whosmat(str(path))]
        data = scipy.io.loadmat(str(path), variable_names=list(names))
    except NotImplementedError as error:
        raise RecordError(f'{path}: {error} (MATLAB v7.3 / HDF5 files are not supported: save '
                          'with -v7)') from error
    except ValueError as error:
        raise RecordError(f'{path}: not a MAT file scipy can read ({error})') from error
    columns = []
    for name in names:
        if name not in data:
            raise RecordError(f'{path}: no variable {name!r} (variables: {available})')
        values = np.asarray(data[name])
        if values.ndim > 2 or (values.ndim == 2 and min(values.shape) != 1):
            raise RecordError(f'{path}: variable {name!r} has shape {values.shape}; a vector '
                              'is needed')
        try:
            columns.append(values.astype(np.float64).ravel())
        except (TypeError, ValueError) as error:
            raise RecordError(f'{path}: variable {name!r} is not numeric') from error
    return columns


def _csv_columns(path: Path, names: Sequence[str]) -> List[FloatArray]:
    with open(path, newline='') as stream:
        lines = [line for line in stream if line.strip() and not line.lstrip().startswith('#')]
    if not lines:
        raise RecordError(f'{path}: empty CSV file')
    try:
        dialect: Any = csv.Sniffer().sniff(lines[0], delimiters=',;\t ')
    except csv.Error:
        dialect = csv.excel
    rows = list(csv.reader(lines, dialect))
    header = [name.strip() for name in rows[0]]
    indices = []
    for name in names:
        if name not in header:
            raise RecordError(f'{path}: no column {name!r} in the header row (columns: '
                              f'{header})')
        indices.append(header.index(name))
    columns: List[List[float]] = [[] for _ in names]
    for row_number, row in enumerate(rows[1:], start=2):
        for column, index in zip(columns, indices):
            try:
                column.append(float(row[index]))
            except (IndexError, ValueError) as error:
                raise RecordError(f'{path}: data row {row_number - 1} (line {row_number} '
                                  f'without comments): column {header[index]!r}: '
                                  f'{error}') from error
    return [np.array(column, dtype=np.float64) for column in columns]


def load_file(path: 'str | os.PathLike[str]', time: str = 'time', position: str = 'position',
              voltage: str = 'voltage', voltage_timing: str = 'command',
              tolerance: float = DEFAULT_TOLERANCE) -> Record:
    """Read a MAT or CSV recording (see the module docstring for the conventions).

    Parameters
    ----------
    path : path
        ``.mat`` file, or a CSV file (``.csv``, ``.txt``, ``.tsv``) with a header row
        (delimiter ``,``, ``;``, tab or space; lines starting with ``#`` are skipped).
    time, position, voltage : str
        Names of the variables or columns: time [s], position (any unit), voltage [V].
    voltage_timing : str
        ``'command'`` (held from t_k to t_{k+1}: ``voltage[k] = column[k - 1]``,
        ``voltage[0] = 0``) or ``'applied'`` (over (t_{k-1}, t_k]: taken as it is).
    tolerance : float
        See :func:`check_uniform`.

    Raises
    ------
    RecordError
        A missing variable or column, unequal lengths, or a record that fails validation.
    OSError
        If the file cannot be read.
    """
    path = Path(path)
    if voltage_timing not in VOLTAGE_TIMINGS:
        raise ValueError(f'voltage_timing = {voltage_timing!r} is invalid: must be one of '
                         f'{VOLTAGE_TIMINGS}')
    names = (time, position, voltage)
    if path.suffix.lower() == '.mat':
        columns, kind = _mat_columns(path, names), 'mat'
    elif path.suffix.lower() in _CSV_SUFFIXES:
        columns, kind = _csv_columns(path, names), 'csv'
    else:
        raise RecordError(f'{path}: unknown kind of recording (a .mat or .csv file, or a '
                          'rosbag2 directory with a metadata.yaml)')
    lengths = {name: len(column) for name, column in zip(names, columns)}
    if len(set(lengths.values())) != 1:
        raise RecordError(f'{path}: the variables have different lengths {lengths}')
    t, positions, commands = columns
    _first_non_finite(str(path), names, columns, t)
    if voltage_timing == 'command':
        applied = np.concatenate(([0.0], commands[:-1]))
    else:
        applied = commands
    info = {'format': kind, 'time': time, 'position': position, 'voltage': voltage,
            'voltage_timing': voltage_timing}
    return _validated(str(path), t, positions, applied, tolerance, info)


def load_bag(bag: 'str | os.PathLike[str]', namespace: Optional[str] = None,
             tolerance: float = DEFAULT_TOLERANCE) -> Record:
    """Read the ``encoder`` and ``applied_voltage`` samples of a rosbag2 bag.

    Parameters
    ----------
    bag : path
        Bag directory (MCAP or sqlite3, with metadata.yaml).
    namespace : str, optional
        Namespace of the topics; by default the one the review finds (``load_recording``).
    tolerance : float
        See :func:`check_uniform`.

    Returns
    -------
    Record
        One sample per encoder stamp (a resent sample counts once), with the applied_voltage
        of the same stamp: the estimator node's pairing.

    Raises
    ------
    FileNotFoundError
        If there is no bag (or no metadata.yaml).
    RecordError
        If an encoder sample has no applied_voltage of the same stamp, or the samples fail
        validation.
    """
    from dc_motor_bringup.review import load_recording

    path = Path(bag)
    recording = load_recording(path, namespace)
    encoder = recording.encoder
    if not len(recording.applied_voltage):
        raise RecordError(f'{path}: no applied_voltage samples in namespace '
                          f'{recording.namespace!r}')
    voltage = recording.applied_voltage.at(encoder.t, 'voltage')
    missing = np.flatnonzero(np.isnan(voltage))
    if len(missing):
        k = int(missing[0])
        raise RecordError(f'{path}: encoder sample {k} (t = {float(encoder.t[k])!r} s) has no '
                          f'applied_voltage with the same stamp ({len(missing)} such '
                          'sample(s)); the estimator pairs them by stamp')
    stamps = np.array([round(float(value) * _NS_PER_S) for value in encoder.t],
                      dtype=np.int64)
    info = {'format': 'rosbag2', 'namespace': recording.namespace,
            'voltage_timing': 'applied'}
    return _validated(str(path), encoder.t, encoder.values['position'], voltage, tolerance,
                      info, stamps)


def load(path: 'str | os.PathLike[str]', time: str = 'time', position: str = 'position',
         voltage: str = 'voltage', voltage_timing: str = 'command',
         namespace: Optional[str] = None, tolerance: float = DEFAULT_TOLERANCE) -> Record:
    """Read a recording: a bag directory (:func:`load_bag`) or a file (:func:`load_file`)."""
    path = Path(path)
    if path.is_dir():
        return load_bag(path, namespace, tolerance)
    if not path.exists():
        raise FileNotFoundError(f'{path}: no such file or bag directory')
    return load_file(path, time, position, voltage, voltage_timing, tolerance)


# The bag --------------------------------------------------------------------------------


def _offered_qos(profile: Any, spec: Any) -> Any:
    """Return the QoS a publisher with ``profile`` offers, as the recorder writes it.

    Discovery reports what rmw resolved: infinite deadline, lifespan and lease, automatic
    liveliness, for a profile that leaves them at their defaults (motor_sim's do).
    """
    from dc_motor_bringup.recorder import bag_qos
    from rclpy.duration import Infinite
    from rclpy.qos import LivelinessPolicy, QoSProfile

    offered = QoSProfile(
        history=profile.history, depth=profile.depth, reliability=profile.reliability,
        durability=profile.durability, deadline=Infinite, lifespan=Infinite,
        liveliness=LivelinessPolicy.AUTOMATIC, liveliness_lease_duration=Infinite)
    return bag_qos(offered, spec)


def _topic_name(namespace: str, name: str) -> str:
    if name.startswith('/'):
        return name
    return f'{namespace.rstrip("/")}/{name}'


def write_bag(record: Record, bag: 'str | os.PathLike[str]', storage: str = 'mcap',
              namespace: str = '/', joint_name: str = 'motor',
              clock: bool = True) -> Dict[str, int]:
    """Write ``record`` as a bag of motor_sim's topics (see the module docstring).

    Parameters
    ----------
    record : Record
        The samples.
    bag : path
        Bag directory to create; must not exist.
    storage : str
        ``'mcap'`` or ``'sqlite3'``.
    namespace : str
        Absolute namespace of ``encoder`` and ``applied_voltage`` (``/clock`` is global).
    joint_name : str
        ``name[0]`` of the JointState messages.
    clock : bool
        Also write ``/clock`` (motor_sim's ``publish_clock``).

    Returns
    -------
    dict
        Messages written per topic.

    Raises
    ------
    ValueError
        For an unknown storage, a relative namespace, or an existing ``bag``.
    """
    from dc_motor_sim.node import CLOCK_QOS, SAMPLE_QOS
    from dc_motor_bringup.recorder import GRAPH_TOPICS, STORAGES, TYPESTORE
    from rosbags.rosbag2 import Writer

    if storage not in STORAGES:
        raise ValueError(f'storage = {storage!r} is invalid: must be one of {sorted(STORAGES)}')
    if not namespace.startswith('/'):
        raise ValueError(f'namespace = {namespace!r} is invalid: must be absolute (start '
                         'with /)')
    path = Path(bag)
    if path.exists():
        raise ValueError(f'bag {path} exists already')
    specs = {spec.name: spec for spec in GRAPH_TOPICS}
    topics = [('applied_voltage', SAMPLE_QOS), ('encoder', SAMPLE_QOS)]
    if clock:
        topics.insert(1, ('/clock', CLOCK_QOS))
    counts = {_topic_name(namespace, name): 0 for name, _ in topics}
    description = dict(record.summary(), joint_name=joint_name, namespace=namespace)
    with Writer(path, version=Writer.VERSION_LATEST, storage_plugin=STORAGES[storage]) as writer:
        writer.set_custom_data(_CUSTOM_DATA_KEY, json.dumps(description, default=str))
        connections = {
            name: writer.add_connection(
                _topic_name(namespace, name), specs[name].msgtype, typestore=TYPESTORE,
                serialization_format='cdr',
                offered_qos_profiles=[_offered_qos(profile, specs[name])])
            for name, profile in topics}
        types = TYPESTORE.types
        joint_state, header, time_msg = (types['sensor_msgs/msg/JointState'],
                                         types['std_msgs/msg/Header'],
                                         types['builtin_interfaces/msg/Time'])
        clock_msg = types['rosgraph_msgs/msg/Clock']
        empty = np.zeros(0)
        for stamp_ns, position, voltage in zip(record.stamps_ns.tolist(),
                                               record.position.tolist(),
                                               record.voltage.tolist()):
            stamp = time_msg(sec=stamp_ns // _NS_PER_S, nanosec=stamp_ns % _NS_PER_S)
            messages = [
                ('applied_voltage', joint_state(
                    header=header(stamp=stamp, frame_id=''), name=[joint_name],
                    position=empty, velocity=empty, effort=np.array([voltage]))),
                ('encoder', joint_state(
                    header=header(stamp=stamp, frame_id=''), name=[joint_name],
                    position=np.array([position]), velocity=empty,
                    effort=np.array([voltage])))]
            if clock:
                messages.insert(1, ('/clock', clock_msg(clock=stamp)))
            for name, message in messages:
                data = TYPESTORE.serialize_cdr(message, specs[name].msgtype)
                writer.write(connections[name], stamp_ns, bytes(data))
                counts[_topic_name(namespace, name)] += 1
    return counts


# Command line ---------------------------------------------------------------------------


def add_source_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments that say how to read a recording (shared by player and identify)."""
    parser.add_argument('recording', type=Path,
                        help='a .mat or .csv file, or a rosbag2 bag directory')
    parser.add_argument('--time', default='time', help='time variable or column [s] '
                        '(default: %(default)s; EMPS: t)')
    parser.add_argument('--position', default='position', help='position variable or column '
                        '(any unit; default: %(default)s; EMPS: qm)')
    parser.add_argument('--voltage', default='voltage', help='voltage variable or column [V] '
                        '(default: %(default)s; EMPS: vir)')
    parser.add_argument('--voltage-timing', choices=VOLTAGE_TIMINGS, default='command',
                        help='for a file: "command" (default) if the value at t_k is held '
                        'until t_{k+1} (a controller output: the voltage over the interval '
                        'ending at t_k is the previous one), "applied" if it is already the '
                        'voltage over the interval ending at t_k')
    parser.add_argument('--namespace', default=None,
                        help='for a bag: namespace of its encoder and applied_voltage topics')
    parser.add_argument('--start', type=float, default=None,
                        help='use the samples from this time on [s]')
    parser.add_argument('--duration', type=float, default=None,
                        help='use this long a piece of the record [s]')
    parser.add_argument('--tolerance', type=float, default=DEFAULT_TOLERANCE,
                        help='largest deviation from uniform sampling, as a fraction of a '
                        'step (default: %(default)g)')


def load_from_options(options: argparse.Namespace) -> Record:
    """Load the recording that the arguments of :func:`add_source_arguments` describe.

    Raises
    ------
    RecordError, FileNotFoundError, OSError, ValueError
        With a message that names the problem.
    """
    record = load(options.recording, options.time, options.position, options.voltage,
                  options.voltage_timing, options.namespace, options.tolerance)
    if options.start is not None or options.duration is not None:
        record = record.piece(options.start, options.duration)
    return record


def _remove_bag(path: Path) -> None:
    """Remove an existing bag directory (and nothing that does not look like one)."""
    if not path.exists():
        return
    looks_like_bag = path.is_dir() and (
        (path / 'metadata.yaml').exists() or any(path.glob('*.mcap'))
        or any(path.glob('*.db3')))
    if not looks_like_bag:
        raise ValueError(f'{path} exists and is not a bag: not removed')
    shutil.rmtree(path)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m dc_motor_bringup.recording {convert,info} ...``; returns the exit code.

    Exit codes: 0 done, 1 the recording cannot be used or the bag cannot be written, 2 bad
    arguments (argparse).
    """
    parser = argparse.ArgumentParser(
        prog='python -m dc_motor_bringup.recording',
        description='Read a motor recording (MAT, CSV or rosbag2), validate it, and convert it '
        'to a rosbag2 bag of the encoder and applied_voltage topics.')
    commands = parser.add_subparsers(dest='command', required=True)
    convert = commands.add_parser('convert', help='write the recording as a bag (MCAP by '
                                  'default) of encoder, applied_voltage and /clock')
    add_source_arguments(convert)
    convert.add_argument('out_bag', type=Path, help='bag directory to create')
    convert.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    convert.add_argument('--out-namespace', default='/',
                         help='namespace of the topics in the bag (default: %(default)s)')
    convert.add_argument('--joint-name', default='motor',
                         help='JointState name[0] (default: %(default)s)')
    convert.add_argument('--no-clock', action='store_true', help='do not write /clock')
    convert.add_argument('--force', action='store_true', help='replace an existing bag')
    info = commands.add_parser('info', help='print what the recording holds, as JSON')
    add_source_arguments(info)
    options = parser.parse_args(argv)
    try:
        record = load_from_options(options)
        if options.command == 'info':
            json.dump(record.summary(), sys.stdout, indent=1, default=str)
            sys.stdout.write('\n')
            return 0
        if options.force:
            _remove_bag(options.out_bag)
        counts = write_bag(record, options.out_bag, options.storage, options.out_namespace,
                           options.joint_name, clock=not options.no_clock)
    except (OSError, ValueError) as error:
        print(f'recording: {error}', file=sys.stderr)
        return 1
    print(f'{options.out_bag}: {len(record)} samples, step {record.sample_time:g} s, '
          f't = {record.stamps_ns[0] / _NS_PER_S:g} to {record.stamps_ns[-1] / _NS_PER_S:g} s; '
          + ', '.join(f'{topic} {count}' for topic, count in counts.items()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
