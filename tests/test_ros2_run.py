"""The installed executables start, take parameters from the command line and stop on SIGINT.

Each executable is found as ``ros2 run <pkg> <exe>`` finds it (the colcon-built workspace of
scripts/test, through the ament index), started in its own session with a unique node name
and namespace, seen in the ROS graph by a probe node, queried through its parameter services,
then interrupted like Ctrl-C. A package whose ``node.py`` is not written yet is skipped, so
its test turns on by itself once the module exists.
"""

from __future__ import annotations

from pathlib import Path
import signal
import subprocess
import sys
from typing import Dict, List
import uuid

from ament_index_python.packages import get_package_share_directory
import pytest
from rcl_interfaces.srv import GetParameters
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import JointState

pytestmark = pytest.mark.graph

SOURCE = Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src'
# Same profile as dc_motor_sim.node.LATCHED_QOS (spelled out: tests/ imports no package code
# that may not exist yet).
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def motor_sim_args() -> List[str]:
    config = Path(get_package_share_directory('dc_motor_sim')) / 'config' / 'motor_sim.yaml'
    return ['--params-file', str(config), '-p', 'A:=42.5', '-p', 'encoder.noise_std:=0.001']


# (package, executable, extra --ros-args, parameters expected through the parameter service)
EXECUTABLES = [
    pytest.param('dc_motor_sim', 'motor_sim', motor_sim_args,
                 {'A': 42.5, 'encoder.noise_std': 0.001, 'B': 15.15, 'mode': 'lockstep'},
                 id='motor_sim'),
    pytest.param('algebraic_estimator', 'estimator', lambda: ['-p', 'use_sim_time:=true'],
                 {'use_sim_time': True}, id='estimator'),
    pytest.param('adaptive_pd', 'controller', lambda: ['-p', 'use_sim_time:=true'],
                 {'use_sim_time': True}, id='controller'),
]


def unique(prefix: str) -> str:
    return f'{prefix}_{uuid.uuid4().hex[:8]}'


@pytest.mark.parametrize(('package', 'executable', 'args', 'expected'), EXECUTABLES)
def test_executable_runs_with_parameters_and_stops_on_sigint(
        ros_context, add_node, wait_until, spin_until, node_process, package: str,
        executable: str, args, expected: Dict[str, object]) -> None:
    if not (SOURCE / package / package / 'node.py').exists():
        pytest.skip('node module not written yet')
    name, namespace = unique(executable), '/' + unique('run')
    process = node_process(package, executable, [
        '--ros-args', '-r', f'__node:={name}', '-r', f'__ns:={namespace}', *args()])
    probe = add_node(Node(unique('probe'), context=ros_context))

    wait_until(lambda: ((name, namespace) in probe.get_node_names_and_namespaces()
                        or process.process.poll() is not None),
               f'{name} in the ROS graph')
    assert process.process.poll() is None, process.stderr

    client = AsyncParameterClient(probe, f'{namespace}/{name}')
    wait_until(client.services_are_ready, f'the parameter services of {name}')
    future = client.get_parameters(list(expected))
    spin_until(future, 'the parameter values')
    response: GetParameters.Response = future.result()
    values = [parameter_value_to_python(value) for value in response.values]
    assert dict(zip(expected, values)) == expected

    if package == 'dc_motor_sim':
        latched = Future()
        probe.create_subscription(
            JointState, f'{namespace}/ground_truth/parameters',
            lambda msg: latched.done() or latched.set_result(msg), LATCHED)
        spin_until(latched, 'the latched ground_truth/parameters')
        assert dict(zip(latched.result().name, latched.result().position))['A'] == 42.5

    code = process.interrupt()
    assert code == 0, process.stderr
    assert 'Traceback' not in process.stderr, process.stderr


@pytest.mark.parametrize(('argument', 'parameter'), [
    ('encoder.noise_std:=-1.0', 'encoder.noise_std'),
    ('mode:=fast', 'mode'),
    ('A:=0.0', 'A'),
    ('duration:=1', 'duration'),
    ('use_sim_time:=true', 'use_sim_time'),
], ids=['out-of-range', 'bad-choice', 'rejected-by-model', 'int-for-double', 'use_sim_time'])
def test_invalid_parameter_exits_2_and_names_it(node_process, argument: str,
                                                parameter: str) -> None:
    process = node_process('dc_motor_sim', 'motor_sim', [
        '--ros-args', '-r', f'__node:={unique("motor_sim")}', '-p', argument])
    code = process.wait()
    stderr = process.stderr
    assert code == 2, stderr
    assert 'motor_sim: invalid parameter:' in stderr
    assert parameter in stderr.split('motor_sim: invalid parameter:', 1)[1]
    assert 'Traceback' not in stderr


