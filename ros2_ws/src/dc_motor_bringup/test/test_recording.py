"""Recordings: loading and validation, the bag converter, the player, offline identification.

- Files (CSV, MAT) and their voltage convention: a command recorded at t_k is held until
  t_{k+1}, so the voltage over the interval that ends at t_k is the previous command; bad
  records are refused naming the sample.
- The converter: a CSV / MAT made from a simulated record becomes a bag whose every message
  is the sample it came from, read back with the rosbags reader, with motor_sim's types, QoS
  and type hashes.
- The player in a real rclpy graph (player, estimator node and the project's recorder on one
  SingleThreadedExecutor): every sample delivered once, in order, byte for byte as the
  converter wrote it, and every estimate of the node equal to the pure core's offline run;
  the node's final estimate equal to what the offline command reports. The executable: end,
  SIGINT and bad arguments.
- The offline command on noise-free simulated data recovers A, B, mu to rounding.
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
import signal
import subprocess
from typing import Any, Callable, Dict, List, Sequence, Tuple
import uuid

from algebraic_estimator import AlgebraicEstimator
from algebraic_estimator.estimate_channels import estimate_values
from algebraic_estimator.node import EstimatorNode
from ament_index_python.packages import get_package_prefix
from dc_motor_bringup import identify, recording
from dc_motor_bringup.bag_topics import TopicSpec, TYPESTORE
from dc_motor_bringup.open_loop import paper_voltage
from dc_motor_bringup.player import PlayerNode, PlayerSettings
from dc_motor_bringup.record import Record, RecordError
from dc_motor_bringup.recorder import Recorder
from dc_motor_sim import DCMotor, MotorParameters
from dc_motor_sim.node import SAMPLE_QOS
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState

# The EMPS estimation record, kept in the repository (data/emps).
EMPS = Path(__file__).resolve().parents[4] / 'data' / 'emps' / 'DATA_EMPS.mat'
PAPER = MotorParameters(A=61.13, B=15.15, mu=34.74)
JOINT_STATE = 'sensor_msgs/msg/JointState'
NS_PER_S = 1_000_000_000


def simulate(duration_s: float, params: MotorParameters = PAPER, sample_time: float = 1e-3
             ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Open-loop record of the exact motor under 5 + 2 sin(20 t) V, noise-free.

    Returns (t [s], position at t_k [rad], command issued at t_k and held until t_{k+1} [V]).
    """
    motor = DCMotor(params)
    n = int(round(duration_s / sample_time)) + 1
    t = np.arange(n) * sample_time
    position = np.empty(n)
    command = np.array([paper_voltage(float(value)) for value in t])
    for k in range(n):
        position[k] = motor.position
        motor.step(float(command[k]), sample_time)
    return t, position, command


