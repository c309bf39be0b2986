"""In-process tests of MotorSimNode and of its settings.

Every run is spun by the per-test SingleThreadedExecutor of conftest.py. A commander node
answers each encoder sample with a scripted voltage and records everything the sim publishes;
the recordings are compared with the pure core (DCMotor, Encoder) stepped with the same
voltages, bit for bit. Nothing here depends on how fast the machine is: waits end on Futures
completed by callbacks, and their timeouts only bound a hang.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from dc_motor_common.parameter_files import node_parameters
from dc_motor_common.ros_common import CLOCK_QOS, DIAGNOSTICS_QOS, LATCHED_QOS, SAMPLE_QOS
from dc_motor_sim import DCMotor, Encoder, MotorParameters
from dc_motor_sim.node import MotorSimNode
from dc_motor_sim.settings import PARAMETERS, SimSettings
from dc_motor_testing import stamp_ns
from diagnostic_msgs.msg import DiagnosticArray
import pytest
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'motor_sim.yaml'

# Short runs with a noisy, quantized encoder, so that the comparison covers the noise stream.
# The resend safety net is pushed out of the way (a stalled VM must not add resends); the
# resend test sets its own period.
RUN = {
    'duration': 0.05,
    'encoder.noise_std': 1e-3,
    'encoder.counts_per_revolution': 500,
    'encoder.seed': 7,
    'lockstep.resend_period': 30.0,
}
# Topics the commander records besides encoder, matched before the run starts so that no
# sample is published before every recorder is connected.
RECORDED = ('applied_voltage', 'ground_truth', 'ground_truth/parameters', '/diagnostics',
            '/clock')

Effort = List[float]
Script = Callable[[int], Effort]
Sample = Tuple[int, Tuple[str, ...], Tuple[float, ...], Tuple[float, ...], Tuple[float, ...]]


def paper_voltage(k: int) -> Effort:
    """5 + 2 sin(20 t) V at t = k ms, the open-loop input of docs/background.md."""
    return [5.0 + 2.0 * math.sin(20.0 * k * 1e-3)]


def as_sample(msg: JointState) -> Sample:
    return (stamp_ns(msg), tuple(msg.name), tuple(msg.position), tuple(msg.velocity),
            tuple(msg.effort))


def publisher_of(node: Node, topic: str) -> Publisher:
    name = node.resolve_topic_name(topic)
    return next(p for p in node.publishers if p.topic_name == name)


class Commander(Node):
    """Answers every new encoder sample with ``script(k)`` and records the sim's output.

    Parameters
    ----------
    script : callable
        Effort list to send for sample k (may be empty or non-finite on purpose).
    period_ns : int
        Sample period of the sim [ns].
    drop_first : int
        Number of encoder messages to ignore, as if they were lost.
    answer_limit : int, optional
        Stop answering after this many samples (real-time tests).
    on_sample : callable, optional
        Called with k before the answer to sample k is sent (first delivery only).
    **kwargs
        Forwarded to Node.
    """

    def __init__(self, script: Script, period_ns: int, drop_first: int = 0,
                 answer_limit: Optional[int] = None,
                 on_sample: Optional[Callable[[int], None]] = None, **kwargs: Any) -> None:
        super().__init__('test_commander', **kwargs)
        self.script = script
        self.period_ns = period_ns
        self.drop_first = drop_first
        self.answer_limit = answer_limit
        self.on_sample = on_sample
        self.sim_name = ''
        self.final_sample: Optional[int] = None
        self.encoder_received: List[Sample] = []
        self.answered: Dict[int, Effort] = {}
        self.applied: List[Sample] = []
        self.truth: List[Sample] = []
        self.clock: List[int] = []
        self.parameters: List[Sample] = []
        self.diagnostics: List[Dict[str, str]] = []
        self.done = Future()
        self.publisher = self.create_publisher(JointState, 'voltage_command', SAMPLE_QOS)
        self.create_subscription(JointState, 'applied_voltage', self.applied_cb, SAMPLE_QOS)
        self.create_subscription(JointState, 'ground_truth', self.truth_cb, SAMPLE_QOS)
        self.create_subscription(ClockMsg, '/clock', self.clock_cb, CLOCK_QOS)
        self.create_subscription(
            JointState, 'ground_truth/parameters', self.parameters_cb, LATCHED_QOS)
        self.create_subscription(
            DiagnosticArray, '/diagnostics', self.diagnostics_cb, DIAGNOSTICS_QOS)

    def start(self, sim_name: str, final_sample: Optional[int]) -> None:
        """Subscribe to encoder last, so that the sim starts only now."""
        self.sim_name = sim_name
        self.final_sample = final_sample
        self.create_subscription(JointState, 'encoder', self.encoder_cb, SAMPLE_QOS)

    def send(self, stamp: int, effort: Effort) -> None:
        msg = JointState(name=['motor'], effort=effort)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        self.publisher.publish(msg)

    def encoder_cb(self, msg: JointState) -> None:
        self.encoder_received.append(as_sample(msg))
        k = stamp_ns(msg) // self.period_ns
        if (len(self.encoder_received) > self.drop_first
                and k not in self.answered  # else a resent sample
                and (self.answer_limit is None or len(self.answered) < self.answer_limit)):
            if self.on_sample is not None:
                self.on_sample(k)
            self.answered[k] = self.script(k)
            self.send(stamp_ns(msg), self.answered[k])
        self.check()

    def applied_cb(self, msg: JointState) -> None:
        self.applied.append(as_sample(msg))
        self.check()

    def truth_cb(self, msg: JointState) -> None:
        self.truth.append(as_sample(msg))
        self.check()

    def clock_cb(self, msg: ClockMsg) -> None:
        self.clock.append(msg.clock.sec * 1_000_000_000 + msg.clock.nanosec)

    def parameters_cb(self, msg: JointState) -> None:
        self.parameters.append(as_sample(msg))

    def diagnostics_cb(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == self.sim_name:
                values = {kv.key: kv.value for kv in status.values}
                values['level'] = str(status.level[0])
                values['message'] = status.message
                values['hardware_id'] = status.hardware_id
                self.diagnostics.append(values)
        self.check()

    def check(self) -> None:
        """Complete ``done`` once the final sample and the final diagnostics are in."""
        if self.done.done() or self.final_sample is None:
            return
        last = self.final_sample * self.period_ns
        if (any(s[0] == last for s in self.encoder_received)
                and any(s[0] == last for s in self.applied)
                and any(s[0] == last for s in self.truth)
                and any(d['message'].startswith('finished') for d in self.diagnostics)):
            self.done.set_result(True)

    def unique(self, samples: Sequence[Sample]) -> List[Sample]:
        """Return the samples with resends dropped (the first delivery of each stamp)."""
        seen: Dict[int, Sample] = {}
        for sample in samples:
            seen.setdefault(sample[0], sample)
        return list(seen.values())


def overrides(values: Dict[str, object]) -> List[Parameter]:
    return [Parameter(name, value=value) for name, value in values.items()]


@pytest.fixture
def run_sim(ros_context, add_node, wait_until, spin_until):
    """Run a lock-step sim to its duration against a Commander; return both."""

    def run(values: Dict[str, object], script: Script = paper_voltage, *,
            namespace: str = '/lockstep', drop_first: int = 0,
            on_sample: Optional[Callable[[int, MotorSimNode, Commander], None]] = None
            ) -> Tuple[MotorSimNode, Commander]:
        settings = SimSettings.from_parameters(values)
        sim = add_node(MotorSimNode(
            context=ros_context, namespace=namespace, parameter_overrides=overrides(values)))
        commander = add_node(Commander(
            script, settings.sample_period_ns, drop_first=drop_first, context=ros_context,
            namespace=namespace))
        if on_sample is not None:
            commander.on_sample = lambda k: on_sample(k, sim, commander)
        # The latched parameters of t = 0 must be in before a load change could replace them
        # (KEEP_LAST 1 hands a late joiner only the latest).
        wait_until(lambda: commander.parameters and all(
            publisher_of(sim, topic).get_subscription_count() > 0 for topic in RECORDED),
            'the recorders to match and the latched parameters')
        commander.start(sim.get_fully_qualified_name(), settings.final_sample)
        spin_until(commander.done, 'the final sample and the final diagnostics')
        return sim, commander

    return run


def expected_run(settings: SimSettings, efforts: Dict[int, Effort],
                 load_change: Optional[Tuple[int, MotorParameters]] = None
                 ) -> List[Tuple[float, float, float, float]]:
    """(position, velocity, applied voltage, encoder reading) of samples 0..N from the core.

    Follows the contract of the node: a valid command is clamped and held, an empty or
    non-finite one is rejected and the last valid voltage is held; a load change accepted
    while sample k is current takes effect on the step from t_k.
    """
    motor = DCMotor(settings.plant_motor, settings.initial_position, settings.initial_velocity,
                    settings.plant)
    encoder = Encoder(settings.encoder)
    final = settings.final_sample
    assert final is not None
    held = 0.0
    applied = 0.0
    samples = []
    for k in range(final + 1):
        samples.append((motor.position, motor.velocity, applied,
                        encoder.measure(motor.position, settings.stamp_ns(k) / 1e9)))
        effort = efforts.get(k, [])
        if effort and math.isfinite(effort[0]):
            held = motor.saturate(effort[0])
        if load_change is not None and load_change[0] == k:
            motor.set_parameters(load_change[1])
        applied = motor.step(held, settings.sample_time)
    return samples


def final_diagnostics(commander: Commander) -> Dict[str, str]:
    return next(d for d in commander.diagnostics if d['message'].startswith('finished'))


def assert_matches_core(commander: Commander, settings: SimSettings,
                        load_change: Optional[Tuple[int, MotorParameters]] = None) -> None:
    """Every stream has samples 0..N with exact stamps and the values of the pure core."""
    final = settings.final_sample
    assert final is not None
    stamps = [settings.stamp_ns(k) for k in range(final + 1)]
    encoder = commander.unique(commander.encoder_received)
    applied = commander.unique(commander.applied)
    truth = commander.unique(commander.truth)
    for stream in (encoder, applied, truth):
        assert [sample[0] for sample in stream] == stamps
        assert {sample[1] for sample in stream} == {(settings.joint_name,)}
    # /clock is KEEP_LAST 1: a burst may skip ticks, but time never goes back.
    assert commander.clock == sorted(commander.clock)
    assert set(commander.clock) <= set(stamps) and commander.clock[-1] == stamps[-1]
    expected = expected_run(settings, commander.answered, load_change)
    assert [s[2] for s in truth] == [(position,) for position, _, _, _ in expected]
    assert [s[3] for s in truth] == [(velocity,) for _, velocity, _, _ in expected]
    assert [s[4] for s in truth] == [(voltage,) for _, _, voltage, _ in expected]
    assert [s[4] for s in applied] == [(voltage,) for _, _, voltage, _ in expected]
    assert [s[2] for s in encoder] == [(reading,) for _, _, _, reading in expected]


# Settings ---------------------------------------------------------------------------------


def test_defaults_are_table_1_at_1_khz() -> None:
    settings = SimSettings()
    assert (settings.motor.A, settings.motor.B, settings.motor.mu) == (61.13, 15.15, 34.74)
    assert settings.motor.voltage_limit == 10.0
    assert settings.sample_period_ns == 1_000_000
    assert [spec.name for spec in PARAMETERS] == list(settings.parameter_values())


def test_config_file_is_valid_and_matches_defaults() -> None:
    values = node_parameters([CONFIG], '/motor_sim')  # flat names, as rcl applies them
    assert set(values) == {spec.name for spec in PARAMETERS}
    defaults = SimSettings().parameter_values()
    for name, value in values.items():
        assert type(value) is type(defaults[name]), name  # ROS types are strict
    assert SimSettings.from_parameters(values) == SimSettings()


@pytest.mark.parametrize(('values', 'final'), [
    ({'duration': 1.0}, 1000),
    ({'duration': 0.05}, 50),
    ({'duration': 0.0105}, 11),
    ({'duration': 0.0}, None),
], ids=['1s', '50ms', 'not-a-multiple-rounds-up', 'unbounded'])
def test_final_sample(values: Dict[str, object], final: Optional[int]) -> None:
    assert SimSettings.from_parameters(values).final_sample == final


@pytest.mark.parametrize(('name', 'value', 'match'), [
    ('A', 0.0, r'^A: .*must be finite and != 0'),
    ('mu', -1.0, r'^mu: '),
    ('voltage_limit', math.inf, r'^voltage_limit: '),
    ('encoder.noise_std', -1e-3, r'^encoder\.noise_std: '),
    ('encoder.seed', -1, r'^encoder\.seed: '),
    ('sample_time', 0.0, r'^sample_time = 0\.0 is out of range'),
    ('mode', 'fast', r'^mode = .fast. is invalid'),
    ('command_timeout', math.nan, r'^command_timeout = nan'),
    ('joint_name', '', r'^joint_name'),
    ('lockstep.wait_for_subscribers', -1, r'^lockstep\.wait_for_subscribers'),
    ('lockstep.resend_period', 0.0, r'^lockstep\.resend_period'),
    ('plant.breakaway_ratio', 0.5, r'^plant\.breakaway_ratio: .*>= 1'),
    ('plant.friction_asymmetry', 1.0, r'^plant\.friction_asymmetry: .*< 1'),
    ('plant.command_delay', -1, r'^plant\.command_delay: '),
    ('fault.encoder_frozen_from', -1.0, r'^fault\.encoder_frozen_from: '),
    ('fault.reversed_wiring', 1, r'^fault\.reversed_wiring = 1 has the wrong type: must be '
     'bool'),
], ids=lambda value: str(value) if isinstance(value, str) and '^' not in value else None)
def test_invalid_setting_names_the_parameter(name: str, value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SimSettings.from_parameters({name: value})


# Lock-step runs ---------------------------------------------------------------------------


def test_lockstep_run_matches_pure_core(run_sim) -> None:
    sim, commander = run_sim(RUN)
    settings = SimSettings.from_parameters(RUN)
    assert_matches_core(commander, settings)
    assert sorted(commander.answered) == list(range(51))
    diagnostics = final_diagnostics(commander)
    assert diagnostics['level'] == '0'
    assert diagnostics['hardware_id'] == 'dc_motor_sim'
    assert diagnostics['message'] == 'finished at t=0.050000 s after 51 samples'
    assert (diagnostics['mode'], diagnostics['sample']) == ('lockstep', '50')
    assert float(diagnostics['sim_time']) == 0.05
    assert diagnostics['commands_received'] == '50'
    for key in ('commands_rejected_nonfinite', 'commands_clamped', 'commands_stale',
                'commands_unmatched', 'late_commands', 'deadline_misses', 'missed_ticks',
                'resends'):
        assert diagnostics[key] == '0', key
    assert float(diagnostics['latency_max_ms']) >= float(diagnostics['latency_median_ms']) > 0
    assert float(diagnostics['A']) == 61.13


def test_two_lockstep_runs_publish_identical_sequences(run_sim) -> None:
    _, first = run_sim(RUN, namespace='/first')
    _, second = run_sim(RUN, namespace='/second')
    for stream in ('encoder_received', 'applied', 'truth'):
        assert first.unique(getattr(first, stream)) == second.unique(getattr(second, stream))
    assert first.answered == second.answered


def test_nonfinite_and_malformed_commands_are_rejected_and_the_last_valid_one_held(
        run_sim) -> None:
    bad = {10: [math.nan], 11: [math.inf], 20: [], 30: [-math.inf, 1.0]}
    sim, commander = run_sim(RUN, lambda k: bad.get(k, paper_voltage(k)))
    settings = SimSettings.from_parameters(RUN)
    assert_matches_core(commander, settings)
    applied = [s[4][0] for s in commander.unique(commander.applied)]
    assert applied[11] == applied[12] == applied[10]  # V of the answer to 9, held twice
    assert applied[21] == applied[20]
    assert final_diagnostics(commander)['commands_rejected_nonfinite'] == '4'
    # The report whose window saw the rejections (the final one, unless the 1 Hz report
    # fell within the run) warns about them.
    assert any(d['level'] == '1' and 'commands_rejected_nonfinite +' in d['message']
               for d in commander.diagnostics)


def test_out_of_range_commands_are_clamped_and_counted(run_sim) -> None:
    strong = {3: [25.0], 4: [-30.0], 5: [10.0], 6: [-10.0]}
    sim, commander = run_sim(RUN, lambda k: strong.get(k, paper_voltage(k)))
    assert_matches_core(commander, SimSettings.from_parameters(RUN))
    applied = [s[4][0] for s in commander.unique(commander.applied)]
    assert applied[4:8] == [10.0, -10.0, 10.0, -10.0]
    assert final_diagnostics(commander)['commands_clamped'] == '2'


def test_stale_commands_are_counted_and_ignored(run_sim) -> None:
    def send_stale_too(k: int, sim: MotorSimNode, commander: Commander) -> None:
        if k in (5, 6):
            commander.send((k - 1) * 1_000_000, [9.0])  # answers an older sample
            commander.send(k * 1_000_000 + 1, [9.0])  # not a sample time

    sim, commander = run_sim(RUN, on_sample=send_stale_too)
    assert_matches_core(commander, SimSettings.from_parameters(RUN))
    diagnostics = final_diagnostics(commander)
    assert (diagnostics['commands_stale'], diagnostics['commands_unmatched']) == ('2', '2')
    assert diagnostics['commands_received'] == '54'


def test_load_change_is_accepted_and_latched(run_sim) -> None:
    new_load = MotorParameters(A=30.0, B=20.0, mu=10.0)
    results = []

    def change_load(k: int, sim: MotorSimNode, commander: Commander) -> None:
        if k == 5:
            results.append(sim.set_parameters_atomically([
                Parameter('A', value=new_load.A), Parameter('B', value=new_load.B),
                Parameter('mu', value=new_load.mu)]))

    sim, commander = run_sim(RUN, on_sample=change_load)
    assert results[0].successful, results[0].reason
    settings = SimSettings.from_parameters(RUN)
    assert_matches_core(commander, settings, load_change=(5, new_load))
    names = ('A', 'B', 'mu', 'voltage_limit')
    assert [(s[0], s[1], s[2]) for s in commander.parameters] == [
        (0, names, (61.13, 15.15, 34.74, 10.0)),
        (5_000_000, names, (30.0, 20.0, 10.0, 10.0)),
    ]
    diagnostics = final_diagnostics(commander)
    assert (diagnostics['A'], diagnostics['B'], diagnostics['mu']) == ('30.0', '20.0', '10.0')


def test_off_model_plant_and_faults_match_the_core(run_sim) -> None:
    frozen_from = 0.02  # s
    values = dict(RUN, **{
        'plant.electrical_lag': 2e-4, 'plant.command_delay': 1, 'plant.breakaway_ratio': 1.3,
        'plant.friction_asymmetry': 0.25, 'plant.offset': 5.0, 'fault.reversed_wiring': True,
        'fault.encoder_frozen_from': frozen_from})
    sim, commander = run_sim(values)
    settings = SimSettings.from_parameters(values)
    assert settings.plant_motor.A == -61.13
    assert_matches_core(commander, settings)
    # Reversed wiring: the positive paper voltage turns the motor backwards.
    truth = commander.unique(commander.truth)
    assert truth[-1][2][0] < 0.0
    readings = [sample[2] for sample in commander.unique(commander.encoder_received)]
    first_frozen = round(frozen_from / settings.sample_time)
    assert set(readings[first_frozen:]) == {readings[first_frozen - 1]}
    assert truth[-1][2] != truth[first_frozen][2]  # the motor goes on
    assert commander.parameters[0][2][0] == -61.13


def test_resend_after_a_lost_first_sample(run_sim) -> None:
    values = dict(RUN, **{'lockstep.resend_period': 0.05})
    sim, commander = run_sim(values, drop_first=1)
    assert_matches_core(commander, SimSettings.from_parameters(values))
    first, again = commander.encoder_received[:2]
    assert first == again  # the same sample 0, published again unchanged
    diagnostics = final_diagnostics(commander)
    assert int(diagnostics['resends']) >= 1
    assert diagnostics['commands_stale'] == '0'


# Parameters -------------------------------------------------------------------------------


@pytest.mark.parametrize(('parameter', 'reason'), [
    (Parameter('A', value=-1.0), 'out of range'),
    (Parameter('A', value=0.0), 'A: MotorParameters.A = 0.0 is out of range'),
    (Parameter('mu', value=math.nan), 'mu'),
    (Parameter('A', value=40), 'type'),
    (Parameter('command_timeout', value=-0.5), 'out of range'),
    (Parameter('sample_time', value=0.002), 'read-only'),
    (Parameter('voltage_limit', value=12.0), 'read-only'),
    (Parameter('mode', value='realtime'), 'read-only'),
    (Parameter('use_sim_time', value=True), 'clock source'),
], ids=['A-negative', 'A-zero', 'mu-nan', 'A-int', 'timeout-negative', 'sample_time',
        'voltage_limit', 'mode', 'use_sim_time'])
def test_invalid_runtime_change_is_rejected_with_reason(
        ros_context, add_node, parameter: Parameter, reason: str) -> None:
    sim = add_node(MotorSimNode(context=ros_context), spin=False)
    before = sim.get_parameter(parameter.name).value
    result = sim.set_parameters([parameter])[0]
    assert not result.successful
    assert reason in result.reason
    after = sim.get_parameter(parameter.name).value
    assert after == before or (math.isnan(after) and math.isnan(before))


def test_valid_runtime_change_of_command_timeout_is_accepted(ros_context, add_node) -> None:
    sim = add_node(MotorSimNode(context=ros_context), spin=False)
    assert sim.set_parameters([Parameter('command_timeout', value=0.0)])[0].successful
    assert sim.get_parameter('command_timeout').value == 0.0


@pytest.mark.parametrize(('parameter', 'error', 'match'), [
    (Parameter('mode', value='fast'), ValueError, 'mode'),
    (Parameter('A', value=0.0), ValueError, 'A: '),
    (Parameter('use_sim_time', value=True), ValueError, 'use_sim_time'),
    (Parameter('encoder.noise_std', value=-1.0), ParameterException, 'encoder.noise_std'),
    (Parameter('duration', value=1), ParameterException, 'duration'),
], ids=['mode', 'A-zero', 'use_sim_time', 'noise-out-of-range', 'duration-int'])
def test_invalid_startup_parameter_raises(ros_context, parameter: Parameter, error: type,
                                          match: str) -> None:
    with pytest.raises(error, match=match):
        MotorSimNode(context=ros_context, parameter_overrides=[parameter])


def test_parameter_descriptors(ros_context, add_node) -> None:
    sim = add_node(MotorSimNode(context=ros_context), spin=False)
    descriptors = {d.name: d for d in sim.describe_parameters([s.name for s in PARAMETERS])}
    dynamic = {name for name, d in descriptors.items() if not d.read_only}
    assert dynamic == {'A', 'B', 'mu', 'command_timeout'}
    assert all(d.description for d in descriptors.values())
    assert '[s]' in descriptors['sample_time'].description
    assert descriptors['sample_time'].floating_point_range[0].from_value == 1e-6
    assert descriptors['encoder.seed'].integer_range[0].from_value == 0


# Real time --------------------------------------------------------------------------------


def test_realtime_holds_the_command_then_drops_to_zero_after_the_timeout(
        ros_context, add_node, spin_until) -> None:
    # 100 Hz: one executor spins the simulator and the commander here, and an answer that
    # comes after the simulator stepped on is stale and never applied.
    values = {'mode': 'realtime', 'command_timeout': 0.05, 'sample_time': 0.01}
    sim = add_node(MotorSimNode(context=ros_context, namespace='/rt',
                                parameter_overrides=overrides(values)))
    # Answers every encoder sample with 3 V until 3 V is applied, then falls silent.
    commander = add_node(Commander(lambda k: [3.0], 10_000_000, context=ros_context,
                                   namespace='/rt'))
    voltages: List[float] = []
    held_then_dropped = Future()
    timeout_reported = Future()

    def watch_applied(msg: JointState) -> None:
        voltages.append(msg.effort[0])
        if msg.effort[0] == 3.0 and commander.answer_limit is None:
            commander.answer_limit = len(commander.answered)
        if 3.0 in voltages and voltages[-1] == 0.0 and not held_then_dropped.done():
            held_then_dropped.set_result(True)

    def watch_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if (status.name == '/rt/motor_sim' and values['command_timeouts'] == '1'
                    and not timeout_reported.done()):
                timeout_reported.set_result((status, values))

    commander.create_subscription(JointState, 'applied_voltage', watch_applied, SAMPLE_QOS)
    commander.create_subscription(DiagnosticArray, '/diagnostics', watch_diagnostics,
                                  DIAGNOSTICS_QOS)
    commander.start(sim.get_fully_qualified_name(), None)
    spin_until(held_then_dropped, '3 V held on applied_voltage, then 0 V')
    assert set(voltages) == {0.0, 3.0}
    first, last = voltages.index(3.0), len(voltages) - 1 - voltages[::-1].index(3.0)
    assert set(voltages[first:last + 1]) == {3.0}  # held without a gap until the timeout
    spin_until(timeout_reported, 'a diagnostics report of the command timeout')
    status, report = timeout_reported.result()
    assert status.level == b'\x02'  # ERROR while no controller answers
    assert status.message.startswith('no voltage_command')
    assert (report['mode'], report['commands_received']) == (
        'realtime', str(len(commander.answered)))
    assert report['applied_voltage'] == '0.0'


def test_realtime_tick_steps_missed_samples_and_counts_them(
        ros_context, add_node, wait_until, spin_until) -> None:
    values = {'mode': 'realtime', 'duration': 0.01, 'realtime.ground_truth_decimation': 1,
              'realtime.clock_decimation': 1}
    # Not spun: its own timer never fires, the test drives it with synthetic times [ns].
    sim = add_node(MotorSimNode(context=ros_context, namespace='/tick',
                                parameter_overrides=overrides(values)), spin=False)
    commander = add_node(Commander(lambda k: [], 1_000_000, answer_limit=0,
                                   context=ros_context, namespace='/tick'))
    commander.start(sim.get_fully_qualified_name(), 10)
    wait_until(lambda: all(publisher_of(sim, topic).get_subscription_count() > 0
                           for topic in RECORDED + ('encoder',)), 'the recorders to match')
    start_ns = 123_456_789
    sim.realtime_tick(start_ns)  # sample 0
    sim.realtime_tick(start_ns + 999_999)  # nothing due yet
    sim.realtime_tick(start_ns + 1_000_000)  # sample 1, on time
    sim.realtime_tick(start_ns + 5_500_000)  # samples 2..5: 3 missed deadlines
    sim.realtime_tick(start_ns + 60_000_000)  # samples 6..10 (duration): 4 more
    spin_until(commander.done, 'the final sample and the final diagnostics')
    assert_matches_core(commander, SimSettings.from_parameters(values))
    diagnostics = final_diagnostics(commander)
    assert diagnostics['missed_ticks'] == '7'
    assert diagnostics['sample'] == '10'


def command(k: int, voltage: float, offset_ns: int = 0) -> JointState:
    """Return the command of sample k at 1 kHz [V], its stamp ``offset_ns`` off t_k."""
    msg = JointState(name=['motor'], effort=[voltage])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(
        k * 1_000_000 + offset_ns, 1_000_000_000)
    return msg


def test_realtime_applies_the_current_command_and_drops_stale_ones(
        ros_context, add_node, wait_until, spin_until) -> None:
    values = {'mode': 'realtime', 'duration': 0.01}
    # Not spun: the test drives ticks and command arrivals with synthetic times [ns].
    sim = add_node(MotorSimNode(context=ros_context, namespace='/stale',
                                parameter_overrides=overrides(values)), spin=False)
    commander = add_node(Commander(lambda k: [], 1_000_000, answer_limit=0,
                                   context=ros_context, namespace='/stale'))
    commander.start(sim.get_fully_qualified_name(), 10)
    wait_until(lambda: all(publisher_of(sim, topic).get_subscription_count() > 0
                           for topic in RECORDED + ('encoder',)), 'the recorders to match')
    start = 10**12
    ms = 1_000_000
    sim.realtime_tick(start)  # sample 0
    sim.receive_command(command(0, 2.0), start + ms // 5)  # in time
    sim.realtime_tick(start + ms)  # sample 1: no command for it
    sim.realtime_tick(start + 2 * ms)  # sample 2
    sim.receive_command(command(1, 9.0), start + 2 * ms + 1)  # stale: sample 2 is current
    sim.receive_command(command(2, -3.0), start + 3 * ms + ms // 2)  # late: applied
    sim.receive_command(command(5, 7.0), start + 3 * ms + ms // 2)  # not published yet
    sim.receive_command(command(2, 7.0, offset_ns=1), start + 3 * ms + ms // 2)  # off grid
    sim.realtime_tick(start + 4 * ms)  # samples 3 and 4: one tick missed
    sim.realtime_tick(start + 10 * ms)  # samples 5..10: five more
    spin_until(commander.done, 'the final sample and the final diagnostics')
    applied = [sample[4][0] for sample in commander.unique(commander.applied)]
    assert applied == [0.0, 2.0, 2.0] + [-3.0] * 8  # 9 V (stale) and 7 V never applied
    diagnostics = final_diagnostics(commander)
    expected = {
        'commands_received': '5', 'commands_in_time': '1', 'late_commands': '1',
        'commands_stale': '1', 'commands_unmatched': '2',
        # Deadlines of samples 0..9 (first answered: 0); only sample 0's command was in time.
        'deadlines': '10', 'deadline_misses': '9', 'missed_ticks': '6',
        'first_answered_sample': '0', 'command_timeouts': '0'}
    assert {key: diagnostics[key] for key in expected} == expected
    assert diagnostics['level'] == '1'  # warns about the stale, late and missed ones
    # Off the loop's path in real time (the defaults): every 10th sample and the last one.
    assert [sample[0] for sample in commander.truth] == [0, 10 * ms]
    # /clock is KEEP_LAST 1 and the ticks came before any spin: the latest is what is left.
    assert set(commander.clock) <= {0, 10 * ms} and commander.clock[-1] == 10 * ms


@pytest.mark.parametrize(('mode', 'depth'), [('lockstep', SAMPLE_QOS.depth), ('realtime', 1)])
def test_command_queue_depth(ros_context, add_node, mode: str, depth: int) -> None:
    sim = add_node(MotorSimNode(context=ros_context, parameter_overrides=overrides(
        {'mode': mode})), spin=False)
    subscription = next(s for s in sim.subscriptions
                        if s.topic_name == sim.resolve_topic_name('voltage_command'))
    assert subscription.qos_profile.depth == depth
    assert subscription.qos_profile.reliability == SAMPLE_QOS.reliability