def test_open_loop_demo_drives_the_executable() -> None:
    result = subprocess.run(
        [sys.executable, '-m', 'dc_motor_bringup.open_loop', '--duration', '0.05',
         '--voltage', '3'], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert '51 samples (k = 0..50)' in result.stdout
    assert 'pure DCMotor with the same voltages: identical' in result.stdout
    assert 'analytic (constant voltage from rest)' in result.stdout
    assert 'Traceback' not in result.stderr


@pytest.mark.parametrize('stop_signal', ['SIGINT', 'SIGTERM'])
def test_nodes_stop_cleanly_in_the_middle_of_a_lockstep_run(
        ros_context, add_node, spin_until, wait_until, node_process, stop_signal: str) -> None:
    """A signal that arrives while callbacks run (the lock-step loop never idles) exits 0.

    With rclpy's own signal handler the context was shut down inside a running callback, and a
    publish or a take then raised (exit status 1, a traceback): seen in CI under load. The
    timing of the signal is random by nature, so this test checks the outcome on a busy graph;
    it cannot force the exact instant.
    """
    namespace = '/' + unique('busy')
    ros_args = ['--ros-args', '-r', f'__ns:={namespace}']
    estimator = node_process('algebraic_estimator', 'estimator', ros_args)
    controller = node_process('adaptive_pd', 'controller', ros_args)
    sim = node_process('dc_motor_sim', 'motor_sim', ros_args + [
        '-p', 'duration:=600.0', '-p', 'lockstep.wait_for_subscribers:=2'])
    probe = add_node(Node(unique('probe'), namespace=namespace, context=ros_context))
    samples: List[float] = []
    probe.create_subscription(JointState, 'estimator/estimate',
                              lambda msg: samples.append(msg.header.stamp.sec), 10)
    wait_until(lambda: len(samples) > 200, 'the lock-step loop running')
    signum = getattr(signal, stop_signal)
    for process in (estimator, controller, sim):
        assert process.process.poll() is None, process.stderr
        code = process.send(signum)
        assert code == 0, process.stderr
        assert 'Traceback' not in process.stderr, process.stderr


@pytest.mark.parametrize(('executor_kind', 'mode', 'stop_signal'), [
    ('events', 'lockstep', 'SIGINT'), ('single', 'lockstep', 'SIGTERM'),
    ('events', 'realtime', 'SIGINT')], ids=['events-lockstep', 'single-lockstep',
                                            'events-realtime'])
def test_two_process_deployment_runs_and_stops_cleanly(
        ros_context, add_node, wait_until, node_process, executor_kind: str, mode: str,
        stop_signal: str) -> None:
    """motor_sim and adaptive_loop (estimator + controller in one process) close the loop.

    The sample and the estimate pass within the loop's process by direct calls: only the
    estimator subscribes to encoder, nobody to the estimate; in lock-step the controller
    answers with the identified gains (the loop switched); a signal in the middle of the run
    stops both processes with status 0.
    """
    namespace = '/' + unique('pair')
    ros_args = ['--ros-args', '-r', f'__ns:={namespace}']
    loop = node_process('adaptive_pd', 'adaptive_loop', ['--executor', executor_kind, *ros_args])
    probe = add_node(Node(unique('probe'), namespace=namespace, context=ros_context))
    wait_until(lambda: len(probe.get_publishers_info_by_topic(f'{namespace}/voltage_command'))
               >= 1 or loop.process.poll() is not None, 'the loop in the graph')
    assert loop.process.poll() is None, loop.stderr
    states: List[Dict[str, float]] = []
    probe.create_subscription(JointState, 'controller/state',
                              lambda msg: states.append(dict(zip(msg.name, msg.position))), 10)
    sim = node_process('dc_motor_sim', 'motor_sim', ros_args + [
        '-p', f'mode:={mode}', '-p', 'duration:=600.0', '-p', 'lockstep.wait_for_subscribers:=1'])
    # Lock-step: the loop switches on every machine. Real time: how far it gets depends on
    # the machine's load; it answers.
    wait_until(lambda: (any(state['switched'] for state in states) if mode == 'lockstep'
                        else len(states) >= 100)
               or sim.process.poll() is not None or loop.process.poll() is not None,
               'the loop switched to the identified gains' if mode == 'lockstep'
               else 'the loop answering')
    subscribers = probe.get_subscriptions_info_by_topic(f'{namespace}/estimator/estimate')
    assert [info.node_name for info in subscribers] == [], subscribers
    encoder = probe.get_subscriptions_info_by_topic(f'{namespace}/encoder')
    assert sorted(info.node_name for info in encoder) == ['estimator'], encoder
    signum = getattr(signal, stop_signal)
    for process in (loop, sim):
        assert process.process.poll() is None, process.stderr
        code = process.send(signum)
        assert code == 0, process.stderr
        assert 'Traceback' not in process.stderr, process.stderr
    assert f'adaptive_loop: {executor_kind} executor' in loop.stderr