def write_csv(path: Path, columns: Dict[str, np.ndarray]) -> Path:
    with open(path, 'w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(list(columns))
        for row in zip(*columns.values()):
            writer.writerow([repr(float(value)) for value in row])
    return path


def read_bag(bag: Path) -> Tuple[Dict[str, Any], List[Tuple[str, int, bytes]]]:
    """Read the connections by topic and (topic, bag time, raw) of every message, in order."""
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        connections = {connection.topic: connection for connection in reader.connections}
        messages = [(connection.topic, timestamp, bytes(raw))
                    for connection, timestamp, raw in reader.messages()]
    return connections, messages


def deserialize(raw: bytes, msgtype: str) -> Any:
    return TYPESTORE.deserialize_cdr(raw, msgtype)


def stamp_of(msg: Any) -> int:
    stamp = msg.header.stamp if hasattr(msg, 'header') else msg.clock
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


# Files and validation -------------------------------------------------------------------


def test_csv_and_mat_give_the_same_record_with_the_command_shifted(tmp_path: Path) -> None:
    import scipy.io

    t, position, command = simulate(0.05)
    csv_path = write_csv(tmp_path / 'run.csv', {'time': t, 'qm': position, 'vir': command})
    mat_path = tmp_path / 'run.mat'
    scipy.io.savemat(mat_path, {'t': t[:, None], 'qm': position[:, None],
                                'vir': command[:, None]})
    from_csv = recording.load(csv_path, 'time', 'qm', 'vir')
    from_mat = recording.load(mat_path, 't', 'qm', 'vir')
    for record in (from_csv, from_mat):
        assert record.sample_time == 1e-3
        np.testing.assert_array_equal(record.stamps_ns, np.arange(len(t)) * 1_000_000)
        np.testing.assert_array_equal(record.position, position)
        # The voltage over (t_{k-1}, t_k] is the command issued at t_{k-1}; none before t_0.
        np.testing.assert_array_equal(record.voltage[1:], command[:-1])
        assert record.voltage[0] == 0.0
    applied = recording.load(csv_path, 'time', 'qm', 'vir', voltage_timing='applied')
    np.testing.assert_array_equal(applied.voltage, command)
    piece = from_csv.piece(0.01, 0.02)
    assert len(piece) == 21 and piece.stamps_ns[0] == 10_000_000
    np.testing.assert_array_equal(piece.voltage, from_csv.voltage[10:31])


def _bad_times(t: np.ndarray) -> Dict[str, np.ndarray]:
    gap = np.concatenate((t[:20], t[23:]))
    reversed_time = t.copy()
    reversed_time[15] = reversed_time[14]
    jitter = t.copy()
    jitter[30] += 0.1e-3
    # Every step within 0.08 % of the median, but 2 % of a step off the grid mid-way.
    steps = 1e-3 * np.where(np.arange(len(t) - 1) < len(t) // 2, 0.9996, 1.0004)
    drift = np.concatenate(([0.0], np.cumsum(steps)))
    return {'gap': gap, 'repeated': reversed_time, 'jitter': jitter, 'drift': drift}


@pytest.mark.parametrize(('case', 'message'), [
    pytest.param('gap', r'sample 20 .*4 times the median step.*about 3 sample\(s\) missing',
                 id='gap'),
    pytest.param('repeated', r'sample 15: time .* is not after', id='repeated'),
    pytest.param('jitter', r'sample 30 .*non-uniform sampling', id='jitter'),
    pytest.param('drift', r'off the uniform grid', id='drift'),
    pytest.param('nan', r'sample 7 \(t = 0\.007 s\): qm = nan is not finite', id='nan'),
    pytest.param('negative', r'starts at t = -1\.0 s', id='negative'),
    pytest.param('column', r"no column 'vir'", id='column'),
])
def test_bad_records_are_refused_naming_the_sample(tmp_path: Path, case: str,
                                                   message: str) -> None:
    t, position, command = simulate(0.1)
    columns = {'time': t, 'qm': position, 'vir': command}
    if case in ('gap', 'repeated', 'jitter', 'drift'):
        times = _bad_times(t)[case]
        columns = {'time': times, 'qm': position[:len(times)], 'vir': command[:len(times)]}
    elif case == 'nan':
        columns['qm'] = position.copy()
        columns['qm'][7] = math.nan
    elif case == 'negative':
        columns['time'] = t - 1.0
    elif case == 'column':
        columns = {'time': t, 'qm': position, 'volts': command}
    path = write_csv(tmp_path / 'bad.csv', columns)
    with pytest.raises(RecordError, match=message):
        recording.load(path, 'time', 'qm', 'vir')


# The converter --------------------------------------------------------------------------


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_converter_round_trip_every_sample_equal(tmp_path: Path, storage: str) -> None:
    t, position, command = simulate(0.2)
    csv_path = write_csv(tmp_path / 'run.csv', {'t': t, 'qm': position, 'vir': command})
    bag = tmp_path / 'bag'
    code = recording.main(['convert', str(csv_path), str(bag), '--time', 't', '--position',
                           'qm', '--voltage', 'vir', '--storage', storage])
    assert code == 0
    connections, messages = read_bag(bag)
    assert set(connections) == {'/encoder', '/applied_voltage', '/clock'}
    for topic, msgtype, depth in (('/encoder', JOINT_STATE, SAMPLE_QOS.depth),
                                  ('/applied_voltage', JOINT_STATE, SAMPLE_QOS.depth),
                                  ('/clock', 'rosgraph_msgs/msg/Clock', 1)):
        connection = connections[topic]
        assert connection.msgtype == msgtype
        assert connection.msgcount == len(t)
        assert connection.digest == TYPESTORE.hash_rihs01(msgtype)
        (qos,) = connection.ext.offered_qos_profiles
        assert (qos.reliability.name, qos.durability.name, qos.history.name, qos.depth) == (
            'RELIABLE', 'VOLATILE', 'KEEP_LAST', depth)
        assert qos.liveliness.name == 'AUTOMATIC'
    # Per sample, motor_sim's order: applied_voltage, /clock, encoder, at bag time = stamp.
    assert len(messages) == 3 * len(t)
    for k in range(len(t)):
        triple = messages[3 * k:3 * k + 3]
        assert [topic for topic, _, _ in triple] == ['/applied_voltage', '/clock', '/encoder']
        applied, clock, encoder = (deserialize(raw, connections[topic].msgtype)
                                   for topic, _, raw in triple)
        stamp = k * 1_000_000
        assert [timestamp for _, timestamp, _ in triple] == [stamp] * 3
        assert stamp_of(applied) == stamp_of(clock) == stamp_of(encoder) == stamp
        assert list(encoder.name) == list(applied.name) == ['motor']
        assert encoder.header.frame_id == applied.header.frame_id == ''
        assert list(encoder.position) == [position[k]]
        assert len(applied.position) == 0
        # The encoder message carries the voltage as its effort, as motor_sim's does.
        assert list(applied.effort) == list(encoder.effort) == [command[k - 1] if k else 0.0]
    # The bag reads back as the same record.
    again = recording.load(bag)
    original = recording.load(csv_path, 't', 'qm', 'vir')
    for name in ('stamps_ns', 'position', 'voltage'):
        np.testing.assert_array_equal(getattr(again, name), getattr(original, name))
    assert again.sample_time == original.sample_time


def test_a_bag_of_the_one_sample_message_reads_the_voltage_from_the_encoder(
        tmp_path: Path) -> None:
    # A driver that publishes only the one sample message (encoder with position and effort):
    # the bag has no applied_voltage, and reads back as the same record.
    t, position, command = simulate(0.05)
    csv_path = write_csv(tmp_path / 'run.csv', {'t': t, 'qm': position, 'vir': command})
    both = tmp_path / 'both'
    assert recording.main(['convert', str(csv_path), str(both), '--time', 't', '--position',
                           'qm', '--voltage', 'vir']) == 0
    encoder_only = tmp_path / 'encoder_only'
    with AnyReader([both], default_typestore=TYPESTORE) as reader, Writer(
            encoder_only, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        keep = [c for c in reader.connections if c.topic == '/encoder']
        out = writer.add_connection('/encoder', JOINT_STATE, typestore=TYPESTORE)
        for _, timestamp, raw in reader.messages(connections=keep):
            writer.write(out, timestamp, raw)
    again = recording.load(encoder_only)
    original = recording.load(csv_path, 't', 'qm', 'vir')
    for name in ('stamps_ns', 'position', 'voltage'):
        np.testing.assert_array_equal(getattr(again, name), getattr(original, name))


# The player -----------------------------------------------------------------------------


def _player_records(tmp_path: Path) -> Dict[str, Callable[[], Record]]:
    def simulated() -> Record:
        t, position, command = simulate(0.5)
        return recording.load(write_csv(tmp_path / 'sim.csv',
                                        {'t': t, 'qm': position, 'vir': command}),
                              't', 'qm', 'vir')

    def emps() -> Record:
        return recording.load(EMPS, 't', 'qm', 'vir').piece(0.0, 2.0)

    return {'simulated': simulated, 'emps_first_2s': emps}


@pytest.mark.parametrize('case', ['simulated', 'emps_first_2s'])
def test_player_lockstep_feeds_the_estimator_node_exactly_the_offline_run(
        ros_context, add_node, spin_until, wait_until, tmp_path: Path, case: str) -> None:
    record = _player_records(tmp_path)[case]()
    bag = tmp_path / 'in_bag'
    recording.write_bag(record, bag)
    played = recording.load(bag)  # the player reads the converted bag, as ros2 run would
    namespace = '/' + f'play_{uuid.uuid4().hex[:8]}'
    settings, _, _ = identify.estimator_settings([], played.sample_time)

    estimator = add_node(EstimatorNode(
        context=ros_context, namespace=namespace,
        parameter_overrides=[Parameter('sample_time', value=played.sample_time)]))
    recorder = add_node(Recorder(
        tmp_path / 'out_bag', topics=(
            TopicSpec('applied_voltage', JOINT_STATE),
            TopicSpec('/clock', 'rosgraph_msgs/msg/Clock', depth=1),
            TopicSpec('encoder', JOINT_STATE), TopicSpec('estimator/estimate', JOINT_STATE)),
        gate_topics=('applied_voltage', '/clock', 'estimator/estimate'),
        last_topics=('encoder',), discover=False, context=ros_context, namespace=namespace))
    # Resends only if the machine stalls for 30 s; then the counts below would say so.
    player = add_node(PlayerNode(
        played, PlayerSettings(wait_for_subscribers=2, resend_period=30.0,
                               answer_timeout=60.0),
        context=ros_context, namespace=namespace))
    spin_until(player.done, 'the end of the playback', timeout_sec=120.0)
    assert player.done.result() == 0, player.failure
    n = len(played)
    # The recorder's copies of the last messages may still be on their way.
    wait_until(lambda: set(recorder.counts().values()) == {n} and len(recorder.counts()) == 4,
               'the recorder to have every message')
    recorder.close()

    assert (player.published, player.answered, player.resends) == (n, n, 0)
    counters = estimator.counters
    assert counters['samples'] == n
    assert counters['unpaired'] == counters['duplicate_halves'] == 0
    connections, messages = read_bag(tmp_path / 'out_bag')
    converted, written = read_bag(bag)
    # The converter's metadata is what the recorder writes for the player's publishers.
    for topic, connection in converted.items():
        recorded = connections[topic if topic == '/clock' else namespace + topic]
        assert (connection.msgtype, connection.digest) == (recorded.msgtype, recorded.digest)
        assert connection.ext.offered_qos_profiles == recorded.ext.offered_qos_profiles
    played_messages = [(topic.replace(namespace, ''), timestamp, raw)
                       for topic, timestamp, raw in messages if topic != f'{namespace}/'
                       'estimator/estimate']
    # Every sample delivered once, in order, byte for byte what the converter wrote.
    assert played_messages == written

    # Every estimate of the node is the pure core's on the same samples, bit for bit.
    estimator_core = AlgebraicEstimator(settings)
    offline = [estimate_values(estimator_core.update(*sample)) for sample in played.samples()]
    estimates = [deserialize(raw, JOINT_STATE) for topic, _, raw in messages
                 if topic == f'{namespace}/estimator/estimate']
    assert len(estimates) == n
    assert [stamp_of(msg) for msg in estimates] == played.stamps_ns.tolist()
    assert [tuple(msg.position) for msg in estimates] == offline

    # ... and its final estimate is what the offline command reports.
    result = identify.identify(played, settings, tmp_path / 'identify', horizons=(0.5,),
                               figures=False)
    final = dict(zip(player.last_estimate.name, player.last_estimate.position))
    for name in ('A', 'B', 'mu', 'c'):
        if name in final:
            assert final[name] == result['final'][name], name
    assert result['counters'] == estimator.estimator.counters


@pytest.fixture
def player_process(tmp_path: Path):
    """Start the installed player executable; SIGKILL what the test left running."""
    started: List[Tuple['subprocess.Popen[bytes]', Path]] = []

    def start(args: Sequence[str]) -> Tuple['subprocess.Popen[bytes]', Path]:
        executable = os.path.join(get_package_prefix('dc_motor_bringup'), 'lib',
                                  'dc_motor_bringup', 'player')
        log = tmp_path / f'player-{len(started)}.stderr'
        with open(log, 'wb') as stderr:
            process = subprocess.Popen([executable, *args], stdout=subprocess.DEVNULL,
                                       stderr=stderr, stdin=subprocess.DEVNULL,
                                       start_new_session=True)
        started.append((process, log))
        return process, log

    try:
        yield start
    finally:
        for process, _ in started:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()


def test_player_executable_fixed_rate_delivers_every_sample_and_exits_0(
        ros_context, add_node, spin_until, player_process, tmp_path: Path) -> None:
    t, position, command = simulate(0.05)
    csv_path = write_csv(tmp_path / 'run.csv', {'t': t, 'qm': position, 'vir': command})
    namespace = '/' + f'rate_{uuid.uuid4().hex[:8]}'
    probe = add_node(Node('probe', context=ros_context, namespace=namespace))
    received: List[Tuple[int, float]] = []
    done = Future()

    def on_encoder(msg: JointState) -> None:
        received.append((stamp_of(msg), msg.position[0]))
        if len(received) == len(t):
            done.set_result(True)

    probe.create_subscription(JointState, 'encoder', on_encoder, SAMPLE_QOS)
    probe.create_subscription(JointState, 'applied_voltage', lambda msg: None, SAMPLE_QOS)
    process, log = player_process([str(csv_path), '--time', 't', '--position', 'qm',
                                   '--voltage', 'vir', '--rate', '5', '--ros-args', '-r',
                                   f'__ns:={namespace}'])
    spin_until(done, 'every encoder sample of the player')
    assert process.wait(timeout=30) == 0, log.read_text()
    assert received == [(k * 1_000_000, position[k]) for k in range(len(t))]
    assert 'player: done: 51/51 samples' in log.read_text()


def test_player_executable_stops_on_signals_and_refuses_bad_arguments(
        ros_context, add_node, wait_until, player_process, tmp_path: Path) -> None:
    t, position, command = simulate(0.05)
    csv_path = write_csv(tmp_path / 'run.csv', {'t': t, 'qm': position, 'vir': command})
    source = [str(csv_path), '--time', 't', '--position', 'qm', '--voltage', 'vir']
    missing, _ = player_process([str(tmp_path / 'none.mat')])
    bad_rate, bad_rate_log = player_process([*source, '--rate', '-1'])
    bad_column, bad_column_log = player_process([*source, '--position', 'nope'])
    # Lock-step with no estimator: they wait until interrupted or terminated.
    waiting = {}
    for signum in (signal.SIGINT, signal.SIGTERM):
        namespace = '/' + f'stop_{uuid.uuid4().hex[:8]}'
        waiting[signum] = (namespace, *player_process(
            [*source, '--ros-args', '-r', f'__ns:={namespace}']))
    probe = add_node(Node('probe', context=ros_context))
    for signum, (namespace, process, log) in waiting.items():
        wait_until(lambda: ('player', namespace) in probe.get_node_names_and_namespaces()
                   or process.poll() is not None, f'the player in {namespace}')
        os.killpg(process.pid, signum)
        assert process.wait(timeout=30) == 0, log.read_text()
        assert 'waiting for 1 subscriber(s)' in log.read_text()
        assert 'stopped after 0 of 51 samples' in log.read_text()
    assert missing.wait(timeout=30) == 2
    assert bad_rate.wait(timeout=30) == 2
    assert 'rate = -1.0 is out of range' in bad_rate_log.read_text()
    assert bad_column.wait(timeout=30) == 2
    assert "no column 'nope'" in bad_column_log.read_text()


# The offline command --------------------------------------------------------------------


def test_identify_recovers_the_simulated_motor(tmp_path: Path) -> None:
    import json

    t, position, command = simulate(0.5)
    csv_path = write_csv(tmp_path / 'run.csv', {'t': t, 'qm': position, 'vir': command})
    out = tmp_path / 'out'
    assert identify.main([str(csv_path), '--out', str(out), '--time', 't', '--position',
                          'qm', '--voltage', 'vir', '--quiet', '--horizons', '0.1',
                          '0.5']) == 0
    result = json.loads((out / 'identification.json').read_text())
    assert result['ready_at_end'] is True
    assert result['samples'] == len(t) and result['sample_time'] == 1e-3
    # Noise-free exact ZOH data: the identity holds to rounding (the README's 1e-8 relative);
    # 1e-6 leaves room for the quadrature's rounding growing with the window.
    for name in ('A', 'B', 'mu'):
        assert result['final'][name] == pytest.approx(getattr(PAPER, name), rel=1e-6), name
    assert result['final']['c'] == 0.0
    # Re-simulated with the identified (exact) model from the measured state, the only error
    # is each segment's initial velocity, the slope of a cubic fitted to 21 positions. At the
    # record's start the fit is one-sided: off by about theta''''(0) (w h)^3 / 24, with
    # theta'''' = -B theta''' ~ 2.5e4 rad/s^4 and w h = 0.01 s, 1e-3 rad/s, which becomes
    # at most 1e-3 / B ~ 7e-5 rad of position: NRMSE below 1e-4 against the 2.5 rad motion.
    for fit in result['resimulation']['horizons'].values():
        assert fit['nrmse'] < 1e-4
        assert fit['fit_percent_vs_constant_velocity'] > 99.9
    assert sorted(result['figures']) == ['estimates.png', 'resimulation.png']
    assert all((out / name).stat().st_size > 0 for name in result['figures'])


def test_identify_settings_as_the_node_reads_them(tmp_path: Path) -> None:
    params = tmp_path / 'estimator.yaml'
    params.write_text('/**:\n  ros__parameters:\n    sample_time: 0.001\n    A0: 2.0\n'
                      '    pairing_horizon: 20\nestimator:\n  ros__parameters:\n'
                      '    B0: 3.0\n')
    settings, given, unused = identify.estimator_settings([params], 0.001)
    assert (settings.A0, settings.B0, settings.sample_time) == (2.0, 3.0, 0.001)
    assert unused == ['pairing_horizon'] and given['B0'] == 3.0
    params.write_text('estimator:\n  ros__parameters:\n    A0: 2\n')
    with pytest.raises(ValueError, match='A0 = 2: the estimator node declares it as DOUBLE'):
        identify.estimator_settings([params], 0.001)
    params.write_text('estimator:\n  ros__parameters:\n    sample_time: 0.002\n')
    with pytest.raises(ValueError, match="recording's step is 0.001 s"):
        identify.estimator_settings([params], 0.001)
