"""In-process tests of EstimatorNode, and of its executable's handling of bad parameters.

Every run is spun by the per-test SingleThreadedExecutor of conftest.py. The lock-step run
pairs the real motor_sim node with a commander that answers each encoder sample with
5 + 2 sin(20 t) V; what the node publishes is compared with the pure core fed the same
samples, bit for bit. The other tests inject samples on ``encoder`` and ``applied_voltage``
one at a time and wait for the node to have taken each (a Future completed by the estimate
callback, or a predicate on the node's counters), so nothing here depends on the speed of the
machine; the timeouts only bound a hang.
"""

from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path
import subprocess
from typing import Any, Dict, List, Optional, Sequence, Tuple
import uuid

from algebraic_estimator import (
    AlgebraicEstimator, EstimatorSettings, settings, StampedEstimator)
from algebraic_estimator.estimate_channels import ESTIMATE_CHANNELS, estimate_values
from algebraic_estimator.node import (
    DIAGNOSTICS_QOS, EstimatorNode, LATCHED_QOS, SAMPLE_QOS, UNKNOWN_STD)
from algebraic_estimator.settings import CORE_PARAMETERS, PARAMETERS
from ament_index_python.packages import get_package_prefix
from dc_motor_common import joint_io
from dc_motor_sim import DCMotor, MotorParameters
from dc_motor_sim.node import MotorSimNode
from dc_motor_testing import joint_state, stamp_ns
from diagnostic_msgs.msg import DiagnosticArray
import pytest
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
import yaml

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'estimator.yaml'
NS_PER_S = 1_000_000_000
PERIOD_NS = 1_000_000  # 1 kHz
MOTOR = MotorParameters()  # Table 1 of the paper: A = 61.13, B = 15.15, mu = 34.74

Sample = Tuple[int, float, float]  # stamp [ns], position [rad], applied voltage [V]


def paper_voltage(t_s: float) -> float:
    """5 + 2 sin(20 t) V, the open-loop input of docs/background.md."""
    return 5.0 + 2.0 * math.sin(20.0 * t_s)


#: The core's settings once the period of the samples is known.
KNOWN_PERIOD = EstimatorSettings(sample_time=PERIOD_NS / NS_PER_S)


def open_loop_samples(count: int, start_ns: int = 0,
                      period_ns: int = PERIOD_NS) -> List[Sample]:
    """Return samples k = 0..count-1 of the paper's motor from rest under 5 + 2 sin(20 t) V.

    The voltage of sample k is the one held over (t_{k-1}, t_k] (0 V for k = 0), as the
    motor sim publishes it on applied_voltage; the samples are ``period_ns`` apart.
    """
    motor = DCMotor(MOTOR)
    samples: List[Sample] = []
    applied = 0.0
    for k in range(count):
        samples.append((start_ns + k * period_ns, motor.position, applied))
        applied = motor.step(paper_voltage(k * period_ns / NS_PER_S), period_ns / NS_PER_S)
    return samples


def core_run(samples: Sequence[Sample],
             settings: Optional[EstimatorSettings] = None) -> List[Tuple[int, Tuple[float, ...]]]:
    """(stamp, published values) that the pure core gives for the accepted samples."""
    core = StampedEstimator(settings or EstimatorSettings())
    published = []
    for stamp, position, voltage in samples:
        estimate = core.update(stamp / NS_PER_S, position, voltage)
        if estimate.accepted:
            published.append((stamp, estimate_values(estimate)))
    return published


def overrides(values: Dict[str, object]) -> List[Parameter]:
    return [Parameter(name, value=value) for name, value in values.items()]


def unique_namespace(prefix: str) -> str:
    return f'/{prefix}_{uuid.uuid4().hex[:8]}'


