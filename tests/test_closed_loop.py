"""The closed loop end to end: the graph in one process, the bring-up, the recorder, review.

The scenario is the paper's noise-free one (``config/scenarios/paper_noise_free.yaml``) for
``DURATION`` of simulated time, N + 1 = 301 samples (one test runs the noisy one for 2 s).
The in-process runs use the fixtures of conftest.py (one Context and one
SingleThreadedExecutor per test); the bring-up runs as
``python -m dc_motor_bringup.bringup`` in its own process, with its nodes in theirs. Every run
gets its own namespace; nothing waits on a timer for a message and nothing asserts a time.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import random
import select
import signal
import sqlite3
import subprocess
import sys
from typing import Any, Dict, Iterator, List, Sequence, Tuple
import uuid

from adaptive_pd.node import STATE_CHANNELS
from ament_index_python.packages import get_package_share_directory
from dc_motor_bringup import bringup, graph_plan, review
from dc_motor_bringup.bag_reader import load_recording
from dc_motor_bringup.bag_recovery import reindex
from dc_motor_bringup.review_metrics import metrics
from dc_motor_common.ros_common import SAMPLE_QOS
import pytest
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState
import yaml

pytestmark = pytest.mark.graph

DURATION = 0.3  # s of simulated time
SAMPLE_TIME = 0.001  # s, config/motor_sim.yaml
SAMPLES = round(DURATION / SAMPLE_TIME) + 1
PERIOD_NS = round(SAMPLE_TIME * 1e9)
# Topics with one message per sample, relative to the run's namespace.
SAMPLE_TOPICS = ('encoder', 'applied_voltage', 'ground_truth', 'voltage_command',
                 'estimator/estimate', 'controller/state')
# The ones whose recorded values must be identical in- and out of process.
COMPARED_TOPICS = ('encoder', 'applied_voltage', 'voltage_command', 'estimator/estimate')
TRUE_A, TRUE_B = 61.13, 15.15  # Table 1
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
# Wall-time bounds [s]: only against hangs.
RUN_TIMEOUT = 120.0


def unique(prefix: str) -> str:
    return f'{prefix}_{uuid.uuid4().hex[:8]}'


def run_bringup(out: Path, namespace: str, *args: str, duration: float = DURATION
                ) -> subprocess.CompletedProcess[str]:
    """Run the bring-up command line to its end."""
    return subprocess.run(
        [sys.executable, '-m', 'dc_motor_bringup.bringup', '--duration', repr(duration),
         '--out', str(out), '--namespace', namespace, *args],
        capture_output=True, text=True, timeout=RUN_TIMEOUT)


def processes_with(text: str) -> List[int]:
    """List the PIDs whose command line contains ``text`` (the run's namespace)."""
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / 'cmdline').read_bytes().replace(b'\0', b' ').decode()
        except OSError:
            continue
        if text in cmdline and int(entry.name) != os.getpid():
            found.append(int(entry.name))
    return found


def wait_for_exit(pids: List[int], timeout_sec: float = 20.0) -> List[int]:
    """Wait (pidfd, no polling) for processes that are not our children; those left."""
    left = []
    for pid in pids:
        try:
            fd = os.pidfd_open(pid)
        except ProcessLookupError:
            continue
        try:
            ready, _, _ = select.select([fd], [], [], timeout_sec)
            if not ready:
                left.append(pid)
        finally:
            os.close(fd)
    return left


def bag_samples(bag: Path, namespace: str, topics: Sequence[str] = COMPARED_TOPICS
                ) -> Dict[str, List[Tuple[int, Tuple[float, ...]]]]:
    """(stamp, values) of each of ``topics``, sorted by stamp (rosbags).

    The values of a JointState are its position[], then velocity[], then effort[].
    """
    prefix = namespace.rstrip('/')
    wanted = {f'{prefix}/{name}': name for name in topics}
    samples: Dict[str, List[Tuple[int, Tuple[float, ...]]]] = {name: [] for name in topics}
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        connections = [c for c in reader.connections if c.topic in wanted]
        for connection, _, raw in reader.messages(connections=connections):
            msg: Any = reader.deserialize(raw, connection.msgtype)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            values = tuple(msg.position) + tuple(msg.velocity) + tuple(msg.effort)
            samples[wanted[connection.topic]].append((stamp, values))
    for name in samples:
        samples[name].sort(key=lambda item: item[0])
    return samples


