"""The estimator and the controller against ros2_control conventions, with parameters only.

``FakeRos2Control`` behaves like a ``joint_state_broadcaster`` and a
``forward_command_controller`` on one simulated motor (Table 1 of the paper): it publishes
``joint_states`` with several joints in an order shuffled per message, and takes
``std_msgs/Float64MultiArray`` commands on ``forward_effort_controller/commands``. The nodes
are wired to it by remapping alone (``encoder:=joint_states``,
``voltage_command:=forward_effort_controller/commands``) and parameters (``joint_name``,
``command_type``, ``voltage_source``). Another runs motor_sim with three estimators side by
side, one per voltage source, on the same samples; the last injects stamped commands after
the sample they are the voltage of, and loses one.

Everything runs on the per-test SingleThreadedExecutor of conftest.py; each run waits on
Futures completed by callbacks, never on a timer, and asserts nothing about time. The
estimates are compared bit for bit with the pure core fed the samples the fake recorded.
"""

from __future__ import annotations

import math
import random
from typing import Any, Dict, List, Optional, Sequence, Tuple
import uuid

from adaptive_pd.node import ControllerNode
from algebraic_estimator import EstimatorSettings, StampedEstimator
from algebraic_estimator.estimate_channels import ESTIMATE_CHANNELS, estimate_values
from algebraic_estimator.node import EstimatorNode
from dc_motor_common.ros_common import NS_PER_S, SAMPLE_QOS, time_msg
from dc_motor_sim import DCMotor, MotorParameters
from dc_motor_sim.node import MotorSimNode
from dc_motor_testing import stamp_ns
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_system_default
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.graph

MOTOR = MotorParameters()  # Table 1: A = 61.13, B = 15.15, mu = 34.74, limit 10 V
PERIOD_NS = 1_000_000  # 1 kHz, the default sample_time of both nodes
FINAL_SAMPLE = 300  # 0.3 s, as the closed-loop tests: the loop switches within it
JOINT = 'motor'
# The other joints of the robot, in the broadcaster's message with ours.
OTHER_JOINTS = ('base_yaw', 'wrist', 'gripper')
# The sample before which another broadcaster's message, without our joint, comes in.
FOREIGN_SAMPLE = 40
COMMAND_TOPIC = 'forward_effort_controller/commands'
# The identified A and B after the switch: within 1 % of the truth on noise-free samples.
TOLERANCE = 0.01

Sample = Tuple[int, float, float]  # stamp [ns], position [rad], voltage over the interval [V]


def unique_namespace(prefix: str) -> str:
    return f'/{prefix}_{uuid.uuid4().hex[:8]}'


def overrides(values: Dict[str, object]) -> List[Parameter]:
    return [Parameter(name, value=value) for name, value in values.items()]


def core_run(samples: Sequence[Sample]) -> List[Tuple[int, Tuple[float, ...]]]:
    """(stamp, published values) that the pure core gives for the accepted samples."""
    core = StampedEstimator(EstimatorSettings())
    published = []
    for stamp, position, voltage in samples:
        estimate = core.update(stamp / NS_PER_S, position, voltage)
        if estimate.accepted:
            published.append((stamp, estimate_values(estimate)))
    return published


