"""The estimator process is killed (SIGKILL) in a running lock-step graph of three processes.

The controller notices within its estimate timeout, falls back to the initial gains without
compensation, keeps answering every sample, and switches again once a new estimator process
has joined and re-identified. No timing is asserted: the waits only bound a hang.
"""

import os
from pathlib import Path
import signal
from typing import List
import uuid

from ament_index_python.packages import get_package_share_directory
import pytest
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from std_msgs.msg import String

pytestmark = pytest.mark.graph

# The controller's ~/events profile (adaptive_pd.node.EVENTS_QOS): latched history.
EVENTS = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)


@pytest.fixture(autouse=True)
def discovery_profile(monkeypatch: pytest.MonkeyPatch) -> None:
    """Use the bring-up's Fast DDS discovery profile: a node that joins late is seen at once."""
    if not os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE'):
        profile = (Path(get_package_share_directory('dc_motor_bringup')) / 'config'
                   / 'fastdds_discovery.xml')
        monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', str(profile))


def test_killed_estimator_process_falls_back_and_a_new_one_reidentifies(
        ros_context, add_node, wait_until, spin_until, node_process) -> None:
    namespace = f'/kill_{uuid.uuid4().hex[:8]}'
    ros_args = ['--ros-args', '-r', f'__ns:={namespace}']
    events: List[str] = []
    waiting: List[tuple] = []

    def on_event(msg: String) -> None:
        events.append(msg.data)
        for needle, future in list(waiting):
            if needle in msg.data and not future.done():
                future.set_result(msg.data)

    def expect(needle: str) -> Future:
        future = Future()
        if any(needle in event for event in events):
            future.set_result(True)
        else:
            waiting.append((needle, future))
        return future

    probe = add_node(Node('probe', namespace=namespace, context=ros_context))
    probe.create_subscription(String, 'controller/events', on_event, EVENTS)
    estimator = node_process('algebraic_estimator', 'estimator', ros_args)
    controller = node_process('adaptive_pd', 'controller', ros_args + [
        '-p', 'estimate_timeout:=0.05'])
    wait_until(lambda: any(name == 'controller' for name, _ in
                           probe.get_node_names_and_namespaces()
                           ) and probe.count_publishers(f'{namespace}/estimator/estimate') > 0,
               'the estimator and the controller')
    # 2 s of simulated time: long enough for the kill, the restart and the new identification
    # even at one sample per estimate timeout while no estimator answers.
    sim = node_process('dc_motor_sim', 'motor_sim', ros_args + [
        '-p', 'duration:=2.0', '-p', 'lockstep.wait_for_subscribers:=2'])

    spin_until(expect('switch_count=1'), 'the first switch', timeout_sec=60.0)
    os.killpg(estimator.process.pid, signal.SIGKILL)
    estimator.process.wait()
    spin_until(expect('fallback'), 'the fallback after the estimator died', timeout_sec=60.0)
    node_process('algebraic_estimator', 'estimator', ros_args)
    spin_until(expect('switch_count=2'), 'the switch with the new estimator', timeout_sec=90.0)

    switched = [event for event in events if 'mode=identified' in event]
    fallback = [event for event in events if 'fallback' in event]
    assert len(switched) == 2 and fallback, events
    assert events.index(fallback[0]) > events.index(switched[0])
    assert 'stale estimate' in fallback[0], fallback[0]
    assert controller.interrupt() == 0, controller.stderr
    assert sim.interrupt() == 0, sim.stderr
    assert 'Traceback' not in controller.stderr + sim.stderr