def metadata(bag: Path) -> Dict[str, Any]:
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def metadata_topics(bag: Path) -> Dict[str, Dict[str, Any]]:
    return {entry['topic_metadata']['name']: {**entry['topic_metadata'],
                                              'message_count': entry['message_count']}
            for entry in metadata(bag)['topics_with_message_count']}


def run_in_process(ros_context, add_node, wait_until, bag: Path, storage: str = 'mcap',
                   scenario_name: str = 'paper_noise_free', duration: float = DURATION
                   ) -> Tuple[graph_plan.GraphPlan, Any]:
    """Run the graph and the recorder on the test's executor to the last sample; close."""
    plan = graph_plan.plan_graph(graph_plan.resolve_scenario(scenario_name), duration,
                                 namespace='/' + unique('inproc'))
    recorder = add_node(bringup.make_recorder(plan, bag, storage, ros_context,
                                              single_process=True))
    for node in bringup.build_in_process_nodes(plan, ros_context):
        add_node(node)
    final = plan.final_stamp_ns

    def complete() -> bool:
        return all((recorder.latest_stamp_ns(name) or -1) >= final for name in SAMPLE_TOPICS)

    wait_until(complete, f'the last sample ({final} ns) on every sample topic', 60.0)
    recorder.close()
    return plan, recorder


@pytest.fixture(scope='module')
def multi_process_run(tmp_path_factory) -> Iterator[Tuple[Path, str]]:
    """One lock-step bring-up with three node processes and an MCAP bag: (bag, namespace)."""
    out = tmp_path_factory.mktemp('multi_process')
    namespace = '/' + unique('multi')
    result = run_bringup(out, namespace)
    assert result.returncode == 0, result.stderr
    # Lock-step: the recorder has every sample of every sample topic.
    assert json.loads((out / 'run.json').read_text())['result']['recorder_lost'] == {}
    yield out / 'bag', namespace


# The bring-up's reading of parameter files ----------------------------------------------------


def test_the_plan_gives_the_estimator_the_simulators_period_in_every_mode() -> None:
    """The estimator's core is built at start-up with motor_sim's period, in both modes.

    Lock-step and real time then run the same graph: an estimator that took the period from
    the stamps would answer its first samples with A0, B0 and zero states. A period the
    scenario sets stays as set.
    """
    scenario = graph_plan.resolve_scenario('paper_noisy')
    for realtime in (True, False):
        plan = graph_plan.plan_graph(scenario, 0.5, realtime=realtime)
        assert plan.node('estimator').parameters['sample_time'] == plan.sample_time_s == 1e-3
        assert plan.node('estimator').overrides['sample_time'] == 1e-3
    fast = graph_plan.plan_graph(scenario, 0.5, realtime=True, rate_hz=500.0)
    assert fast.node('estimator').overrides['sample_time'] == fast.sample_time_s == 2e-3


def test_bringup_reads_scenario_files_as_rcl_does(ros_context, add_node, tmp_path) -> None:
    from dc_motor_sim.node import MotorSimNode

    overlay = tmp_path / 'scenario.yaml'
    overlay.write_text(
        '/**/motor_sim:\n  ros__parameters:\n    A: 42.0\n    encoder:\n'
        '      noise_std: 0.002\n'
        '/**:\n  ros__parameters:\n    B: 3.0\n    A: 50.0\n'
        'motor_sim:\n  ros__parameters:\n    mu: 7.0\n')
    namespace = '/' + unique('params')
    plan = graph_plan.plan_graph(overlay, DURATION, namespace=namespace)
    sim = plan.node('motor_sim')
    node = add_node(MotorSimNode(context=ros_context, cli_args=sim.ros_args(namespace)),
                    spin=False)
    for name in ('A', 'B', 'mu', 'encoder.noise_std', 'duration', 'sample_time',
                 'lockstep.wait_for_subscribers'):
        assert sim.parameters[name] == node.get_parameter(name).value, name
    # The config's /** comes first, so /**/motor_sim wins over the scenario's /**; a bare
    # node name is the node in the root namespace only.
    assert sim.parameters['A'] == 42.0 and sim.parameters['B'] == 3.0
    assert sim.parameters['mu'] == 34.74


# (1) ---------------------------------------------------------------------------------------