class FakeRos2Control(Node):
    """A joint_state_broadcaster and a forward_command_controller of one joint, on a motor.

    Parameters
    ----------
    report_effort : bool
        True: the hardware reports the applied voltage as the joint's effort state
        interface. False: it has none, and the broadcaster leaves NaN there (as
        joint_state_broadcaster does for an interface a joint lacks among joints that have it).
    final_sample : int
        The run ends with the command that answers this sample.
    **kwargs
        Forwarded to ``Node``.

    Notes
    -----
    Each update writes the latest command to the motor (clamped at its voltage limit), steps it
    one period and publishes the joints: the motor's position, velocity and effort, and
    arbitrary values for the others, in an order shuffled by a seeded generator. The update
    runs when a command arrives (a controller manager triggered by the command), so that the
    run does not depend on the speed of the machine. As forward_command_controller does, a
    command whose length is not the number of its joints (one) is ignored.
    """

    def __init__(self, report_effort: bool, final_sample: int = FINAL_SAMPLE,
                 **kwargs: Any) -> None:
        super().__init__('fake_ros2_control', **kwargs)
        self.report_effort = report_effort
        self.final_sample = final_sample
        self.motor = DCMotor(MOTOR)
        self.shuffle = random.Random(14)
        self.sample = 0
        self.samples: List[Sample] = []  # stamp, true position, voltage over the interval
        self.commands: List[float] = []  # V, in the order received
        self.ignored_commands = 0
        self.orders: set[Tuple[str, ...]] = set()
        self.done = Future()
        # joint_state_broadcaster and forward_command_controller use the system default QoS.
        self.joint_states = self.create_publisher(
            JointState, 'joint_states', qos_profile_system_default)
        self.command_subscription = self.create_subscription(
            Float64MultiArray, COMMAND_TOPIC, self.on_command, qos_profile_system_default)

    def start(self) -> None:
        """Publish sample 0 (0 V over no interval, as motor_sim)."""
        self.publish_sample(0.0)

    def publish_sample(self, applied_v: float) -> None:
        stamp = self.sample * PERIOD_NS
        self.samples.append((stamp, self.motor.position, applied_v))
        if self.sample == FOREIGN_SAMPLE:
            # Another broadcaster (or a misconfigured one) on the same topic.
            foreign = JointState(name=list(OTHER_JOINTS), position=[0.0, 0.0, 0.0])
            foreign.header.stamp = time_msg(stamp)
            self.joint_states.publish(foreign)
        rows = [(JOINT, self.motor.position, self.motor.velocity,
                 applied_v if self.report_effort else math.nan)]
        rows += [(name, 0.1 * index, 0.0, 0.5 * index)
                 for index, name in enumerate(OTHER_JOINTS, 1)]
        self.shuffle.shuffle(rows)
        msg = JointState(name=[row[0] for row in rows], position=[row[1] for row in rows],
                         velocity=[row[2] for row in rows], effort=[row[3] for row in rows])
        msg.header.stamp = time_msg(stamp)
        self.orders.add(tuple(msg.name))
        self.joint_states.publish(msg)

    def on_command(self, msg: Float64MultiArray) -> None:
        if len(msg.data) != 1:
            self.ignored_commands += 1
            return
        self.commands.append(msg.data[0])
        if self.sample == self.final_sample:
            if not self.done.done():
                self.done.set_result(True)
            return
        applied = self.motor.step(self.motor.saturate(msg.data[0]), PERIOD_NS / NS_PER_S)
        self.sample += 1
        self.publish_sample(applied)


class EstimateRecorder(Node):
    """Records the estimates of the estimators named; completes a Future on each final one."""

    def __init__(self, estimator_names: Sequence[str], **kwargs: Any) -> None:
        super().__init__('test_estimates', **kwargs)
        self.estimates: Dict[str, List[Tuple[int, Tuple[float, ...]]]] = {}
        self.final: Dict[str, Future] = {}
        self.waiting: Dict[Tuple[str, int], Future] = {}
        for name in estimator_names:
            self.estimates[name] = []
            self.final[name] = self.expect(name, FINAL_SAMPLE * PERIOD_NS)
            self.create_subscription(
                JointState, f'{name}/estimate',
                lambda msg, name=name: self.on_estimate(name, msg), SAMPLE_QOS)

    def expect(self, name: str, stamp: int) -> Future:
        """Return a Future completed by the estimate of ``name`` stamped ``stamp`` [ns]."""
        return self.waiting.setdefault((name, stamp), Future())

    def on_estimate(self, name: str, msg: JointState) -> None:
        assert tuple(msg.name) == ESTIMATE_CHANNELS
        stamp = stamp_ns(msg)
        self.estimates[name].append((stamp, tuple(msg.position)))
        future = self.waiting.pop((name, stamp), None)
        if future is not None:
            future.set_result(True)


def ros2_control_graph(ros_context, add_node, wait_until, report_effort: bool,
                       estimator_values: Dict[str, object],
                       controller_values: Optional[Dict[str, object]] = None,
                       final_sample: int = FINAL_SAMPLE
                       ) -> Tuple[FakeRos2Control, EstimatorNode, ControllerNode,
                                  EstimateRecorder]:
    """Make the fake pair, the estimator, the controller and a recorder, and match them."""
    namespace = unique_namespace('ros2_control')
    remap = ['--ros-args', '-r', 'encoder:=joint_states',
             '-r', f'voltage_command:={COMMAND_TOPIC}']
    fake = add_node(FakeRos2Control(report_effort, final_sample, context=ros_context,
                                    namespace=namespace))
    estimator = add_node(EstimatorNode(
        context=ros_context, namespace=namespace, cli_args=remap,
        parameter_overrides=overrides({'joint_name': JOINT, **estimator_values})))
    controller = add_node(ControllerNode(
        context=ros_context, namespace=namespace, cli_args=remap,
        parameter_overrides=overrides({'joint_name': JOINT, 'command_type': 'Float64MultiArray',
                                       **(controller_values or {})})))
    recorder = add_node(EstimateRecorder(['estimator'], context=ros_context,
                                         namespace=namespace))
    wait_until(lambda: (fake.joint_states.get_subscription_count() >= 2
                        and fake.command_subscription.get_publisher_count() >= 1
                        and estimator._estimate_publisher.get_subscription_count() >= 2),
               'the fake pair, the estimator, the controller and the recorder to match')
    if estimator_values.get('voltage_source') == 'command':
        wait_until(lambda: estimator._voltage_subscription.get_publisher_count() >= 1,
                   "the estimator to match the controller's commands")
    return fake, estimator, controller, recorder


