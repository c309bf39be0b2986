"""Recordings of a motor read from a bag or a file, and their conversion to a rosbag2 bag.

A recording (a :class:`~dc_motor_bringup.record.Record`, validated as
``dc_motor_bringup.record`` says, with its voltage convention) is read from

- a MAT file (``scipy.io.loadmat``, MATLAB v5/v7) or a CSV file with a header row, whose
  variables or columns the caller names (``time``, ``position``, ``voltage``; for the EMPS
  benchmark ``t``, ``qm``, ``vir``), or
- a rosbag2 bag (MCAP or sqlite3) of this project's topics: ``encoder`` (JointState,
  ``position[0]``, and ``effort[0]`` the applied voltage) and ``applied_voltage`` (JointState,
  ``effort[0]``; the encoder's effort where the bag has none), read with the review's bag
  reader (``dc_motor_bringup.bag_reader.load_recording``).

The MAT and CSV readers are in ``dc_motor_bringup.recording_files``.

The bag
-------
``write_bag`` (``python -m dc_motor_bringup.recording convert RECORDING OUT_BAG``) writes, for
each sample in order, ``applied_voltage``, ``/clock`` and ``encoder`` (with the voltage as its
effort), as motor_sim publishes them: the same message types, the joint name (``motor``), an
empty frame_id, the stamp t_k, bag time = the stamp (sim time). It uses the recorder's pieces
(``dc_motor_bringup.bag_topics``): its storages (MCAP by default, or sqlite3), its Jazzy
typestore for the RIHS01 type hashes, and its conversion of the offered QoS of motor_sim's
publishers (encoder and applied_voltage RELIABLE, VOLATILE, KEEP_LAST 100; /clock KEEP_LAST 1)
into the metadata. The CDR bytes come from rosbags' serializer, which reproduces what DDS
carries (and the recorder records) byte for byte; rclpy's ``serialize_message`` leaves
uninitialized padding and trailing bytes in this install. A bag the recorder makes of the
player's output is identical to the converted one, message for message (tested).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import shutil
import sys
from typing import Any, Dict, Optional, Sequence

from dc_motor_bringup.record import (
    DEFAULT_TOLERANCE, Record, RecordError, validated_record, VOLTAGE_TIMINGS)
from dc_motor_bringup.recording_files import load_file
import numpy as np

__all__ = ['add_source_arguments', 'load', 'load_bag', 'load_from_options', 'main', 'write_bag']

_NS_PER_S = 1_000_000_000
_CUSTOM_DATA_KEY = 'dc_motor_sim.recording'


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
    from dc_motor_bringup.bag_reader import load_recording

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
    return validated_record(str(path), encoder.t, encoder.values['position'], voltage,
                            tolerance, info, stamps)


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
    from dc_motor_bringup.bag_topics import bag_qos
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
    from dc_motor_bringup.bag_topics import GRAPH_TOPICS, STORAGES, TYPESTORE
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