def test_in_process_graph_reproduces_the_noise_free_scenario(
        ros_context, add_node, wait_until, tmp_path) -> None:
    bag = tmp_path / 'bag'
    plan, recorder = run_in_process(ros_context, add_node, wait_until, bag)
    recording = load_recording(bag, plan.namespace)

    result = metrics(recording, recording.estimate, 'node', recording.estimate)
    assert result['t_switch'] is not None, recording.events
    assert result['t_switch'] < DURATION
    assert result['A_rel_error'] < 0.01, result
    assert result['B_rel_error'] < 0.01, result
    # Lock-step in one process: every sample of every sample topic, once.
    prefix = plan.namespace
    for name in SAMPLE_TOPICS:
        assert recorder.counts()[f'{prefix}/{name}'] == SAMPLES, name
    # The type hashes in the bag are the ones the publishers announce.
    topics = metadata_topics(bag)
    for name in ('encoder', 'estimator/estimate'):
        infos = recorder.get_publishers_info_by_topic(f'{prefix}/{name}')
        assert infos, name
        assert topics[f'{prefix}/{name}']['type_description_hash'] == str(
            infos[0].topic_type_hash)


def test_in_process_graph_settles_the_noisy_scenario_within_the_noise(
        ros_context, add_node, wait_until, tmp_path) -> None:
    """paper_noisy through the nodes: the estimate's averaged position reaches the law.

    At rest the estimator publishes ``position`` (the mean of the samples since the stop)
    and the controller's ``~/state`` ``position_used`` is that mean, not the encoder sample;
    the true tracking error over the last 0.5 s is then inside the 1 mrad noise.
    """
    bag = tmp_path / 'bag'
    plan, _ = run_in_process(ros_context, add_node, wait_until, bag,
                             scenario_name='paper_noisy', duration=2.0)
    recording = load_recording(bag, plan.namespace)
    result = metrics(recording, recording.estimate, 'node', recording.estimate)
    assert result['t_switch'] is not None and result['saturated_fraction_after_switch'] == 0.0
    assert result['tracking_rms_error'] < 1e-3, result
    # The last 0.1 s: the motor is at rest and the law uses the averaged position.
    samples = bag_samples(bag, plan.namespace, ('controller/state', 'encoder'))
    used = {stamp: dict(zip(STATE_CHANNELS, values))['position_used']
            for stamp, values in samples['controller/state'] if stamp >= 1.9e9}
    encoder = {stamp: values[0] for stamp, values in samples['encoder'] if stamp >= 1.9e9}
    assert len(used) == len(encoder) == 101
    differences = [abs(used[k] - encoder[k]) for k in used]
    noise = 1e-3  # config/scenarios/paper_noisy.yaml
    assert max(differences) < 6.0 * noise
    # The mean of up to 50 samples is not any one sample: off by about the noise.
    assert sum(differences) / len(differences) > 0.3 * noise


# (2) ---------------------------------------------------------------------------------------


def test_multi_process_lockstep_records_the_same_samples_as_in_process(
        multi_process_run, ros_context, add_node, wait_until, tmp_path) -> None:
    multi_bag, multi_namespace = multi_process_run
    plan, _ = run_in_process(ros_context, add_node, wait_until, tmp_path / 'bag')
    in_process = bag_samples(tmp_path / 'bag', plan.namespace)
    multi_process = bag_samples(multi_bag, multi_namespace)
    for name in COMPARED_TOPICS:
        assert len(in_process[name]) == SAMPLES, name
        assert [stamp for stamp, _ in in_process[name]] == [
            k * PERIOD_NS for k in range(SAMPLES)], name
        assert multi_process[name] == in_process[name], name


def test_two_process_lockstep_records_the_same_samples_as_in_process(
        multi_process_run, tmp_path) -> None:
    """motor_sim + adaptive_loop (estimator and controller in one process): the same run."""
    namespace = '/' + unique('pair')
    result = run_bringup(tmp_path, namespace, '--layout', 'two-process')
    assert result.returncode == 0, result.stderr
    assert (tmp_path / 'logs' / 'adaptive_loop.log').is_file()
    run = json.loads((tmp_path / 'run.json').read_text())
    assert run['layout'] == 'two-process'
    assert run['result']['node_exit_codes'] == {'adaptive_loop': 0, 'motor_sim': 0}
    multi_bag, multi_namespace = multi_process_run
    two = bag_samples(tmp_path / 'bag', namespace)
    three = bag_samples(multi_bag, multi_namespace)
    for name in COMPARED_TOPICS:
        assert len(two[name]) == SAMPLES, name
        assert two[name] == three[name], name