@pytest.mark.parametrize(('report_effort', 'estimator_values'), [
    (False, {'voltage_source': 'command', 'command_type': 'Float64MultiArray'}),
    (True, {'voltage_source': 'effort'}),
], ids=['voltage-from-the-command', 'voltage-from-the-effort'])
def test_the_loop_runs_on_joint_state_broadcaster_and_forward_command_controller(
        ros_context, add_node, wait_until, spin_until, capfd, report_effort: bool,
        estimator_values: Dict[str, object]) -> None:
    fake, estimator, controller, recorder = ros2_control_graph(
        ros_context, add_node, wait_until, report_effort, estimator_values)
    fake.start()
    spin_until(fake.done, 'the command answering the final sample')
    spin_until(recorder.final['estimator'], 'the estimate of the final sample')

    # The broadcaster really shuffled the joints, and every sample was answered exactly once
    # with one value (the forward controller ignored none); the foreign message was not.
    assert len(fake.orders) > 1
    assert len(fake.samples) == FINAL_SAMPLE + 1
    assert len(fake.commands) == FINAL_SAMPLE + 1 and fake.ignored_commands == 0
    # The controller clamps at the drive's limit: what it asked is what was applied.
    assert fake.commands[:-1] == [voltage for _, _, voltage in fake.samples[1:]]

    # The estimator saw exactly the joint's position and the voltage over each interval.
    published = recorder.estimates['estimator']
    assert published == core_run(fake.samples)  # bit for bit
    counters = estimator.counters
    assert counters['samples'] == FINAL_SAMPLE + 1
    assert counters['missing_joint'] == 1 and controller.counters['missing_joint'] == 1
    assert counters['commands_missing'] == 0
    assert all(value == 0 for key, value in counters.items()
               if key.startswith('rejected') or key in ('unpaired', 'core_errors'))
    err = capfd.readouterr().err
    assert err.count("has no joint 'motor'") == 2  # once per node

    # ... and the loop identified the motor and switched to the identified gains.
    final = dict(zip(ESTIMATE_CHANNELS, published[-1][1]))
    assert final['ready'] == 1.0
    assert abs(final['A'] - MOTOR.A) <= TOLERANCE * MOTOR.A
    assert abs(final['B'] - MOTOR.B) <= TOLERANCE * MOTOR.B
    assert controller.controller_state.switched


def test_a_joint_without_effort_gives_no_voltage_with_voltage_source_effort(
        ros_context, add_node, wait_until, spin_until) -> None:
    # A broadcaster whose joint has no effort interface leaves NaN there: a non-finite
    # voltage, which the core rejects; the node publishes nothing for such a sample, and the
    # controller answers each one without an estimate once estimate_timeout has passed.
    samples = 10
    fake, estimator, controller, recorder = ros2_control_graph(
        ros_context, add_node, wait_until, False, {'voltage_source': 'effort'},
        {'estimate_timeout': 0.001}, final_sample=samples)
    fake.start()
    spin_until(fake.done, 'the command answering the final sample')
    assert len(fake.commands) == samples + 1
    assert recorder.estimates['estimator'] == []
    assert estimator.counters['rejected_non_finite'] == samples + 1
    assert controller.counters['estimate_timeouts'] == samples + 1