class Recorder(Node):
    """Records what the estimator publishes; completes Futures on chosen estimates."""

    def __init__(self, estimator_name: str, **kwargs: Any) -> None:
        super().__init__('test_recorder', **kwargs)
        self.estimator_name = estimator_name
        self.estimates: List[Tuple[int, Tuple[str, ...], Tuple[float, ...]]] = []
        self.ready: List[bool] = []
        self.diagnostics: List[Tuple[int, str, Dict[str, str]]] = []
        self.waiting: Dict[int, Future] = {}
        self.diagnostics_future: Optional[Future] = None
        self.ready_future: Optional[Tuple[bool, Future]] = None
        self.create_subscription(JointState, 'estimator/estimate', self.estimate_cb, SAMPLE_QOS)
        self.create_subscription(Bool, 'estimator/ready', self.ready_cb, LATCHED_QOS)
        self.create_subscription(
            DiagnosticArray, '/diagnostics', self.diagnostics_cb, DIAGNOSTICS_QOS)

    def expect_estimate(self, stamp: int) -> Future:
        self.waiting[stamp] = Future()
        return self.waiting[stamp]

    def expect_ready(self, value: bool) -> Future:
        future = Future()
        self.ready_future = (value, future)
        return future

    def expect_diagnostics(self) -> Future:
        self.diagnostics_future = Future()
        return self.diagnostics_future

    def estimate_cb(self, msg: JointState) -> None:
        stamp = stamp_ns(msg)
        self.estimates.append((stamp, tuple(msg.name), tuple(msg.position)))
        future = self.waiting.pop(stamp, None)
        if future is not None:
            future.set_result(msg)

    def ready_cb(self, msg: Bool) -> None:
        self.ready.append(msg.data)
        if self.ready_future is not None and self.ready_future[0] == msg.data:
            self.ready_future[1].set_result(True)
            self.ready_future = None

    def diagnostics_cb(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == self.estimator_name:
                values = {kv.key: kv.value for kv in status.values}
                self.diagnostics.append((status.level[0], status.message, values))
                if self.diagnostics_future is not None:
                    self.diagnostics_future.set_result(self.diagnostics[-1])
                    self.diagnostics_future = None

    def published(self) -> List[Tuple[int, Tuple[float, ...]]]:
        for _, names, _ in self.estimates:
            assert names == ESTIMATE_CHANNELS
        return [(stamp, values) for stamp, _, values in self.estimates]


class Commander(Node):
    """Answers each new encoder sample with 5 + 2 sin(20 t_k) V; records the sim's samples."""

    def __init__(self, final_stamp: int, **kwargs: Any) -> None:
        super().__init__('test_commander', **kwargs)
        self.final_stamp = final_stamp
        self.positions: Dict[int, float] = {}
        self.applied: Dict[int, float] = {}
        self.last_sample = Future()
        self.publisher = self.create_publisher(JointState, 'voltage_command', SAMPLE_QOS)
        self.create_subscription(JointState, 'applied_voltage', self.applied_cb, SAMPLE_QOS)

    def start(self) -> None:
        """Subscribe to encoder last: the sim starts once this subscription matches."""
        self.create_subscription(JointState, 'encoder', self.encoder_cb, SAMPLE_QOS)

    def applied_cb(self, msg: JointState) -> None:
        self.applied.setdefault(stamp_ns(msg), msg.effort[0])

    def encoder_cb(self, msg: JointState) -> None:
        stamp = stamp_ns(msg)
        if stamp in self.positions:
            return  # a resend of a sample already answered
        self.positions[stamp] = msg.position[0]
        self.publisher.publish(joint_state(stamp, effort=[paper_voltage(stamp / NS_PER_S)]))
        if stamp == self.final_stamp and not self.last_sample.done():
            self.last_sample.set_result(True)

    def samples(self) -> List[Sample]:
        return [(stamp, self.positions[stamp], self.applied[stamp])
                for stamp in sorted(self.positions)]


class Injector(Node):
    """Publishes samples on encoder and applied_voltage as a test script dictates."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('test_injector', **kwargs)
        self.encoder = self.create_publisher(JointState, 'encoder', SAMPLE_QOS)
        self.applied = self.create_publisher(JointState, 'applied_voltage', SAMPLE_QOS)

    def send(self, stamp: int, position: Sequence[float], voltage: Sequence[float]) -> None:
        """applied_voltage first, then encoder, as the motor sim publishes a sample."""
        self.applied.publish(joint_state(stamp, effort=voltage))
        self.encoder.publish(joint_state(stamp, position=position))


@pytest.fixture
def injected(ros_context, add_node, wait_until, spin_until):
    """Make an estimator, an injector and a recorder in a fresh namespace, all matched."""

    def make(values: Optional[Dict[str, object]] = None):
        namespace = unique_namespace('inject')
        estimator = add_node(EstimatorNode(
            context=ros_context, namespace=namespace,
            parameter_overrides=overrides(values or {})))
        # The test asks for every /diagnostics report itself (diagnostics() below): the node's
        # 1 Hz wall timer would otherwise report the new problems first whenever the test takes
        # longer than a second of wall time, as it does on a loaded machine.
        estimator._diagnostics.timer.cancel()
        injector = add_node(Injector(context=ros_context, namespace=namespace))
        recorder = add_node(Recorder(estimator.get_fully_qualified_name(),
                                     context=ros_context, namespace=namespace))
        wait_until(lambda: (injector.encoder.get_subscription_count() > 0
                            and injector.applied.get_subscription_count() > 0
                            and estimator._estimate_publisher.get_subscription_count() > 0
                            and estimator._ready_publisher.get_subscription_count() > 0
                            and estimator._diagnostics.publisher.get_subscription_count() > 0),
                   'the estimator, injector and recorder to match')
        # ~/ready keeps one message: the latched False must be in before a True replaces it.
        wait_until(lambda: recorder.ready == [False], 'the latched ready False')

        def taken() -> int:
            """Count the samples the node has handed to the core or rejected itself."""
            counters = estimator.counters
            return counters['samples'] + sum(
                value for key, value in counters.items() if key.startswith('rejected'))

        def send(stamp: int, position: Sequence[float], voltage: Sequence[float],
                 published: bool = True) -> None:
            """Inject one sample and wait until the node has taken it."""
            if published:
                future = recorder.expect_estimate(stamp)
                injector.send(stamp, position, voltage)
                spin_until(future, f'the estimate of {stamp} ns')
            else:
                before = taken()
                injector.send(stamp, position, voltage)
                wait_until(lambda: taken() > before, f'the node to take the sample {stamp} ns')

        def diagnostics() -> Tuple[int, str, Dict[str, str]]:
            future = recorder.expect_diagnostics()
            estimator.publish_diagnostics()
            spin_until(future, 'the diagnostics of the estimator')
            return future.result()

        return estimator, recorder, send, diagnostics

    return make


def assert_all_finite(recorder: Recorder) -> None:
    for stamp, _, values in recorder.estimates:
        assert all(math.isfinite(value) for value in values), (stamp, values)


# Parameters -------------------------------------------------------------------------------


def test_one_read_only_parameter_per_settings_field_with_unit_and_range(
        ros_context, add_node) -> None:
    node = add_node(EstimatorNode(context=ros_context), spin=False)
    names = list(CORE_PARAMETERS.names)
    assert names == list(EstimatorSettings.__dataclass_fields__)
    assert names == list(PARAMETERS.names)[:len(names)]
    descriptors = {d.name: d for d in node.describe_parameters(names)}
    for name, default in CORE_PARAMETERS.defaults().items():
        descriptor = descriptors[name]
        assert descriptor.read_only, name
        assert descriptor.description and descriptor.additional_constraints, name
        assert node.get_parameter(name).value == getattr(EstimatorSettings(), name)
        if isinstance(default, (int, float)) and not isinstance(default, bool):
            # a unit and a range for every number
            assert descriptor.description.endswith(']'), name
            assert descriptor.floating_point_range or descriptor.integer_range, name
    assert '[s]' in descriptors['sample_time'].description
    assert '[rad/(s^2 V)]' in descriptors['A0'].description
    horizon = node.describe_parameter('pairing_horizon')
    assert not horizon.read_only and horizon.integer_range[0].from_value == 1


def test_the_pure_settings_name_the_message_types_of_joint_io() -> None:
    assert settings.COMMAND_TYPES == joint_io.COMMAND_TYPES


def test_config_file_sets_declared_parameters_to_their_defaults() -> None:
    document = yaml.safe_load(CONFIG.read_text())
    values = document['/**']['ros__parameters']
    declared = PARAMETERS.defaults()
    assert {'sample_time', 'A0', 'B0', 'pairing_horizon'} <= set(values) <= set(declared)
    assert (values['A0'], values['B0']) == (1.0, 1.0)  # the paper's initial model
    for name, value in values.items():
        assert type(value) is type(declared[name]), name  # ROS types are strict
        assert value == declared[name], name


@pytest.mark.parametrize(('parameter', 'reason'), [
    (Parameter('pairing_horizon', value=0), 'out of range'),
    (Parameter('ready_warn_time', value=-1.0), 'out of range'),
    (Parameter('sample_time', value=0.002), 'read-only'),
    (Parameter('A0', value=2.0), 'read-only'),
], ids=['horizon-zero', 'warn-negative', 'sample_time', 'A0'])
def test_invalid_runtime_change_is_rejected_with_reason(
        ros_context, add_node, parameter: Parameter, reason: str) -> None:
    node = add_node(EstimatorNode(context=ros_context), spin=False)
    before = node.get_parameter(parameter.name).value
    result = node.set_parameters([parameter])[0]
    assert not result.successful
    assert reason in result.reason
    assert node.get_parameter(parameter.name).value == before


def test_pairing_horizon_may_change_at_run_time(ros_context, add_node) -> None:
    node = add_node(EstimatorNode(context=ros_context), spin=False)
    assert node.set_parameters([Parameter('pairing_horizon', value=7)])[0].successful
    assert node.get_parameter('pairing_horizon').value == 7


@pytest.mark.parametrize(('parameter', 'error', 'match'), [
    (Parameter('state_method', value='magic'), ValueError, '^state_method'),
    (Parameter('state_window', value=0.0), ValueError, '^state_window'),
    (Parameter('sample_time', value=-1.0), ParameterException, 'sample_time'),
    (Parameter('sign_window', value=1.5), ParameterException, 'sign_window'),
    (Parameter('pairing_horizon', value=0), ParameterException, 'pairing_horizon'),
], ids=['choice', 'window-too-short', 'out-of-range', 'float-for-int', 'horizon'])
def test_invalid_startup_parameter_raises(ros_context, parameter: Parameter, error: type,
                                          match: str) -> None:
    with pytest.raises(error, match=match):
        EstimatorNode(context=ros_context, parameter_overrides=[parameter])


@pytest.mark.parametrize(('argument', 'parameter'), [
    ('sample_time:=-1.0', 'sample_time'),
    ('state_method:=magic', 'state_method'),
    ('sign_window:=1.5', 'sign_window'),
], ids=['out-of-range', 'rejected-by-core', 'float-for-int'])
def test_executable_exits_2_on_an_invalid_parameter(argument: str, parameter: str) -> None:
    executable = Path(get_package_prefix('algebraic_estimator')) / 'lib' / \
        'algebraic_estimator' / 'estimator'  # where ros2 run finds it
    result = subprocess.run(
        [str(executable), '--ros-args', '-r', f'__node:=estimator_{uuid.uuid4().hex[:8]}',
         '-p', argument], capture_output=True, text=True, timeout=60,
        stdin=subprocess.DEVNULL)
    assert result.returncode == 2, result.stderr
    message = result.stderr.split('estimator: invalid parameter:', 1)
    assert len(message) == 2, result.stderr
    assert parameter in message[1]
    assert 'Traceback' not in result.stderr


# Lock-step with the motor sim -------------------------------------------------------------


def test_lockstep_with_the_motor_sim_matches_the_core_and_identifies(
        ros_context, add_node, wait_until, spin_until) -> None:
    namespace = unique_namespace('lockstep')
    final_stamp = 300 * PERIOD_NS
    sim = add_node(MotorSimNode(context=ros_context, namespace=namespace, parameter_overrides=[
        Parameter('duration', value=final_stamp / NS_PER_S),
        Parameter('lockstep.wait_for_subscribers', value=2),
        # No resends: a resent sample would add duplicates (counted, not published).
        Parameter('lockstep.resend_period', value=60.0)]))
    estimator = add_node(EstimatorNode(context=ros_context, namespace=namespace))
    recorder = add_node(Recorder(estimator.get_fully_qualified_name(),
                                 context=ros_context, namespace=namespace))
    commander = add_node(Commander(final_stamp, context=ros_context, namespace=namespace))
    last_estimate = recorder.expect_estimate(final_stamp)
    applied = next(p for p in sim.publishers if p.topic_name.endswith('/applied_voltage'))
    wait_until(lambda: (applied.get_subscription_count() >= 2
                        and estimator._estimate_publisher.get_subscription_count() > 0
                        and estimator._ready_publisher.get_subscription_count() > 0
                        and commander.publisher.get_subscription_count() > 0),
               'the sim, estimator and commander to match')
    wait_until(lambda: recorder.ready == [False], 'the latched ready False')
    commander.start()
    spin_until(commander.last_sample, 'the final encoder sample')
    spin_until(last_estimate, 'the estimate of the final sample')
    # The commander's own copy of the final applied_voltage may come after the encoder.
    wait_until(lambda: final_stamp in commander.applied, 'the final applied_voltage')

    samples = commander.samples()
    assert [stamp for stamp, _, _ in samples] == [k * PERIOD_NS for k in range(301)]
    expected = core_run(samples)
    published = recorder.published()
    assert [stamp for stamp, _ in published] == [stamp for stamp, _ in expected]
    assert published == expected  # bit for bit
    assert_all_finite(recorder)

    assert recorder.ready[0] is False and True in recorder.ready
    assert recorder.ready == [False, True]  # one rising edge, no fall
    final = dict(zip(ESTIMATE_CHANNELS, published[-1][1]))
    assert final['ready'] == 1.0
    assert abs(final['A'] - MOTOR.A) <= 0.01 * MOTOR.A
    assert abs(final['B'] - MOTOR.B) <= 0.01 * MOTOR.B
    counters = estimator.counters
    assert counters['samples'] == 301
    assert all(value == 0 for key, value in counters.items()
               if key.startswith('rejected') or key in ('unpaired', 'core_errors'))


# Bad input --------------------------------------------------------------------------------


def test_bad_samples_are_dropped_counted_and_logged_once(injected, capfd) -> None:
    estimator, recorder, send, diagnostics = injected({'pairing_horizon': 5})
    good = open_loop_samples(60)
    accepted: List[Sample] = []

    def valid(k: int) -> None:
        stamp, position, voltage = good[k]
        send(stamp, [position], [voltage])
        accepted.append(good[k])

    for k in range(30):
        valid(k)
    stamp_29, position_29, voltage_29 = good[29]
    # A duplicate of the newest sample is what the simulator re-sends when its command did
    # not come: the core drops it, and the node answers again with the same message.
    send(stamp_29, [position_29], [voltage_29])  # duplicate
    send(stamp_29, [position_29], [voltage_29])  # duplicate again
    send(good[28][0], [good[28][1]], [good[28][2]], published=False)  # out of order
    # A missing position at the next sample time is bridged by the core (published); the
    # next two cannot be (the voltage is missing, then there is a gap).
    send(good[30][0], [math.nan], [good[30][2]])
    accepted.append((good[30][0], math.nan, good[30][2]))
    send(good[31][0], [good[31][1]], [math.nan], published=False)
    send(good[32][0], [math.inf], [good[32][2]], published=False)
    send(good[33][0], [], [good[33][2]], published=False)  # malformed: no position
    for k in range(34, 60):
        valid(k)

    everything = recorder.published()
    repeats = [entry for entry in everything if entry[0] == stamp_29]
    assert len(repeats) == 3 and repeats[0] == repeats[1] == repeats[2]
    published = [entry for i, entry in enumerate(everything)
                 if entry[0] != stamp_29 or i == everything.index(repeats[0])]
    assert [stamp for stamp, _ in published] == [stamp for stamp, _, _ in accepted]
    assert_all_finite(recorder)
    # The core fed the same stream (bad samples included) publishes the same.
    fed = accepted[:30] + [good[29], good[29], good[28], (good[30][0], math.nan, good[30][2]),
                           (good[31][0], good[31][1], math.nan),
                           (good[32][0], math.inf, good[32][2])] + accepted[31:]
    assert published == core_run(fed)

    level, message, values = diagnostics()
    assert values['rejected_duplicate'] == '2' and values['republished'] == '2'
    assert values['rejected_out_of_order'] == '1'
    assert values['rejected_non_finite'] == '2'
    assert values['bridged'] == '1'
    assert values['rejected_malformed'] == '1'
    assert values['unpaired'] == '1'  # the applied_voltage half of the malformed sample
    assert values['samples'] == str(len(accepted))
    assert level == 1  # WARN
    assert 'rejected_duplicate +2' in message and 'rejected_non_finite +2' in message
    assert values['last_rejection']
    assert diagnostics()[0] == 0  # nothing new since the last report: OK again

    err = capfd.readouterr().err
    assert err.count('duplicate sample') == 1  # logged once, then only counted
    assert err.count('not finite') + err.count('non-finite sample') == 1


def test_restart_service_resets_ready(injected, ros_context, add_node, spin_until) -> None:
    estimator, recorder, send, diagnostics = injected()
    became_ready = recorder.expect_ready(True)
    samples = open_loop_samples(80)
    for stamp, position, voltage in samples[:60]:
        send(stamp, [position], [voltage])
    spin_until(became_ready, 'ready True')

    fell = recorder.expect_ready(False)
    client_node = add_node(Node('test_client', context=ros_context))
    client = client_node.create_client(
        Trigger, estimator.get_fully_qualified_name() + '/restart')
    assert client.wait_for_service(timeout_sec=20.0)
    response = client.call_async(Trigger.Request())
    spin_until(response, 'the answer of ~/restart')
    assert response.result().success
    assert 'restarted' in response.result().message
    spin_until(fell, 'ready False after the restart')
    assert recorder.ready == [False, True, False]

    # Identification starts over: the next samples are a fresh core's first ones, with the
    # sample period known.
    for stamp, position, voltage in samples[60:]:
        send(stamp, [position], [voltage])
    after = [item for item in recorder.published() if item[0] >= samples[60][0]]
    assert after == core_run(samples[60:], KNOWN_PERIOD)
    assert all(dict(zip(ESTIMATE_CHANNELS, values))['ready'] == 0.0 for _, values in after)
    assert estimator.counters['restarts'] == 1


def test_time_reversal_restarts_identification(injected, spin_until) -> None:
    estimator, recorder, send, diagnostics = injected()
    became_ready = recorder.expect_ready(True)
    first_run = open_loop_samples(60)
    for stamp, position, voltage in first_run:
        send(stamp, [position], [voltage])
    spin_until(became_ready, 'ready True in the first run')

    fell = recorder.expect_ready(False)
    # A restarted simulator: the same motor from rest, time from 0 again.
    second_run = open_loop_samples(60)
    for stamp, position, voltage in second_run:
        send(stamp, [position], [voltage])
    spin_until(fell, 'ready False after the time reversal')

    published = recorder.published()
    assert published[:60] == core_run(first_run)
    assert published[60:] == core_run(second_run, KNOWN_PERIOD)  # a fresh start, same period
    assert estimator.counters['time_reversals'] == 1
    assert estimator.counters['unpaired'] == 0
    assert recorder.ready[:3] == [False, True, False]
    assert_all_finite(recorder)


def test_first_sample_publishes_the_cores_estimate(injected) -> None:
    estimator, recorder, send, diagnostics = injected()
    stamp, position, voltage = open_loop_samples(1)[0]
    send(stamp, [position], [voltage])
    assert recorder.published() == core_run([(stamp, position, voltage)])
    values = dict(zip(ESTIMATE_CHANNELS, recorder.published()[0][1]))
    assert values['A_std'] == UNKNOWN_STD and values['B_std'] == UNKNOWN_STD  # not known yet
    assert values['ready'] == 0.0
    level, message, report = diagnostics()
    assert report['ready'] == 'False' and report['samples'] == '1'


def test_a_non_finite_deviation_is_published_as_unknown() -> None:
    estimate = AlgebraicEstimator(sample_time=1e-3).update(0.0, 0.0, 0.0)
    values = estimate_values(replace(estimate, A_std=math.nan, B_std=math.inf))
    assert values[ESTIMATE_CHANNELS.index('A_std')] == UNKNOWN_STD
    assert values[ESTIMATE_CHANNELS.index('B_std')] == UNKNOWN_STD
    assert all(math.isfinite(value) for value in values)


def test_a_model_mismatch_is_a_warning_with_its_reason(injected) -> None:
    # The paper's motor driven one sample late: the recorded voltage is not the one that
    # moved it, exactly, so two windows in a row disagree with the model beyond the noise.
    estimator, recorder, send, diagnostics = injected()
    motor = DCMotor(MOTOR)
    pending = applied = 0.0
    samples: List[Sample] = []
    for k in range(120):
        samples.append((k * PERIOD_NS, motor.position, applied))
        command = paper_voltage(k * PERIOD_NS / NS_PER_S)
        motor.step(pending, PERIOD_NS / NS_PER_S)
        pending = applied = command
    for stamp, position, voltage in samples:
        send(stamp, [position], [voltage])
    final = core_run(samples)[-1]
    assert recorder.published()[-1] == final
    level, message, values = diagnostics()
    assert level == 1  # WARN
    assert 'model mismatch' in message and values['model_mismatch'] in message
    assert 'disagree with the model' in values['model_mismatch']


# The sample period -------------------------------------------------------------------------


def test_a_200_hz_driver_is_identified_with_the_defaults(injected, spin_until) -> None:
    """The period comes from the stamps: the node is the core run with sample_time 5 ms."""
    estimator, recorder, send, diagnostics = injected()
    became_ready = recorder.expect_ready(True)
    samples = open_loop_samples(60, period_ns=5_000_000)
    for stamp, position, voltage in samples:
        send(stamp, [position], [voltage])
    spin_until(became_ready, 'ready True at 200 Hz')
    published = recorder.published()
    assert published == core_run(samples)
    # From the tenth sample on (the period is known), as if sample_time had been set.
    assert published[9:] == core_run(samples, EstimatorSettings(sample_time=0.005))[9:]
    level, message, report = diagnostics()
    assert level == 0, message
    assert float(report['sample_period']) == 0.005 and report['gaps'] == '0'


def test_a_contradicting_sample_time_is_an_error_at_once(injected, spin_until, capfd) -> None:
    """sample_time 1 ms on 200 Hz stamps: ERROR with both values, before the 1 Hz timer."""
    estimator, recorder, send, diagnostics = injected({'sample_time': 0.001})
    # The fixture cancelled the node's timer: a status that comes now is the immediate one.
    reported = recorder.expect_diagnostics()
    samples = open_loop_samples(30, period_ns=5_000_000)
    for stamp, position, voltage in samples[:10]:
        send(stamp, [position], [voltage])
    spin_until(reported, 'the ERROR on /diagnostics')
    level, message, report = reported.result()
    assert level == 2, message  # ERROR
    assert 'sample_time = 0.001 s' in message and '0.005 s apart' in message
    assert 'set sample_time to 0.005 s' in message
    # Decided on the tenth sample, 45 ms of stamps after the first.
    assert float(report['last_sample_time']) <= samples[9][0] / NS_PER_S
    for stamp, position, voltage in samples[10:]:
        send(stamp, [position], [voltage])
    level, message, report = diagnostics()
    assert level == 2 and message.startswith(report['period_problem'])
    assert capfd.readouterr().err.count('not sample_time = 0.001 s') == 1  # logged once


def test_a_gap_restarts_the_windows_counted_and_logged_once(injected, capfd) -> None:
    """Two runs of lost samples: two gaps on /diagnostics, one log line, the core's estimates."""
    estimator, recorder, send, diagnostics = injected()
    samples = open_loop_samples(80)
    kept = [sample for k, sample in enumerate(samples) if k not in (30, 31, 50)]
    for stamp, position, voltage in kept:
        send(stamp, [position], [voltage])
    assert recorder.published() == core_run(kept)
    level, message, report = diagnostics()
    assert report['gaps'] == '2'
    assert level == 1 and 'gaps +2' in message  # WARN: new problems
    assert capfd.readouterr().err.count('a gap; the identification windows restart') == 1