def test_realtime_run_reports_the_loop_on_the_wall_clock(tmp_path) -> None:
    """The recommended deployment in real time: run.json's realtime figures, consistent.

    How many commands come in time depends on the machine and its load; the test checks
    what is reported and that the counts add up, not their values.
    """
    namespace = '/' + unique('rt')
    result = run_bringup(tmp_path, namespace, '--realtime', '--rate', '500', duration=0.5)
    assert result.returncode == 0, result.stderr
    assert 'real time at 500 Hz' in result.stderr
    run = json.loads((tmp_path / 'run.json').read_text())
    assert run['layout'] == 'two-process' and run['mode'] == 'realtime'
    assert run['result']['node_exit_codes'] == {'adaptive_loop': 0, 'motor_sim': 0}
    figures = run['result']['realtime']
    assert figures['rate_hz'] == 500.0
    assert figures['samples'] == 251  # 0.5 s at 500 Hz, samples 0..250
    for key in ('commands_in_time', 'deadlines', 'deadline_misses', 'stale_commands',
                'late_commands', 'missed_ticks'):
        assert isinstance(figures[key], int) and figures[key] >= 0, key
    assert figures['commands_in_time'] + figures['deadline_misses'] in (
        figures['deadlines'], figures['deadlines'] + 1)  # + the last sample's, in time
    assert figures['deadlines'] <= 250
    latency = figures['latency_ms']
    assert set(latency) == {'p50', 'p99', 'max'}
    if figures['commands_in_time'] + figures['late_commands'] + figures['stale_commands']:
        assert 0.0 < latency['p50'] <= latency['p99'] <= latency['max'] + 0.01
    assert figures['cpu_ms_per_sample'] > 0.0
    assert figures['executor'] == 'events'
    assert figures['recorder_lost'] == sum(run['result']['recorder_lost'].values())
    # No priority asked: both processes say they ran on the normal scheduler.
    assert figures['scheduling'] == {'adaptive_loop': 'normal', 'motor_sim': 'normal'}


# (3) ---------------------------------------------------------------------------------------


def test_mcap_bag_reads_back_with_an_independent_reader(multi_process_run) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag, namespace = multi_process_run
    topics = metadata_topics(bag)
    files = metadata(bag)['relative_file_paths']
    assert metadata(bag)['storage_identifier'] == 'mcap'
    counts: Dict[str, int] = {}
    stamps: Dict[str, List[int]] = {}
    with open(bag / files[0], 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if hasattr(decoded, 'header'):
                stamps.setdefault(channel.topic, []).append(
                    decoded.header.stamp.sec * 1_000_000_000 + decoded.header.stamp.nanosec)
            if channel.topic == f'{namespace}/encoder':
                assert len(decoded.position) == 1
    assert counts == {name: entry['message_count'] for name, entry in topics.items()
                      if entry['message_count']}
    for name in SAMPLE_TOPICS:
        topic = f'{namespace}/{name}'
        assert counts[topic] == SAMPLES, topic
        assert sorted(stamps[topic]) == [k * PERIOD_NS for k in range(SAMPLES)], topic
    # ros2 bag's QoS metadata: the publishers' profiles.
    encoder_qos = topics[f'{namespace}/encoder']['offered_qos_profiles']
    assert [(q['reliability'], q['durability'], q['history'], q['depth'])
            for q in encoder_qos] == [('reliable', 'volatile', 'keep_last', SAMPLE_QOS.depth)]
    latched = topics[f'{namespace}/ground_truth/parameters']['offered_qos_profiles']
    assert [(q['durability'], q['depth']) for q in latched] == [('transient_local', 1)]
    assert counts[f'{namespace}/ground_truth/parameters'] == 1
    assert counts['/clock'] == SAMPLES


def test_sqlite3_bag_reads_back_with_the_sqlite3_module(
        ros_context, add_node, wait_until, tmp_path) -> None:
    bag = tmp_path / 'bag'
    plan, _ = run_in_process(ros_context, add_node, wait_until, bag, storage='sqlite3')
    assert metadata(bag)['storage_identifier'] == 'sqlite3'
    database = bag / metadata(bag)['relative_file_paths'][0]
    connection = sqlite3.connect(f'file:{database}?mode=ro', uri=True)
    try:
        types = dict(connection.execute('SELECT name, type FROM topics'))
        for name in SAMPLE_TOPICS:
            topic = f'{plan.namespace}/{name}'
            assert types[topic] == 'sensor_msgs/msg/JointState'
            rows = connection.execute(
                'SELECT m.timestamp, m.data FROM messages m JOIN topics t ON m.topic_id = t.id '
                'WHERE t.name = ? ORDER BY m.timestamp', (topic,)).fetchall()
            assert len(rows) == SAMPLES, topic
            messages = [deserialize_message(bytes(data), JointState) for _, data in rows]
            stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                      for m in messages]
            assert stamps == [k * PERIOD_NS for k in range(SAMPLES)], topic
            # Bag time is the header stamp (simulated time).
            assert [timestamp for timestamp, _ in rows] == stamps, topic
    finally:
        connection.close()


