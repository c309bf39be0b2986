"""In-process tests of ControllerNode and its settings, and of its executable's exit code.

The closed-loop runs put the real motor_sim, estimator and controller nodes in one
SingleThreadedExecutor in lock-step; the other tests inject encoder samples and estimates one
at a time and wait for each answer (a Future completed by the command callback), then compare
every command with the pure ``AdaptivePD`` fed the same inputs, bit for bit. Waits end on
Futures or predicates; their timeouts only bound a hang. The one wall-time behaviour, the
estimate timeout, is exercised with a timeout short enough that the run stays brief, and
asserted only through what it causes (every sample answered, every answer counted as a
timeout), never through how long anything took.

The fixtures are those of ``dc_motor_sim/test/conftest.py`` (kept in this module, which owns
no conftest.py).
"""

from __future__ import annotations

import math
from pathlib import Path
import subprocess
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple, TypeVar
import uuid

from adaptive_pd import AdaptivePD, AdaptivePDParameters
from adaptive_pd.estimate_message import estimate_from_message, EstimateSample
from adaptive_pd.node import ControllerNode, STATE_CHANNELS
from adaptive_pd.settings import ControllerSettings, PARAMETERS
from algebraic_estimator.node import EstimatorNode
from ament_index_python.packages import get_package_prefix
from dc_motor_common.parameter_files import node_parameters
from dc_motor_common.ros_common import DIAGNOSTICS_QOS, EVENTS_QOS, SAMPLE_QOS
from dc_motor_sim import MotorParameters
from dc_motor_sim.node import MotorSimNode
from dc_motor_testing import stamp_ns
from diagnostic_msgs.msg import DiagnosticArray
import pytest
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'controller.yaml'
NS_PER_S = 1_000_000_000
PERIOD_NS = 1_000_000  # 1 kHz, the motor sim's default
NodeT = TypeVar('NodeT', bound=Node)

# Helpers ----------------------------------------------------------------------------------


def stamped(msg: JointState, stamp: int) -> JointState:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, NS_PER_S)
    return msg


def estimate_message(stamp: int, **values: float) -> JointState:
    return stamped(JointState(name=list(values), position=[float(v) for v in values.values()]),
                   stamp)


def unique_namespace(prefix: str) -> str:
    return f'/{prefix}_{uuid.uuid4().hex[:8]}'


def overrides(values: Dict[str, object]) -> List[Parameter]:
    return [Parameter(name, value=value) for name, value in values.items()]


def publisher_of(node: Node, topic: str):
    name = node.resolve_topic_name(topic)
    return next(p for p in node.publishers if p.topic_name == name)