def test_the_three_voltage_sources_give_the_same_estimates_on_motor_sim(
        ros_context, add_node, wait_until, spin_until) -> None:
    # One lock-step run: the encoder carries the voltage as effort, applied_voltage repeats
    # it, and the stamped JointState commands are the same voltages (the controller clamps
    # at the simulator's limit). Each estimator reads one of them.
    namespace = unique_namespace('sources')
    sources = {'estimator': 'effort', 'estimator_split': 'applied_voltage',
               'estimator_command': 'command'}
    estimators = {name: add_node(EstimatorNode(
        name, context=ros_context, namespace=namespace,
        parameter_overrides=overrides({'voltage_source': source})))
        for name, source in sources.items()}
    controller = add_node(ControllerNode(context=ros_context, namespace=namespace))
    recorder = add_node(EstimateRecorder(list(sources), context=ros_context,
                                         namespace=namespace))
    wait_until(lambda: all(node._estimate_publisher.get_subscription_count() >= 1
                           for node in estimators.values())
               and estimators['estimator_command']._voltage_subscription.get_publisher_count()
               >= 1, 'the estimators to match the recorder and the commands')
    # The simulator starts once the encoder has its subscribers (the estimators, the
    # controller) and voltage_command its publisher.
    add_node(MotorSimNode(context=ros_context, namespace=namespace,
                          parameter_overrides=overrides({
                              'duration': FINAL_SAMPLE * PERIOD_NS / NS_PER_S,
                              'lockstep.wait_for_subscribers': len(sources) + 1,
                              # No resends: a resent sample would be a duplicate.
                              'lockstep.resend_period': 60.0})))
    for name in sources:
        spin_until(recorder.final[name], f'the final estimate of {name}')

    effort = recorder.estimates['estimator']
    assert len(effort) == FINAL_SAMPLE + 1
    assert recorder.estimates['estimator_split'] == effort  # bit for bit
    assert recorder.estimates['estimator_command'] == effort
    for node in estimators.values():
        counters = node.counters
        assert counters['samples'] == FINAL_SAMPLE + 1
        assert all(value == 0 for key, value in counters.items()
                   if key.startswith('rejected') or key in ('unpaired', 'core_errors',
                                                            'missing_joint'))
    assert controller.controller_state.switched
    assert dict(zip(ESTIMATE_CHANNELS, effort[-1][1]))['ready'] == 1.0


def test_a_stamped_command_is_waited_for_and_a_lost_one_discards_its_sample(
        ros_context, add_node, wait_until, spin_until) -> None:
    # voltage_source command with JointState commands: sample k takes the command stamped
    # t_{k-1}, also when that command comes after sample k; a sample whose command never
    # comes is discarded after pairing_horizon samples.
    namespace = unique_namespace('command_pairing')
    horizon, count, lost = 5, 60, 40  # the command answering sample 39 never comes
    estimator = add_node(EstimatorNode(
        context=ros_context, namespace=namespace, parameter_overrides=overrides({
            'voltage_source': 'command', 'pairing_horizon': horizon})))
    driver = add_node(Node('test_driver', context=ros_context, namespace=namespace))
    encoder = driver.create_publisher(JointState, 'encoder', SAMPLE_QOS)
    command = driver.create_publisher(JointState, 'voltage_command', SAMPLE_QOS)
    recorder = add_node(EstimateRecorder(['estimator'], context=ros_context,
                                         namespace=namespace))
    wait_until(lambda: (encoder.get_subscription_count() >= 1
                        and command.get_subscription_count() >= 1
                        and estimator._estimate_publisher.get_subscription_count() >= 1),
               'the driver, the estimator and the recorder to match')

    motor = DCMotor(MOTOR)
    samples: List[Sample] = []
    answers: List[JointState] = []  # the command answering each sample
    applied = 0.0
    for k in range(count):
        stamp = k * PERIOD_NS
        samples.append((stamp, motor.position, applied))
        sample = JointState(name=[JOINT], position=[motor.position])
        sample.header.stamp = time_msg(stamp)
        answer = JointState(name=[JOINT], effort=[5.0 + 2.0 * math.sin(20.0 * stamp / NS_PER_S)])
        answer.header.stamp = time_msg(stamp)
        answers.append(answer)
        published = recorder.expect('estimator', stamp)
        if k % 2:
            # The sample first: it waits for the command of the sample before.
            encoder.publish(sample)
            wait_until(lambda: stamp in estimator._waiting, f'sample {k} to wait')
            assert not published.done()
        if k > 0 and k != lost:
            command.publish(answers[k - 1])
        if k % 2 == 0:
            encoder.publish(sample)
        if k != lost:
            spin_until(published, f'the estimate of sample {k}')
        applied = motor.step(answer.effort[0], PERIOD_NS / NS_PER_S)

    assert recorder.estimates['estimator'] == core_run(
        [sample for k, sample in enumerate(samples) if k != lost])  # bit for bit
    counters = estimator.counters
    assert counters['unpaired'] == 1 and counters['samples'] == count - 1