# (4) ---------------------------------------------------------------------------------------

FIGURES = ('A.png', 'B.png', 'mu.png', 'velocity.png', 'acceleration.png', 'tracking.png',
           'tracking_error.png', 'voltage.png', 'algebraic_vs_numerical.png')


def test_review_writes_figures_and_metrics(multi_process_run, tmp_path) -> None:
    bag, namespace = multi_process_run
    assert review.main([str(bag), '--out', str(tmp_path)]) == 0
    for name in FIGURES:
        assert (tmp_path / name).read_bytes().startswith(b'\x89PNG'), name
    result = json.loads((tmp_path / 'metrics.json').read_text())
    assert result['ground_truth'] is True
    assert 0.0 < result['t_switch'] < DURATION
    assert result['t_switch_source'] == 'controller/events'
    for name in ('A', 'B', 'mu'):
        assert result[f'{name}_rel_error'] < 0.01, name
    assert result['velocity_rms_error'] < result['velocity_rms_error_numerical']
    assert result['tracking_rms_error'] is not None
    assert 0.0 <= result['saturated_fraction_after_switch'] <= 1.0
    assert result['message_counts'][f'{namespace}/encoder'] == SAMPLES
    # The node and the pure core, offline on the same samples, agree exactly.
    assert result['offline_algebraic_max_difference'] == 0.0
    summary = (tmp_path / 'summary.md').read_text()
    assert '| A [rad/(s^2 V)] |' in summary and '61.13' in summary