class Probe(Node):
    """Records the controller's output (and the loop's samples); Futures on chosen answers."""

    def __init__(self, controller_name: str, **kwargs: Any) -> None:
        super().__init__('test_probe', **kwargs)
        self.controller_name = controller_name
        self.commands: List[Tuple[int, Tuple[str, ...], Tuple[float, ...]]] = []
        self.states: List[Tuple[int, Dict[str, float]]] = []
        self.events: List[str] = []
        self.encoder: List[Tuple[int, Tuple[float, ...]]] = []
        self.estimates: Dict[int, JointState] = {}
        self.waiting: Dict[Tuple[int, int], Future] = {}
        self.diagnostics_future: Optional[Future] = None
        self.diagnostics_commands = ''
        self.state_waiting: Dict[int, Future] = {}
        self.create_subscription(JointState, 'voltage_command', self.command_cb, SAMPLE_QOS)
        self.create_subscription(JointState, 'controller/state', self.state_cb, SAMPLE_QOS)
        self.create_subscription(String, 'controller/events', self.event_cb, EVENTS_QOS)
        self.create_subscription(
            DiagnosticArray, '/diagnostics', self.diagnostics_cb, DIAGNOSTICS_QOS)

    def record_loop(self) -> None:
        """Also record the estimates; then encoder last (a lock-step sim starts on it)."""
        self.create_subscription(
            JointState, 'estimator/estimate',
            lambda msg: self.estimates.setdefault(stamp_ns(msg), msg), SAMPLE_QOS)
        self.create_subscription(
            JointState, 'encoder',
            lambda msg: self.encoder.append((stamp_ns(msg), tuple(msg.position))), SAMPLE_QOS)

    def expect_command(self, stamp: int, nth: int = 1) -> Future:
        """Future of the nth command stamped ``stamp`` (1 = the first)."""
        future = Future()
        if self.count(stamp) >= nth:
            future.set_result(True)
        else:
            self.waiting[(stamp, nth)] = future
        return future

    def expect_diagnostics(self, commands: int) -> Future:
        """Future of the controller's status once it counts ``commands`` commands.

        A status the 1 Hz timer published before the last command may still be queued; the
        status asked for is the first that reports the count the controller has now.
        """
        self.diagnostics_future = Future()
        self.diagnostics_commands = str(commands)
        return self.diagnostics_future

    def expect_state(self, stamp: int) -> Future:
        """Future of the ~/state message stamped ``stamp`` (published after its command)."""
        future = Future()
        if any(s == stamp for s, _ in self.states):
            future.set_result(True)
        else:
            self.state_waiting[stamp] = future
        return future

    def count(self, stamp: int) -> int:
        return sum(1 for s, _, _ in self.commands if s == stamp)

    def command_cb(self, msg: JointState) -> None:
        stamp = stamp_ns(msg)
        self.commands.append((stamp, tuple(msg.name), tuple(msg.effort)))
        future = self.waiting.pop((stamp, self.count(stamp)), None)
        if future is not None:
            future.set_result(True)

    def state_cb(self, msg: JointState) -> None:
        self.states.append((stamp_ns(msg), dict(zip(msg.name, msg.position))))
        future = self.state_waiting.pop(self.states[-1][0], None)
        if future is not None:
            future.set_result(True)

    def event_cb(self, msg: String) -> None:
        self.events.append(msg.data)

    def diagnostics_cb(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == self.controller_name and self.diagnostics_future is not None:
                values = {kv.key: kv.value for kv in status.values}
                if values.get('commands') != self.diagnostics_commands:
                    continue
                self.diagnostics_future.set_result((status.level[0], status.message, values))
                self.diagnostics_future = None

    def voltages(self) -> Dict[int, float]:
        """Return the voltage of each stamp; assert that repeats of a stamp are identical."""
        answers: Dict[int, float] = {}
        for stamp, _, effort in self.commands:
            assert len(effort) == 1
            assert answers.setdefault(stamp, effort[0]) == effort[0], stamp
        return answers


def assert_commands_valid(probe: Probe, joint_name: str = 'motor', limit: float = 10.0) -> None:
    for stamp, names, effort in probe.commands:
        assert names == (joint_name,), stamp
        assert len(effort) == 1 and math.isfinite(effort[0]), (stamp, effort)
        assert abs(effort[0]) <= limit, (stamp, effort)
    for stamp, values in probe.states:
        assert set(values) == set(STATE_CHANNELS)
        assert all(math.isfinite(value) for value in values.values()), stamp


def diagnostics_of(controller: ControllerNode, probe: Probe, spin_until) -> Tuple[int, str,
                                                                                  Dict[str, str]]:
    future = probe.expect_diagnostics(controller.counters['commands'])
    controller.publish_diagnostics()
    spin_until(future, 'the diagnostics of the controller')
    return future.result()


# Settings ---------------------------------------------------------------------------------


def test_one_parameter_per_field_of_the_law() -> None:
    names = [spec.name for spec in PARAMETERS]
    assert len(names) == len(set(names))
    assert set(AdaptivePDParameters.__dataclass_fields__) <= set(names)
    numbers = ControllerSettings().parameter_values()
    for item in PARAMETERS:
        assert item.spec.description, item.name
        if isinstance(numbers[item.name], float):
            assert item.spec.unit and item.spec.text.endswith(f'[{item.spec.unit}]'), item.name


def test_defaults_are_the_papers() -> None:
    settings = ControllerSettings()
    law = settings.law
    assert (law.a, law.A0, law.B0, law.voltage_limit) == (10.0, 1.0, 1.0, 10.0)
    reference = settings.reference
    assert (reference.start, reference.end, reference.start_time, reference.duration) == (
        0.2, 1.2, 0.0, 1.0)
    assert settings.estimate_timeout == 0.05
    assert [spec.name for spec in PARAMETERS] == list(settings.parameter_values())


def test_config_file_is_valid_and_matches_defaults() -> None:
    values = node_parameters([CONFIG], '/controller')  # flat names, as rcl applies them
    assert set(values) <= {spec.name for spec in PARAMETERS}
    defaults = ControllerSettings().parameter_values()
    for name, value in values.items():
        assert type(value) is type(defaults[name]), name  # ROS types are strict
    assert ControllerSettings.from_parameters(values) == ControllerSettings()
    paper = {'a': 10.0, 'A0': 1.0, 'B0': 1.0, 'reference.start': 0.2, 'reference.end': 1.2,
             'reference.start_time': 0.0, 'reference.duration': 1.0}
    assert {name: values[name] for name in paper} == paper


@pytest.mark.parametrize(('values', 'match'), [
    ({'a': 0.0}, r'^a: '),
    ({'a': 0.4}, r'^a: .*B0/2'),
    ({'A0': -1.0}, r'^A0: '),
    ({'B0': math.nan}, r'^B0: '),
    ({'voltage_limit': 0.0}, r'^voltage_limit: '),
    ({'velocity_band': -0.1}, r'^velocity_band: '),
    ({'command_band': math.inf}, r'^command_band: '),
    ({'compensation': 1}, r'^compensation = 1 has the wrong type'),
    ({'reference.duration': 0.0}, r'^reference\.duration: '),
    ({'reference.start': math.nan}, r'^reference\.start: '),
    ({'estimate_timeout': 0.0}, r'^estimate_timeout = 0\.0 is out of range'),
    ({'time_restart_threshold': -1.0}, r'^time_restart_threshold'),
    ({'joint_name': ''}, r'^joint_name'),
    ({'a': 1.0, 'B0': 3.0}, r'^a, B0: a = 1\.0 1/s must be > B0/2'),
], ids=['a-zero', 'a-below-B0-half', 'A0-negative', 'B0-nan', 'limit-zero', 'band-negative',
        'band-inf', 'compensation-int', 'duration-zero', 'start-nan', 'timeout-zero',
        'threshold-negative', 'joint-empty', 'a-B0-combined'])
def test_invalid_setting_names_the_parameter(values: Dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ControllerSettings.from_parameters(values)


def test_a_change_valid_only_in_combination_is_accepted() -> None:
    # a = 0.4 is below B0/2 for the default B0 = 1, but fine together with B0 = 0.
    settings = ControllerSettings.from_parameters({'a': 0.4, 'B0': 0.0})
    assert (settings.law.a, settings.law.B0) == (0.4, 0.0)


def test_estimate_message_conversion() -> None:
    full = estimate_from_message(estimate_message(
        0, A=61.0, B=15.0, mu=34.0, velocity=1.5, acceleration=-2.0, ready=1.0, A_std=0.1,
        noise_std=1e-3, velocity_std=0.2, position=0.7, position_std=1e-4))
    assert full == EstimateSample(A=61.0, B=15.0, mu=34.0, velocity=1.5, acceleration=-2.0,
                                  ready=True, noise_std=1e-3, velocity_std=0.2, position=0.7,
                                  position_std=1e-4, A_std=0.1)
    partial = estimate_from_message(estimate_message(0, A=61.0, ready=math.nan))
    assert partial.A == 61.0 and not partial.ready
    missing = (partial.B, partial.mu, partial.velocity, partial.noise_std, partial.velocity_std,
               partial.position, partial.position_std, partial.A_std)
    assert all(math.isnan(value) for value in missing)
    # A name without a value counts as missing.
    short = estimate_from_message(stamped(JointState(name=['A', 'ready'], position=[3.0]), 0))
    assert short.A == 3.0 and not short.ready


# Parameters of the node -------------------------------------------------------------------


def test_parameter_descriptors(ros_context, add_node) -> None:
    node = add_node(ControllerNode(context=ros_context), spin=False)
    descriptors = {d.name: d for d in node.describe_parameters([s.name for s in PARAMETERS])}
    assert {name for name, d in descriptors.items() if not d.read_only} == {'estimate_timeout'}
    assert all(d.description for d in descriptors.values())
    assert '[1/s]' in descriptors['a'].description
    assert '[s]' in descriptors['estimate_timeout'].description
    assert descriptors['a'].floating_point_range[0].from_value == 0.0
    for spec in PARAMETERS:
        assert node.get_parameter(spec.name).value == ControllerSettings().parameter_values()[
            spec.name]


@pytest.mark.parametrize(('parameter', 'reason'), [
    (Parameter('estimate_timeout', value=0.0), 'out of range'),
    (Parameter('estimate_timeout', value=math.nan), 'estimate_timeout'),
    (Parameter('a', value=20.0), 'read-only'),
    (Parameter('reference.end', value=2.0), 'read-only'),
    (Parameter('joint_name', value='other'), 'read-only'),
], ids=['timeout-zero', 'timeout-nan', 'a', 'reference', 'joint_name'])
def test_invalid_runtime_change_is_rejected_with_reason(
        ros_context, add_node, parameter: Parameter, reason: str) -> None:
    node = add_node(ControllerNode(context=ros_context), spin=False)
    before = node.get_parameter(parameter.name).value
    result = node.set_parameters([parameter])[0]
    assert not result.successful
    assert reason in result.reason
    assert node.get_parameter(parameter.name).value == before


def test_estimate_timeout_may_change_at_run_time(ros_context, add_node) -> None:
    node = add_node(ControllerNode(context=ros_context), spin=False)
    assert node.set_parameters([Parameter('estimate_timeout', value=0.2)])[0].successful
    assert node.settings.estimate_timeout == 0.2


@pytest.mark.parametrize(('parameter', 'error', 'match'), [
    (Parameter('a', value=0.4), ValueError, '^a: '),
    (Parameter('joint_name', value=''), ValueError, '^joint_name'),
    (Parameter('A0', value=-1.0), ParameterException, 'A0'),
    (Parameter('a', value=10), ParameterException, 'a'),
], ids=['a-below-B0-half', 'joint-empty', 'A0-out-of-range', 'int-for-double'])
def test_invalid_startup_parameter_raises(ros_context, parameter: Parameter, error: type,
                                          match: str) -> None:
    with pytest.raises(error, match=match):
        ControllerNode(context=ros_context, parameter_overrides=[parameter])


@pytest.mark.parametrize(('argument', 'parameter'), [
    ('a:=0.4', 'a'),
    ('A0:=-1.0', 'A0'),
    ('reference.duration:=0.0', 'reference.duration'),
    ('estimate_timeout:=0.0', 'estimate_timeout'),
], ids=['rejected-by-core', 'out-of-range', 'reference', 'timeout'])
def test_executable_exits_2_on_an_invalid_parameter(argument: str, parameter: str) -> None:
    executable = Path(get_package_prefix('adaptive_pd')) / 'lib' / 'adaptive_pd' / \
        'controller'  # where ros2 run finds it
    result = subprocess.run(
        [str(executable), '--ros-args', '-r', f'__node:=controller_{uuid.uuid4().hex[:8]}',
         '-p', argument], capture_output=True, text=True, timeout=60,
        stdin=subprocess.DEVNULL)
    assert result.returncode == 2, result.stderr
    message = result.stderr.split('controller: invalid parameter:', 1)
    assert len(message) == 2, result.stderr
    assert parameter in message[1]
    assert 'Traceback' not in result.stderr


# Closed loop ------------------------------------------------------------------------------


def replay(probe: Probe, settings: ControllerSettings = ControllerSettings()
           ) -> Dict[int, float]:
    """Voltages of the pure law fed the recorded samples and estimates of a lock-step run."""
    law = settings.make_controller()
    voltages = {}
    for stamp, position in probe.encoder:
        if stamp in voltages:
            continue  # a resend
        estimate = probe.estimates.get(stamp)
        voltages[stamp] = law.update(
            stamp / NS_PER_S, position[0],
            None if estimate is None else estimate_from_message(estimate))
    return voltages


def test_closed_loop_switches_once_and_answers_every_sample_once(
        ros_context, add_node, wait_until, spin_until) -> None:
    namespace = unique_namespace('loop')
    final_stamp = 300 * PERIOD_NS
    sim = add_node(MotorSimNode(context=ros_context, namespace=namespace, parameter_overrides=[
        Parameter('duration', value=final_stamp / NS_PER_S),
        Parameter('lockstep.wait_for_subscribers', value=3),  # estimator, controller, probe
        Parameter('lockstep.resend_period', value=60.0)]))
    estimator = add_node(EstimatorNode(context=ros_context, namespace=namespace))
    # A timeout no healthy run reaches: a timeout here would make the law fall back and
    # switch twice, and this test is about the loop, not the timeout.
    controller = add_node(ControllerNode(
        context=ros_context, namespace=namespace,
        parameter_overrides=[Parameter('estimate_timeout', value=60.0)]))
    probe = add_node(Probe(controller.get_fully_qualified_name(), context=ros_context,
                           namespace=namespace))
    last = probe.expect_command(final_stamp)
    last_state = probe.expect_state(final_stamp)
    wait_until(lambda: (publisher_of(controller, 'voltage_command').get_subscription_count() >= 2
                        and publisher_of(controller, '~/state').get_subscription_count() >= 1
                        and publisher_of(controller, '~/events').get_subscription_count() >= 1
                        and publisher_of(estimator, '~/estimate').get_subscription_count() >= 1
                        and publisher_of(sim, 'applied_voltage').get_subscription_count() >= 1
                        and publisher_of(sim, 'encoder').get_subscription_count() >= 2),
               'the loop to match')
    probe.record_loop()
    spin_until(last, 'the command answering the final sample')
    spin_until(last_state, 'the state of the final sample')
    # The probe's own copies of the final sample and estimate may come after the command.
    wait_until(lambda: (any(stamp == final_stamp for stamp, _ in probe.encoder)
                        and final_stamp in probe.estimates), "the probe's final sample")

    stamps = [k * PERIOD_NS for k in range(301)]
    assert [stamp for stamp, _ in probe.encoder] == stamps
    assert sorted(stamp for stamp, _, _ in probe.commands) == stamps  # one per sample
    assert [stamp for stamp, _ in probe.states] == stamps
    assert_commands_valid(probe)
    assert probe.voltages() == replay(probe)  # bit for bit

    switched = [event for event in probe.events if 'mode=identified' in event]
    assert len(switched) == 1, probe.events
    assert 'switch_count=1' in switched[0] and ': switched: ' in switched[0]
    assert probe.events[0].startswith('stamp=start mode=initial switch_count=0')
    assert probe.states[-1][1]['switched'] == 1.0
    assert probe.states[-1][1]['compensation_on'] == 1.0
    assert max(values['switch_count'] for _, values in probe.states) == 1.0

    counters = controller.counters
    assert counters['samples'] == counters['commands'] == 301
    assert counters['estimate_timeouts'] == 0 and counters['late_estimates'] == 0
    level, message, values = diagnostics_of(controller, probe, spin_until)
    assert (level, values['switch_count'], values['mode']) == (0, '1', 'identified')
    assert values['reason'].startswith(('switched: ', 'refined: '))  # refinements follow
    assert values['commands'] == '301' and values['estimate_timeouts'] == '0'


def test_without_an_estimator_every_sample_is_answered_after_the_timeout(
        ros_context, add_node, wait_until, spin_until) -> None:
    namespace = unique_namespace('alone')
    final_stamp = 20 * PERIOD_NS
    sim = add_node(MotorSimNode(context=ros_context, namespace=namespace, parameter_overrides=[
        Parameter('duration', value=final_stamp / NS_PER_S),
        Parameter('lockstep.wait_for_subscribers', value=2),  # controller, probe
        Parameter('lockstep.resend_period', value=60.0)]))
    controller = add_node(ControllerNode(
        context=ros_context, namespace=namespace,
        parameter_overrides=[Parameter('estimate_timeout', value=0.01)]))
    probe = add_node(Probe(controller.get_fully_qualified_name(), context=ros_context,
                           namespace=namespace))
    last = probe.expect_command(final_stamp)
    last_state = probe.expect_state(final_stamp)
    wait_until(lambda: (publisher_of(controller, 'voltage_command').get_subscription_count() >= 2
                        and publisher_of(controller, '~/state').get_subscription_count() >= 1
                        and publisher_of(controller, '~/events').get_subscription_count() >= 1
                        and publisher_of(sim, 'encoder').get_subscription_count() >= 1),
               'the loop to match')
    probe.record_loop()
    spin_until(last, 'the command answering the final sample')
    spin_until(last_state, 'the state of the final sample')
    wait_until(lambda: any(stamp == final_stamp for stamp, _ in probe.encoder),
               "the probe's final sample")

    stamps = [k * PERIOD_NS for k in range(21)]
    assert sorted(stamp for stamp, _, _ in probe.commands) == stamps
    assert_commands_valid(probe)
    assert probe.estimates == {}
    assert probe.voltages() == replay(probe)  # the law without estimates: initial gains
    assert all(values['switched'] == 0.0 and values['estimate_used'] == 0.0
               for _, values in probe.states)
    assert not any('mode=identified' in event for event in probe.events)
    counters = controller.counters
    assert counters['estimate_timeouts'] == 21
    level, message, values = diagnostics_of(controller, probe, spin_until)
    assert level == 2 and message.startswith('no estimate')  # ERROR: no estimator
    assert values['switch_count'] == '0' and values['mode'] == 'initial'
    assert 'no estimate within 0.01 s' in values['reason']


# Injected input ---------------------------------------------------------------------------


class Injector(Node):
    """Publishes encoder samples and estimates as a test script dictates."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('test_injector', **kwargs)
        self.encoder = self.create_publisher(JointState, 'encoder', SAMPLE_QOS)
        self.estimate = self.create_publisher(JointState, 'estimator/estimate', SAMPLE_QOS)

    def sample(self, stamp: int, position: Sequence[float]) -> None:
        self.encoder.publish(stamped(JointState(name=['motor'], position=list(position)),
                                     stamp))

    def estimate_of(self, stamp: int, **values: float) -> None:
        self.estimate.publish(estimate_message(stamp, **values))


@pytest.fixture
def injected(ros_context, add_node, wait_until, spin_until):
    """Make a controller, an injector and a probe in a fresh namespace, all matched."""

    def make(values: Optional[Dict[str, object]] = None):
        namespace = unique_namespace('inject')
        controller = add_node(ControllerNode(
            context=ros_context, namespace=namespace,
            parameter_overrides=overrides(values or {})))
        injector = add_node(Injector(context=ros_context, namespace=namespace))
        probe = add_node(Probe(controller.get_fully_qualified_name(), context=ros_context,
                               namespace=namespace))
        wait_until(lambda: (injector.encoder.get_subscription_count() > 0
                            and injector.estimate.get_subscription_count() > 0
                            and publisher_of(controller, 'voltage_command')
                            .get_subscription_count() > 0
                            and publisher_of(controller, '~/state').get_subscription_count() > 0
                            and publisher_of(controller, '~/events').get_subscription_count() > 0
                            and publisher_of(controller, '/diagnostics')
                            .get_subscription_count() > 0),
                   'the controller, injector and probe to match')
        return controller, injector, probe

    return make


IDENTIFIED = {'A': 61.13, 'B': 15.15, 'mu': 34.74, 'velocity': 0.1, 'acceleration': 0.0,
              'ready': 1.0}
NOT_READY = {'A': 1.0, 'B': 1.0, 'mu': 0.0, 'velocity': 0.0, 'acceleration': 0.0, 'ready': 0.0}


def test_bad_encoder_samples_are_answered_at_once_with_the_held_command(
        injected, spin_until, wait_until) -> None:
    controller, injector, probe = injected({'estimate_timeout': 3600.0})
    law = AdaptivePD()  # the pure law, fed what the node should feed it
    ms = PERIOD_NS

    def answered(stamp: int, nth: int = 1) -> float:
        future = probe.expect_command(stamp, nth)
        spin_until(future, f'command {nth} of {stamp} ns')
        if nth == 1:  # a repeat publishes no state
            spin_until(probe.expect_state(stamp), f'the state of {stamp} ns')
        return [effort[0] for s, _, effort in probe.commands if s == stamp][nth - 1]

    # Estimate first, then its sample: answered at once from the buffered estimate.
    injector.estimate_of(0, **NOT_READY)
    wait_until(lambda: controller.counters['estimates'] == 1, 'the estimate of sample 0')
    injector.sample(0, [0.0])
    assert answered(0) == law.update(0.0, 0.0, EstimateSample(**NOT_READY))
    # Non-finite and empty samples: answered at once with the held command, no estimate.
    injector.sample(1 * ms, [math.nan])
    assert answered(1 * ms) == law.update(0.001, math.nan, None) == probe.voltages()[0]
    injector.sample(2 * ms, [])
    assert answered(2 * ms) == probe.voltages()[0]
    # Sample first, then its estimate: a ready estimate switches the law.
    injector.sample(3 * ms, [0.01])
    injector.estimate_of(3 * ms, **IDENTIFIED)
    v3 = answered(3 * ms)
    assert v3 == law.update(0.003, 0.01, EstimateSample(**IDENTIFIED))
    assert law.state.switched
    # A resend of sample 3 is answered again with the same command, not recomputed.
    injector.sample(3 * ms, [0.5])
    assert answered(3 * ms, nth=2) == v3
    # A late copy of its estimate is dropped.
    injector.estimate_of(3 * ms, **NOT_READY)
    wait_until(lambda: controller.counters['late_estimates'] == 1, 'the late estimate')
    injector.sample(4 * ms, [math.inf])
    assert answered(4 * ms) == v3 == law.update(0.004, math.inf, None)
    # A ready estimate with a non-finite field: the law falls back.
    broken = dict(IDENTIFIED, A=math.nan)
    injector.estimate_of(5 * ms, **broken)
    wait_until(lambda: controller.counters['estimates'] == 4, 'the estimate of sample 5')
    injector.sample(5 * ms, [0.02])
    assert answered(5 * ms) == law.update(0.005, 0.02, EstimateSample(**broken))
    assert not law.state.switched

    assert_commands_valid(probe)
    assert [stamp for stamp, _, _ in probe.commands] == [0, ms, 2 * ms, 3 * ms, 3 * ms,
                                                         4 * ms, 5 * ms]
    wait_until(lambda: len(probe.events) >= 3, 'the event of the fallback')
    modes = [event.split(' ')[1] for event in probe.events]
    assert modes == ['mode=initial', 'mode=identified', 'mode=initial']
    assert 'fallback: estimate non-finite (A = nan)' in probe.events[-1]
    counters = controller.counters
    assert counters['rejected_non_finite'] == 2 and counters['rejected_malformed'] == 1
    assert counters['duplicates'] == 1 and counters['estimate_timeouts'] == 0
    level, message, values = diagnostics_of(controller, probe, spin_until)
    assert level == 1 and 'rejected_non_finite +2' in message  # WARN
    assert values['switch_count'] == '1' and values['mode'] == 'initial'

    # The mode history is latched: a late subscriber still gets it.
    history: List[str] = []
    complete = Future()

    def late_cb(msg: String) -> None:
        history.append(msg.data)
        if len(history) == 3:
            complete.set_result(True)

    probe.create_subscription(String, 'controller/events', late_cb, EVENTS_QOS)
    spin_until(complete, 'the latched history of ~/events')
    assert history == probe.events


def test_a_timed_out_sample_is_answered_with_the_initial_gains(
        injected, spin_until, wait_until) -> None:
    # The wall timer never fires within this test: the timeout is driven by process_timeouts.
    controller, injector, probe = injected({'estimate_timeout': 3600.0})
    law = AdaptivePD()
    injector.estimate_of(0, **IDENTIFIED)
    injector.sample(0, [0.0])
    spin_until(probe.expect_command(0), 'the command of sample 0')
    assert law.update(0.0, 0.0, EstimateSample(**IDENTIFIED)) == probe.voltages()[0]

    injector.sample(PERIOD_NS, [0.001])
    wait_until(lambda: controller.counters['samples'] == 2, 'sample 1 to be taken')
    controller.process_timeouts(time.monotonic_ns())
    assert controller.counters['commands'] == 1  # still waiting for its estimate
    controller.process_timeouts(time.monotonic_ns() + 3601 * NS_PER_S)
    spin_until(probe.expect_command(PERIOD_NS), 'the command of sample 1')
    spin_until(probe.expect_state(PERIOD_NS), 'the state of sample 1')
    wait_until(lambda: len(probe.events) >= 3, 'the event of the fallback')
    law.mark_stale('no estimate within 3600 s')
    assert probe.voltages()[PERIOD_NS] == law.update(0.001, 0.001, None)
    assert controller.counters['estimate_timeouts'] == 1
    assert probe.states[-1][1]['switched'] == 0.0
    assert probe.states[-1][1]['estimate_used'] == 0.0
    assert 'fallback: stale estimate (no estimate within 3600 s)' in probe.events[-1]

    # Its estimate, when it finally comes, is dropped: sample 1 has its one answer.
    injector.estimate_of(PERIOD_NS, **IDENTIFIED)
    wait_until(lambda: controller.counters['late_estimates'] == 1, 'the late estimate')
    assert probe.count(PERIOD_NS) == 1


def test_time_reversal_restarts_the_controller(injected, spin_until, wait_until) -> None:
    controller, injector, probe = injected({'estimate_timeout': 3600.0})
    start = 100 * PERIOD_NS
    for k in range(3):
        injector.estimate_of(start + k * PERIOD_NS, **IDENTIFIED)
        injector.sample(start + k * PERIOD_NS, [0.01 * k])
        spin_until(probe.expect_command(start + k * PERIOD_NS), f'command {k}')
    assert controller.controller_state.switched

    # A restarted simulator: stamp 0 again, with a not-ready estimator.
    injector.estimate_of(0, **NOT_READY)
    wait_until(lambda: controller.counters['estimates'] == 4, 'the new estimate')
    injector.sample(0, [0.0])
    spin_until(probe.expect_command(0), 'the command of the new sample 0')
    wait_until(lambda: len(probe.events) >= 3, 'the event of the restart')
    fresh = AdaptivePD()
    assert probe.voltages()[0] == fresh.update(0.0, 0.0, EstimateSample(**NOT_READY))
    state = controller.controller_state
    assert not state.switched and state.switch_count == 0
    assert 'cause=restart' in probe.events[-1] and 'mode=initial' in probe.events[-1]
    assert controller.counters['time_reversals'] == 1

    # A small step back is an out-of-order sample: answered once with the held command.
    injector.estimate_of(2 * PERIOD_NS, **NOT_READY)
    wait_until(lambda: controller.counters['estimates'] == 5, 'the estimate of sample 2')
    injector.sample(2 * PERIOD_NS, [0.0])
    spin_until(probe.expect_command(2 * PERIOD_NS), 'the command of sample 2')
    injector.sample(PERIOD_NS, [0.5])
    spin_until(probe.expect_command(PERIOD_NS), 'the command of the out-of-order sample')
    held = controller.controller_state.voltage
    assert probe.voltages()[PERIOD_NS] == held
    assert controller.counters['out_of_order'] == 1
    assert_commands_valid(probe)


# Safety -----------------------------------------------------------------------------------

@pytest.mark.parametrize(('fault', 'check', 'reason'), [
    (Parameter('fault.reversed_wiring', value=True), 'sign',
     'the motor turns opposite to the command: A < 0'),
    (Parameter('fault.encoder_frozen_from', value=0.05), 'motion',
     'the encoder does not move'),
], ids=['reversed_wiring', 'dead_encoder'])
def test_a_safety_fault_stops_reports_restarts_the_estimator_and_clears(
        ros_context, add_node, wait_until, spin_until, fault: Parameter, check: str,
        reason: str) -> None:
    namespace = unique_namespace('safety')
    final_stamp = 200 * PERIOD_NS
    sim = add_node(MotorSimNode(context=ros_context, namespace=namespace, parameter_overrides=[
        Parameter('duration', value=final_stamp / NS_PER_S), fault,
        Parameter('lockstep.wait_for_subscribers', value=3),
        Parameter('lockstep.resend_period', value=60.0)]))
    estimator = add_node(EstimatorNode(context=ros_context, namespace=namespace))
    controller = add_node(ControllerNode(
        context=ros_context, namespace=namespace,
        parameter_overrides=[Parameter('estimate_timeout', value=60.0)]))
    probe = add_node(Probe(controller.get_fully_qualified_name(), context=ros_context,
                           namespace=namespace))
    client = probe.create_client(Trigger, 'controller/clear_fault')
    last = probe.expect_command(final_stamp)
    wait_until(lambda: (publisher_of(controller, 'voltage_command').get_subscription_count() >= 2
                        and publisher_of(controller, '~/events').get_subscription_count() >= 1
                        and publisher_of(estimator, '~/estimate').get_subscription_count() >= 1
                        and publisher_of(sim, 'encoder').get_subscription_count() >= 2
                        and client.service_is_ready()
                        and controller._estimator_restart.service_is_ready()),
               'the loop to match')
    probe.record_loop()
    spin_until(last, 'the command answering the final sample')
    wait_until(lambda: final_stamp in probe.estimates, "the probe's final estimate")

    faults = [event for event in probe.events if f'fault={check}' in event]
    assert len(faults) == 1, probe.events
    assert reason in faults[0]
    fault_stamp = int(round(float(faults[0].split()[0].split('=')[1]) * NS_PER_S))
    # 0 V from the fault on, after the brake of a sign fault.
    brake_ns = round(dict(controller._controller.fault.values).get('brake_time', 0.0) * NS_PER_S)
    voltages = probe.voltages()
    assert all(voltages[stamp] == 0.0 for stamp in voltages if stamp >= fault_stamp + brake_ns)
    if check == 'sign':
        assert fault_stamp + brake_ns <= 50 * PERIOD_NS  # within 50 ms of the start
    # The estimator was restarted: it is not ready at the end.
    assert estimate_from_message(probe.estimates[final_stamp]).ready is False
    level, message, values = diagnostics_of(controller, probe, spin_until)
    assert level == 2 and message.startswith(f'safety fault ({check})')
    assert reason in values['fault']
    # ~/clear_fault clears it: the law starts over.
    response = client.call_async(Trigger.Request())
    spin_until(response, 'the answer of ~/clear_fault')
    assert response.result().success and response.result().message.startswith('cleared: ')
    assert controller._controller.fault is None
    level, message, _ = diagnostics_of(controller, probe, spin_until)
    assert level != 2 or not message.startswith('safety fault')


def run_loop(ros_context, add_node, wait_until, spin_until, samples: int,
             sim_parameters: Sequence[Parameter] = (),
             controller_parameters: Sequence[Parameter] = (),
             period_ns: int = PERIOD_NS) -> Tuple[Probe, ControllerNode]:
    """Run motor_sim, the estimator (defaults) and the controller in lock step; record all."""
    namespace = unique_namespace('loop')
    final_stamp = samples * period_ns
    sim = add_node(MotorSimNode(context=ros_context, namespace=namespace, parameter_overrides=[
        Parameter('sample_time', value=period_ns / NS_PER_S),
        Parameter('duration', value=final_stamp / NS_PER_S),
        Parameter('lockstep.wait_for_subscribers', value=3),
        Parameter('lockstep.resend_period', value=60.0), *sim_parameters]))
    estimator = add_node(EstimatorNode(context=ros_context, namespace=namespace))
    controller = add_node(ControllerNode(
        context=ros_context, namespace=namespace, parameter_overrides=[
            Parameter('estimate_timeout', value=60.0), *controller_parameters]))
    probe = add_node(Probe(controller.get_fully_qualified_name(), context=ros_context,
                           namespace=namespace))
    last = probe.expect_command(final_stamp)
    wait_until(lambda: (publisher_of(controller, 'voltage_command').get_subscription_count() >= 2
                        and publisher_of(controller, '~/events').get_subscription_count() >= 1
                        and publisher_of(estimator, '~/estimate').get_subscription_count() >= 1
                        and publisher_of(sim, 'encoder').get_subscription_count() >= 2),
               'the loop to match')
    probe.record_loop()
    spin_until(last, 'the command answering the final sample')
    wait_until(lambda: final_stamp in probe.estimates, "the probe's final estimate")
    return probe, controller


def test_a_200_hz_driver_with_the_defaults_identifies_and_switches(
        ros_context, add_node, wait_until, spin_until) -> None:
    """motor_sim at 5 ms, the estimator and controller at their defaults (period unset)."""
    probe, controller = run_loop(ros_context, add_node, wait_until, spin_until, 150,
                                 period_ns=5_000_000)
    assert probe.voltages() == replay(probe)  # the pure law, bit for bit
    switched = [event for event in probe.events if 'mode=identified' in event]
    assert len(switched) == 1, probe.events
    final = estimate_from_message(probe.estimates[150 * 5_000_000])
    assert final.ready and final.A == pytest.approx(MotorParameters().A, rel=0.02)


def test_reversed_wiring_with_the_adapt_policy_learns_the_sign_and_switches(
        ros_context, add_node, wait_until, spin_until) -> None:
    """sign_policy 'adapt': the node runs the pure law (whose tracking tests/ checks)."""
    adapt = [Parameter('sign_policy', value='adapt')]
    probe, controller = run_loop(ros_context, add_node, wait_until, spin_until, 300,
                                 sim_parameters=[Parameter('fault.reversed_wiring', value=True)],
                                 controller_parameters=adapt)
    settings = ControllerSettings.from_parameters({'sign_policy': 'adapt'})
    assert probe.voltages() == replay(probe, settings)  # the pure law, bit for bit
    assert not [event for event in probe.events if 'fault=' in event], probe.events
    state = controller._controller.state
    assert state.plant_sign == -1.0 and state.switched and state.model_A < 0.0
