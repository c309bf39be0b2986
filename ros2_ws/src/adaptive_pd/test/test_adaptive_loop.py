"""The estimator and the controller in one process, connected by direct calls (adaptive_loop).

A lock-step run of the simulator against the connected pair gives, sample for sample, the
commands of the same pair connected through DDS topics (the three-node graph): the direct
calls change how the sample and the estimate travel, never what is computed.
"""

from __future__ import annotations

from dataclasses import astuple
import math
from typing import Dict, Tuple

from adaptive_pd.adaptive_loop import build_loop, CATCH_UP_SPAN_NS, connect, estimate_sample
from adaptive_pd.estimate_message import estimate_from_message
from adaptive_pd.node import ControllerNode
from algebraic_estimator.estimate_channels import ESTIMATE_CHANNELS
from algebraic_estimator.node import EstimatorNode
from dc_motor_common.ros_common import SAMPLE_QOS
from dc_motor_sim.node import MotorSimNode
from dc_motor_testing import joint_state, stamp_ns
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from sensor_msgs.msg import JointState

DURATION = 0.1  # s of sample time: the noise-free loop switches at 0.027 s
FINAL_STAMP = 100_000_000  # ns, sample 100
LOCKSTEP_ESTIMATE_TIMEOUT = 10.0  # s of wall time


def run(ros_context, add_node, wait_until, spin_until, namespace: str,
        direct: bool) -> Tuple[Dict[int, Tuple[float, ...]], ControllerNode]:
    """Run the loop to DURATION; return the commands by stamp and the controller."""
    probe = add_node(Node('probe', namespace=namespace, context=ros_context))
    commands: Dict[int, Tuple[float, ...]] = {}
    done = Future()

    def on_command(msg: JointState) -> None:
        commands.setdefault(stamp_ns(msg), tuple(msg.effort))
        if stamp_ns(msg) == FINAL_STAMP and not done.done():
            done.set_result(True)

    subscription = probe.create_subscription(JointState, 'voltage_command', on_command,
                                             SAMPLE_QOS)
    kwargs = {'context': ros_context, 'namespace': namespace}
    # The wall-clock estimate timeout out of the way, as the bring-up does in lock-step: a
    # loaded machine must not change the commands.
    controller_kwargs = dict(kwargs, parameter_overrides=[
        Parameter('estimate_timeout', value=LOCKSTEP_ESTIMATE_TIMEOUT)])
    if direct:
        estimator, controller = build_loop(kwargs, controller_kwargs)
    else:
        estimator = EstimatorNode(**kwargs)
        controller = ControllerNode(**controller_kwargs)
    add_node(estimator)
    add_node(controller)
    wait_until(lambda: subscription.get_publisher_count() > 0, 'the controller matched')
    add_node(MotorSimNode(context=ros_context, namespace=namespace, parameter_overrides=[
        Parameter('duration', value=DURATION),
        Parameter('lockstep.wait_for_subscribers', value=1 if direct else 2)]))
    spin_until(done, 'the command of the last sample')
    return commands, controller


def test_direct_calls_give_the_commands_of_the_topics(
        ros_context, add_node, wait_until, spin_until) -> None:
    direct, controller = run(ros_context, add_node, wait_until, spin_until, '/direct', True)
    topics, _ = run(ros_context, add_node, wait_until, spin_until, '/topics', False)
    assert sorted(direct) == [k * 1_000_000 for k in range(101)]
    assert direct == topics
    assert controller.controller_state.switched
    counters = controller.counters
    assert (counters['late_estimates'], counters['duplicates'],
            counters['estimate_timeouts']) == (0, 0, 0)
    # Neither the sample nor the estimate reaches the controller through DDS.
    topics_of = {sub.topic_name for sub in controller.subscriptions}
    assert not topics_of & {'/direct/encoder', '/direct/estimator/estimate'}


@pytest.mark.parametrize('ready', [1.0, 0.0, 0.5, 0.49, math.nan, math.inf],
                         ids=['ready', 'not-ready', 'half', 'below-half', 'nan', 'inf'])
def test_the_direct_estimate_reads_as_the_message(ready) -> None:
    values = tuple(0.25 * (i + 1) - 1.0 for i in range(len(ESTIMATE_CHANNELS)))
    values = tuple(ready if name == 'ready' else value
                   for name, value in zip(ESTIMATE_CHANNELS, values))
    message = estimate_from_message(
        JointState(name=list(ESTIMATE_CHANNELS), position=list(values)))
    direct = estimate_sample(values)
    assert direct.ready == message.ready
    np.testing.assert_array_equal(astuple(direct), astuple(message))


def test_connect_refuses_nodes_on_different_encoders(ros_context, add_node) -> None:
    estimator = add_node(EstimatorNode(context=ros_context, namespace='/a'), spin=False)
    controller = add_node(ControllerNode(context=ros_context, namespace='/b'), spin=False)
    with pytest.raises(ValueError, match='does not subscribe to /b/encoder'):
        connect(estimator, controller)


@pytest.mark.parametrize(('samples', 'skipped'), [(6, 0), (30, 9)],
                         ids=['within-the-span', 'beyond-the-span'])
def test_a_queue_of_samples_is_estimated_whole_and_only_its_newest_answered(
        ros_context, executor, add_node, wait_until, spin_until, samples, skipped) -> None:
    """A loop that fell behind: the estimator takes every queued sample, one command goes out.

    The samples are published before the loop's nodes spin, so all of them wait in the
    estimator's encoder queue when its first callback runs (Fast DDS hands a sample to a
    reader of the same process within the publish). Of 30 samples 1 ms apart, the 9 stamped
    more than CATCH_UP_SPAN_NS (20 ms) before the newest are skipped.
    """
    assert CATCH_UP_SPAN_NS == 20_000_000
    probe = add_node(Node('probe', namespace='/queue', context=ros_context))
    commands: Dict[int, Tuple[float, ...]] = {}
    done = Future()

    def on_command(msg: JointState) -> None:
        commands[stamp_ns(msg)] = tuple(msg.effort)
        if not done.done():
            done.set_result(True)

    probe.create_subscription(JointState, 'voltage_command', on_command, SAMPLE_QOS)
    encoder = probe.create_publisher(JointState, 'encoder', SAMPLE_QOS)
    estimator, controller = build_loop(
        {'context': ros_context, 'namespace': '/queue', 'parameter_overrides': [
            Parameter('voltage_source', value='effort')]},
        {'context': ros_context, 'namespace': '/queue', 'parameter_overrides': [
            Parameter('estimate_timeout', value=LOCKSTEP_ESTIMATE_TIMEOUT)]})
    add_node(estimator, spin=False)
    add_node(controller, spin=False)
    wait_until(lambda: encoder.get_subscription_count() > 0, 'the estimator matched')
    for k in range(samples):
        encoder.publish(joint_state(k * 1_000_000, position=[0.0], effort=[0.0]))
    executor.add_node(estimator)
    executor.add_node(controller)
    spin_until(done, 'a command')
    taken = samples - skipped
    wait_until(lambda: controller.counters['samples'] == taken, 'every sample kept')
    newest = (samples - 1) * 1_000_000
    assert sorted(commands) == [newest]
    counters = controller.counters
    assert (counters['commands'], counters['superseded'], counters['estimates'],
            counters['skipped']) == (1, taken - 1, taken, skipped)
    assert counters['estimate_timeouts'] == 0