def test_review_identifies_offline_without_ground_truth(multi_process_run, tmp_path) -> None:
    source, namespace = multi_process_run
    # A recording of a real motor has only the encoder and the applied voltage.
    bag = tmp_path / 'encoder_only'
    with AnyReader([source], default_typestore=TYPESTORE) as reader, Writer(
            bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        keep = [c for c in reader.connections
                if c.topic in (f'{namespace}/encoder', f'{namespace}/applied_voltage')]
        out = {c.topic: writer.add_connection(c.topic, c.msgtype, typestore=TYPESTORE)
               for c in keep}
        for connection, timestamp, raw in reader.messages(connections=keep):
            writer.write(out[connection.topic], timestamp, raw)
    result = review.review(bag, tmp_path / 'review')
    assert result['ground_truth'] is False
    assert result['A_true'] is None and result['A_rel_error'] is None
    assert any('no ground truth' in note for note in result['notes'])
    assert result['estimate_source'].startswith('the AlgebraicEstimator run offline')
    assert abs(result['A'] - TRUE_A) / TRUE_A < 0.01
    assert abs(result['B'] - TRUE_B) / TRUE_B < 0.01
    assert 'A.png' in result['figures'] and 'tracking.png' not in result['figures']
    assert '| truth |' not in (tmp_path / 'review' / 'summary.md').read_text()


# (5) ---------------------------------------------------------------------------------------


def assert_complete_and_readable(bag: Path, namespace: str) -> Dict[str, int]:
    """Check that the bag opens, all decodes, counts match the metadata, nothing is lost."""
    topics = metadata_topics(bag)
    counts: Dict[str, int] = {}
    stamps: Dict[str, List[int]] = {}
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        for connection, _, raw in reader.messages():
            msg: Any = reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            if connection.msgtype == 'sensor_msgs/msg/JointState':
                stamps.setdefault(connection.topic, []).append(
                    msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
    assert counts == {name: entry['message_count'] for name, entry in topics.items()
                      if entry['message_count']}
    for name in SAMPLE_TOPICS:
        got = sorted(stamps.get(f'{namespace}/{name}', []))
        # Up to where it stopped, every sample is there exactly once.
        assert got == [k * PERIOD_NS for k in range(len(got))], name
    return counts


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_signal_at_a_random_moment_leaves_a_readable_bag(tmp_path, signum) -> None:
    namespace = '/' + unique('signal')
    delay = random.uniform(0.0, 3.0)
    process = subprocess.Popen(
        [sys.executable, '-m', 'dc_motor_bringup.bringup', '--duration', '1.0', '--out',
         str(tmp_path), '--namespace', namespace], stderr=subprocess.PIPE, text=True)
    try:
        # The bring-up's first progress line: the bag is open and the nodes are starting.
        assert process.stderr is not None
        for line in process.stderr:
            if 'waiting for the graph' in line or ' t=' in line:
                break
        try:
            # The random moment: a wait for the run to end by itself that gives up early.
            process.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            process.send_signal(signum)
        _, stderr = process.communicate(timeout=RUN_TIMEOUT)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode in (0, 128 + signum), f'delay {delay:.2f} s: {stderr}'
    assert 'Traceback' not in stderr, stderr
    run = json.loads((tmp_path / 'run.json').read_text())['result']
    assert run['status'] in ('done', 'interrupted'), run
    assert assert_complete_and_readable(tmp_path / 'bag', namespace) == {
        name: count for name, count in run['counts'].items() if count}
    assert processes_with(f'__ns:={namespace}') == [], f'nodes left running (delay {delay})'


def test_killed_bringup_leaves_a_bag_that_reindexes(tmp_path) -> None:
    namespace = '/' + unique('kill')
    process = subprocess.Popen(
        [sys.executable, '-m', 'dc_motor_bringup.bringup', '--duration', '5.0', '--out',
         str(tmp_path), '--namespace', namespace], stderr=subprocess.PIPE, text=True)
    try:
        assert process.stderr is not None
        # Wait for two progress lines after the first samples: progress and flush both run
        # every 0.5 s of wall time, on their own timers, so only the second line is sure to
        # follow a flush of some samples (the first one alone failed under load in CI).
        seen = 0
        for line in process.stderr:
            if ' t=' in line and 'estimator' in line:
                sim_time = float(line.split(' t=', 1)[1].split('/', 1)[0])
                seen += sim_time > 0.0
                if seen >= 2:
                    break
        children = processes_with(f'__ns:={namespace}')
        process.kill()
        process.communicate(timeout=RUN_TIMEOUT)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    # The nodes get SIGINT when the bring-up dies (PR_SET_PDEATHSIG) and stop.
    assert children
    assert wait_for_exit(children) == []
    bag = tmp_path / 'bag'
    assert not (bag / 'metadata.yaml').exists()
    recovered = reindex(bag)
    assert recovered[f'{namespace}/encoder'] > 0
    counts = assert_complete_and_readable(bag, namespace)
    assert counts == {name: count for name, count in recovered.items() if count}


# (6) ---------------------------------------------------------------------------------------


def test_launch_file_starts_the_three_nodes_with_the_parameter_files() -> None:
    try:
        import launch_ros  # noqa: F401
        from launch import LaunchContext
        from launch.launch_description_sources import PythonLaunchDescriptionSource
    except ImportError:
        pytest.skip('launch_ros is not installable here (no PyPI wheel for Jazzy); the '
                    'launch file is tested where ROS 2 is installed')
    path = Path(get_package_share_directory('dc_motor_bringup')) / 'launch' / (
        'closed_loop.launch.py')
    description = PythonLaunchDescriptionSource(str(path)).get_launch_description(
        LaunchContext())
    context = LaunchContext()
    nodes = []
    for action in description.entities:
        nodes += action.visit(context) or []
    assert sorted((node.node_package, node.node_executable) for node in nodes) == [
        ('adaptive_pd', 'controller'), ('algebraic_estimator', 'estimator'),
        ('dc_motor_sim', 'motor_sim')]
