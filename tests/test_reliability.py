"""Reliability of the closed loop in one process (issue 7).

Bad input, a node that dies or restarts, a change of the motor, invalid parameters. Every
graph test runs the lock-step loop -- ``motor_sim``, ``estimator`` and ``controller``
in the one SingleThreadedExecutor of conftest.py, in a namespace of their own -- with a probe
that records every message of every topic of that graph. The simulator is added to the
executor only once every publisher of the graph has matched every subscription of its
topic, so no sample is lost to discovery, and its resend safety net is pushed out of reach:
a stalled loop fails the test instead of being rescued. The motor is the paper's, noise-free
(the simulator's defaults), so that (re-)identification is quick and exact.

The controller's estimate timeout is a wall-clock deadline. A live estimator answers every
sample, so the phases with a live estimator run with a timeout no healthy run reaches
(``LONG_TIMEOUT``): a stall of the VM cannot add a fallback there, and the number of switches
is asserted exactly. While the estimator is missing the timeout is ``SHORT_TIMEOUT``, set at
run time as an operator may. Waits end on Futures or predicates; their timeouts only bound
a hang, and nothing here asserts how long anything took.

What in-process tests cannot show (a SIGKILLed process, signals to the recorder, a long
real-time run) belongs to the bring-up's tests.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field
import functools
import math
from pathlib import Path
import re
from typing import Any, Callable, cast, Dict, List, Optional, Sequence, Tuple
import uuid

from adaptive_pd.node import ControllerNode
from algebraic_estimator.node import EstimatorNode
from dc_motor_common.ros_common import DIAGNOSTICS_QOS, EVENTS_QOS, LATCHED_QOS, SAMPLE_QOS
from dc_motor_sim import MotorParameters
from dc_motor_sim.node import MotorSimNode
from dc_motor_testing import joint_state, stamp_ns
from diagnostic_msgs.msg import DiagnosticArray
import pytest
from rcl_interfaces.msg import SetParametersResult
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String
import yaml

pytestmark = pytest.mark.graph

NS_PER_S = 1_000_000_000
PERIOD_NS = 1_000_000  # the simulator's default sample time, 1 ms
VOLTAGE_LIMIT = 10.0  # V, the simulator's and the controller's default
PAPER = MotorParameters()  # Table 1: A = 61.13, B = 15.15, mu = 34.74
A_DESIGN = 10.0  # 1/s, the controller's default double pole
KP0 = A_DESIGN ** 2 / 1.0  # V/rad, the initial gain from A0 = 1
LONG_TIMEOUT = 60.0  # s (wall): an estimate timeout that a live estimator never reaches
SHORT_TIMEOUT = 0.02  # s (wall): the timeout while the estimator is missing
# Topics with one message per sample (or per answer), relative to the graph's namespace.
SAMPLE_TOPICS = ('encoder', 'applied_voltage', 'ground_truth', 'estimator/estimate',
                 'voltage_command', 'controller/state')


def unique(prefix: str) -> str:
    return f'{prefix}_{uuid.uuid4().hex[:8]}'


def numbers(msg: JointState) -> List[float]:
    return [*msg.position, *msg.velocity, *msg.effort]


def channels(msg: JointState) -> Dict[str, float]:
    """Return the named channels of an estimate or a state (name[i] labels position[i])."""
    return dict(zip(msg.name, msg.position))


def relative(value: float, truth: float) -> float:
    return abs(value / truth - 1.0)


def overrides(values: Dict[str, object]) -> List[Parameter]:
    return [Parameter(name, value=value) for name, value in values.items()]


# The probe ---------------------------------------------------------------------------------


class Probe(Node):
    """Records every message of every topic of one graph; completes Futures on cue."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(unique('test_probe'), **kwargs)
        self.messages: Dict[str, List[JointState]] = {topic: [] for topic in SAMPLE_TOPICS}
        self.ready: List[bool] = []
        self.events: List[str] = []
        self.parameters: List[JointState] = []
        self.diagnostics: Dict[str, List[Dict[str, str]]] = collections.defaultdict(list)
        self._watches: List[Tuple[str, Callable[[Any], bool], Future]] = []
        for topic in SAMPLE_TOPICS:
            self.create_subscription(
                JointState, topic, functools.partial(self._record, topic), SAMPLE_QOS)
        self.create_subscription(Bool, 'estimator/ready', self._on_ready, LATCHED_QOS)
        self.create_subscription(String, 'controller/events', self._on_event, EVENTS_QOS)
        self.create_subscription(
            JointState, 'ground_truth/parameters', self._on_parameters, LATCHED_QOS)
        self.create_subscription(
            DiagnosticArray, '/diagnostics', self._on_diagnostics, DIAGNOSTICS_QOS)

    def watch(self, topic: str, predicate: Callable[[Any], bool]) -> Future:
        """Future completed by the first later message of ``topic`` that satisfies it."""
        future = Future()
        self._watches.append((topic, predicate, future))
        return future

    def _check(self, topic: str, msg: Any) -> None:
        for watched, predicate, future in list(self._watches):
            if watched == topic and not future.done() and predicate(msg):
                future.set_result(msg)

    def _record(self, topic: str, msg: JointState) -> None:
        self.messages[topic].append(msg)
        self._check(topic, msg)

    def _on_ready(self, msg: Bool) -> None:
        self.ready.append(msg.data)

    def _on_event(self, msg: String) -> None:
        self.events.append(msg.data)
        self._check('controller/events', msg)

    def _on_parameters(self, msg: JointState) -> None:
        self.parameters.append(msg)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            values['_message'] = status.message
            self.diagnostics[status.name].append(values)
            self._check('/diagnostics', (status.name, values))

    # Reading the record ---------------------------------------------------------------

    def stamped(self, topic: str, start: int = 0) -> List[Tuple[int, JointState]]:
        return [(stamp_ns(msg), msg) for msg in self.messages[topic][start:]]

    def states(self, start: int = 0) -> List[Tuple[int, Dict[str, float]]]:
        return [(stamp, channels(msg)) for stamp, msg in self.stamped('controller/state', start)]

    def estimates(self, start: int = 0) -> List[Tuple[int, Dict[str, float]]]:
        return [(stamp, channels(msg))
                for stamp, msg in self.stamped('estimator/estimate', start)]

    def mark(self) -> Dict[str, int]:
        """Where each record ends now (to read what came later)."""
        return {topic: len(messages) for topic, messages in self.messages.items()}

    def last_run(self) -> Dict[str, int]:
        """Where each record of the latest time base starts: its last message stamped 0."""
        return {topic: max(index for index, msg in enumerate(messages) if stamp_ns(msg) == 0)
                for topic, messages in self.messages.items() if messages}

    def modes(self) -> List[Tuple[str, str, str]]:
        """(mode, switch_count, cause) of every event of the controller."""
        parsed = []
        for event in self.events:
            fields = dict(item.split('=', 1) for item in event.split(': ', 1)[0].split(' '))
            parsed.append((fields['mode'], fields['switch_count'], fields['cause']))
        return parsed


def assert_nothing_non_finite(probe: Probe, except_topics: Sequence[str] = ()) -> None:
    """Every number of every message on the sample topics is finite; voltages within limits.

    ``except_topics`` are topics the injector also publishes on: they are checked by the
    caller against what was injected.
    """
    for topic, messages in probe.messages.items():
        if topic in except_topics:
            continue
        for msg in messages:
            assert all(math.isfinite(value) for value in numbers(msg)), (topic, msg)
    for msg in probe.messages['applied_voltage']:
        assert abs(msg.effort[0]) <= VOLTAGE_LIMIT, msg
    for msg in probe.messages['ground_truth']:
        assert abs(msg.effort[0]) <= VOLTAGE_LIMIT, msg
    for _, state in probe.states():
        assert abs(state['voltage']) <= VOLTAGE_LIMIT, state


# The graph ---------------------------------------------------------------------------------


@dataclass
class Graph:
    """The nodes of one lock-step graph, and the means to run it."""

    context: Context
    executor: SingleThreadedExecutor
    namespace: str
    probe: Probe
    add_node: Callable[..., Node]
    wait_until: Callable[..., None]
    spin_until: Callable[..., None]
    nodes: Dict[str, Node] = field(default_factory=dict)

    @property
    def sim(self) -> MotorSimNode:
        return cast(MotorSimNode, self.nodes['sim'])

    @property
    def estimator(self) -> EstimatorNode:
        return cast(EstimatorNode, self.nodes['estimator'])

    @property
    def controller(self) -> ControllerNode:
        return cast(ControllerNode, self.nodes['controller'])

    def new_sim(self, duration: float, **values: object) -> MotorSimNode:
        """Make a simulator, not spun until ``start``: no sample before the graph matches."""
        encoder_subscribers = sum(
            1 for node in [*self.nodes.values(), self.probe] for sub in node.subscriptions
            if sub.topic_name == f'{self.namespace}/encoder')
        sim = MotorSimNode(context=self.context, namespace=self.namespace,
                           parameter_overrides=overrides({
                               'duration': duration,
                               'lockstep.wait_for_subscribers': encoder_subscribers,
                               'lockstep.resend_period': 3600.0, **values}))
        self.nodes['sim'] = self.add_node(sim, spin=False)
        return sim

    def new_estimator(self) -> EstimatorNode:
        node = EstimatorNode(context=self.context, namespace=self.namespace)
        self.nodes['estimator'] = self.add_node(node)
        return node

    def new_controller(self, estimate_timeout: float) -> ControllerNode:
        node = ControllerNode(context=self.context, namespace=self.namespace,
                              parameter_overrides=overrides(
                                  {'estimate_timeout': estimate_timeout}))
        self.nodes['controller'] = self.add_node(node)
        return node

    def unmatched(self) -> List[str]:
        """List the publishers that do not reach every subscription of their topic yet."""
        everyone = [*self.nodes.values(), self.probe]
        wanted = collections.Counter(sub.topic_name for node in everyone
                                     for sub in node.subscriptions)
        return [f'{node.get_name()} -> {pub.topic_name}' for node in everyone
                for pub in node.publishers
                if pub.get_subscription_count() < wanted.get(pub.topic_name, 0)]

    def match(self) -> None:
        self.wait_until(lambda: not self.unmatched(), 'the graph to match')

    def start(self) -> None:
        """Match everything, then let the simulator publish sample 0."""
        self.match()
        if 'estimator' in self.nodes:
            # ~/ready keeps one message: its latched False must be in before a True.
            self.wait_until(lambda: bool(self.probe.ready), 'the latched ready')
        self.executor.add_node(self.sim)

    def run_until(self, future: Future, what: str) -> Any:
        self.spin_until(future, what)
        return future.result()

    def state_at_or_after(self, stamp: int, what: str,
                          predicate: Callable[[Dict[str, float]], bool] = lambda _: True
                          ) -> int:
        """Spin until the controller has answered a sample at or after ``stamp``."""
        msg = self.run_until(self.probe.watch(
            'controller/state', lambda m: stamp_ns(m) >= stamp and predicate(channels(m))),
            what)
        return stamp_ns(msg)

    def run_to_the_end(self) -> None:
        """Spin until the simulator has finished and its last sample is answered."""
        sim_name = self.sim.get_fully_qualified_name()
        finished = self.run_until(self.probe.watch(
            '/diagnostics', lambda item: item[0] == sim_name
            and item[1]['_message'].startswith('finished')), 'the simulator to finish')
        final = int(finished[1]['sample']) * PERIOD_NS
        self.wait_until(lambda: any(stamp == final for stamp, _ in self.probe.states())
                        and any(stamp == final for stamp, _ in self.probe.estimates()),
                        'the answer to the final sample')

    def kill(self, role: str) -> Node:
        """Destroy a node in the middle of the run: what a killed process leaves behind."""
        node = self.nodes.pop(role)
        self.executor.remove_node(node)
        node.destroy_node()
        return node

    def diagnostics(self, role: str) -> Dict[str, str]:
        """Have the estimator or the controller publish its diagnostics now; return them.

        The message awaited is the one with the counters the node has now (not an older one
        of its 1 Hz timer still on its way).
        """
        node = cast(Any, self.nodes[role])
        name = node.get_fully_qualified_name()
        now = {key: str(value) for key, value in node.counters.items()}
        future = self.probe.watch('/diagnostics', lambda item: item[0] == name and all(
            item[1].get(key) == value for key, value in now.items()))
        node.publish_diagnostics()
        return self.run_until(future, f'the diagnostics of {name}')[1]

    def set_timeout(self, seconds: float) -> None:
        result = self.controller.set_parameters(
            [Parameter('estimate_timeout', value=seconds)])[0]
        assert result.successful, result.reason


@pytest.fixture
def graph(ros_context, executor, add_node, wait_until, spin_until):
    """Make a graph: estimator, controller and a probe now, the simulator to start later."""

    def make(duration: float, estimate_timeout: float = LONG_TIMEOUT,
             extra: Sequence[Callable[[Graph], Node]] = (), **sim_values: object) -> Graph:
        namespace = '/' + unique('reliability')
        probe = add_node(Probe(context=ros_context, namespace=namespace))
        built = Graph(ros_context, executor, namespace, probe, add_node, wait_until,
                      spin_until)
        built.new_estimator()
        built.new_controller(estimate_timeout)
        for make_node in extra:
            node = make_node(built)
            built.nodes[node.get_name()] = add_node(node)
        built.new_sim(duration, **sim_values)
        return built

    return make


# 1. Bad samples ------------------------------------------------------------------------

# Faults injected on encoder, keyed by the sample k whose applied_voltage cues them. The
# simulator publishes applied_voltage k, then encoder k, then waits for the command that
# answers k; the injector publishes at once, so its message comes before the loop's next one:
# ('next', x): encoder k + 1 with position x, before the simulator's own sample k + 1 (a
#     sensor that delivered a bad value: the nodes see it first);
# ('repeat', 0): the simulator's encoder sample k again, after it;
# ('back', n): a sample stamped n sample times before sample k, after it, with the position
#     of sample k - 1 (late: less than time_restart_threshold, 10 samples, back). Off the sample
#     grid it is a stamp never seen (out of order); on the grid it is an old sample again.
ENCODER_FAULTS: Dict[int, Tuple[str, float]] = {
    60: ('next', math.nan), 70: ('next', math.inf), 80: ('next', -math.inf),
    90: ('next', 1e300), 100: ('next', -1e300), 110: ('next', math.nan),
    120: ('repeat', 0), 130: ('repeat', 0),
    140: ('back', 2.5), 145: ('back', 3), 150: ('back', 4.5),
}
# Commands injected for sample k, before the controller's answer to it.
COMMAND_FAULTS: Dict[int, float] = {
    165: math.nan, 175: math.inf, 185: -math.inf, 195: 1e300, 205: 50.0, 215: -50.0}
# Sample time of the run: the last fault is followed by more than a pairing horizon (50
# samples) so that the estimator has discarded every half that never met its other half.
FAULT_RUN = 0.3


class Injector(Node):
    """Publishes the faults above on encoder and voltage_command, with the loop's QoS."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('test_injector', **kwargs)
        self.encoder = self.create_publisher(JointState, 'encoder', SAMPLE_QOS)
        self.command = self.create_publisher(JointState, 'voltage_command', SAMPLE_QOS)
        self.sent: List[Tuple[str, int, float]] = []  # (topic, stamp [ns], value)
        self._positions: Dict[int, float] = {}  # the simulator's encoder, rad
        self._repeated: set[int] = set()
        self.create_subscription(JointState, 'applied_voltage', self._on_applied, SAMPLE_QOS)
        self.create_subscription(JointState, 'encoder', self._on_encoder, SAMPLE_QOS)

    def _send_encoder(self, stamp: int, position: float) -> None:
        self.sent.append(('encoder', stamp, position))
        self.encoder.publish(joint_state(stamp, position=[position]))

    def _on_applied(self, msg: JointState) -> None:
        stamp = stamp_ns(msg)
        k = stamp // PERIOD_NS
        kind, value = ENCODER_FAULTS.get(k, ('', 0.0))
        if kind == 'next':
            self._send_encoder(stamp + PERIOD_NS, value)
        elif kind == 'back':
            self._send_encoder(stamp - round(value * PERIOD_NS),
                               self._positions[stamp - PERIOD_NS])
        if k in COMMAND_FAULTS:
            self.sent.append(('voltage_command', stamp, COMMAND_FAULTS[k]))
            self.command.publish(joint_state(stamp, effort=[COMMAND_FAULTS[k]]))

    def _on_encoder(self, msg: JointState) -> None:
        stamp = stamp_ns(msg)
        if stamp in self._positions or any(
                topic == 'encoder' and sent == stamp for topic, sent, _ in self.sent):
            return  # an injected sample, or the simulator's copy of a stamp already seen
        self._positions[stamp] = msg.position[0]
        k = stamp // PERIOD_NS
        if ENCODER_FAULTS.get(k, ('',))[0] == 'repeat' and k not in self._repeated:
            self._repeated.add(k)
            self.sent.append(('encoder', stamp, msg.position[0]))
            self.encoder.publish(msg)

    def count(self, topic: str, predicate: Callable[[float], bool]) -> int:
        return sum(1 for sent_topic, _, value in self.sent
                   if sent_topic == topic and predicate(value))


def log_lines(text: str, node: Node, fragment: str) -> int:
    """Count the log lines of ``node`` that contain ``fragment``."""
    logger = f'[{node.get_logger().name}]'
    return sum(1 for line in text.splitlines() if logger in line and fragment in line)


def test_bad_samples_in_a_running_loop_are_counted_logged_once_and_never_published(
        graph, capfd) -> None:
    g = graph(FAULT_RUN, extra=[lambda g: Injector(context=g.context, namespace=g.namespace)])
    injector = cast(Injector, g.nodes['test_injector'])
    g.start()
    g.run_to_the_end()
    probe = g.probe

    # Every sample of the run was stepped and answered, in order, whatever came in between.
    final = round(FAULT_RUN * NS_PER_S)
    stamps = list(range(0, final + 1, PERIOD_NS))
    assert [stamp for stamp, _ in probe.stamped('applied_voltage')] == stamps
    assert sorted({stamp for stamp, _ in probe.states()} & set(stamps)) == stamps

    # Nothing non-finite, nothing beyond the rails, from any node.
    assert_nothing_non_finite(probe, except_topics=('encoder', 'voltage_command'))
    # On the two shared topics the only non-finite or out-of-range values are the injected.
    huge = 1e9  # rad, far above any position of this run
    encoder = [msg.position[0] for msg in probe.messages['encoder']]
    assert sum(not math.isfinite(x) for x in encoder) == injector.count(
        'encoder', lambda x: not math.isfinite(x)) == 4
    assert sum(math.isfinite(x) and abs(x) > huge for x in encoder) == 2
    commands = [msg.effort[0] for msg in probe.messages['voltage_command']]
    assert sum(not math.isfinite(v) for v in commands) == injector.count(
        'voltage_command', lambda v: not math.isfinite(v)) == 3
    assert sum(math.isfinite(v) and abs(v) > VOLTAGE_LIMIT for v in commands) == 3
    # The controller's own answers (its ~/state) are finite and within the limits (above).

    # The simulator held the last valid command for a rejected one and clamped the others.
    applied = {stamp: msg.effort[0] for stamp, msg in probe.stamped('applied_voltage')}
    for k, value in COMMAND_FAULTS.items():
        stamp = k * PERIOD_NS
        expected = applied[stamp] if not math.isfinite(value) else math.copysign(
            VOLTAGE_LIMIT, value)
        assert applied[stamp + PERIOD_NS] == expected, (k, value)

    # None of it made the estimator lose readiness or the controller fall back.
    assert probe.ready == [False, True]
    assert [mode for mode, _, _ in probe.modes()] == ['initial', 'identified']
    final_estimate = probe.estimates()[-1][1]
    assert relative(final_estimate['A'], PAPER.A) < 1e-4
    assert relative(final_estimate['B'], PAPER.B) < 1e-4

    # Each node counted what it got.
    sim_values = probe.diagnostics[g.sim.get_fully_qualified_name()][-1]
    assert sim_values['commands_rejected_nonfinite'] == '3'
    assert sim_values['commands_clamped'] == '3'
    estimator = g.diagnostics('estimator')
    replaced = sum(1 for kind, _ in ENCODER_FAULTS.values() if kind == 'next')
    assert estimator['bridged'] == str(replaced)  # a bad position is bridged, not identified
    assert estimator['position_out_of_range'] == '2'
    # The simulator's own copy of a replaced sample (dropped as a second copy if it came
    # before its applied_voltage, discarded as unpaired if after), the repeats and the late
    # samples never meet an applied_voltage of their own.
    orphans = int(estimator['duplicate_halves']) + int(estimator['unpaired'])
    assert orphans == len(ENCODER_FAULTS)
    assert estimator['samples'] == str(len(stamps))
    assert all(estimator[key] == '0' for key in estimator
               if key.startswith('rejected') or key in ('core_errors', 'time_reversals',
                                                        'suppressed_non_finite'))
    controller = g.diagnostics('controller')
    assert controller['rejected_non_finite'] == '4'
    assert controller['position_out_of_range'] == '2'
    assert controller['out_of_order'] == '2'  # the late stamps off the grid
    # The simulator's own copy of a replaced sample is a repeat, as are the two repeats and
    # the late sample on the grid: each is answered again with the same command.
    assert controller['duplicates'] == str(replaced + 3)
    assert controller['estimate_timeouts'] == '0' and controller['time_reversals'] == '0'
    assert controller['switch_count'] == '1' and controller['mode'] == 'identified'

    # ... and logged each kind once.
    err = capfd.readouterr().err
    assert log_lines(err, g.sim, 'rejected voltage_command') == 1
    assert log_lines(err, g.sim, 'clamped') == 1
    assert log_lines(err, g.estimator, 'has no usable position') == 1  # bridged
    assert log_lines(err, g.estimator, 'beyond max_abs_position') == 1
    assert log_lines(err, g.estimator, 'came twice') == min(1, int(estimator['duplicate_halves']))
    assert log_lines(err, g.estimator, 'never met the other half') == min(
        1, int(estimator['unpaired']))
    assert log_lines(err, g.controller, 'has position nan') + log_lines(
        err, g.controller, 'has position inf') + log_lines(
        err, g.controller, 'has position -inf') == 1
    assert log_lines(err, g.controller, 'beyond max_abs_position') == 1
    assert log_lines(err, g.controller, 'came after') == 1  # out of order


# 2. The estimator dies -----------------------------------------------------------------

DEAD_SAMPLES = 10  # samples answered without an estimator before a new one is started


def test_a_dead_estimator_makes_the_controller_fall_back_and_a_new_one_switches_again(
        graph) -> None:
    g = graph(0.4)
    g.start()
    first_switch = g.state_at_or_after(0, 'the first switch', lambda s: s['switched'] == 1.0)
    g.state_at_or_after(first_switch + 20 * PERIOD_NS, 'samples after the switch')

    # The loop is paused (nothing spins): kill the estimator as a crash would.
    g.set_timeout(SHORT_TIMEOUT)
    killed_after = max(stamp for stamp, _ in g.probe.estimates())
    g.kill('estimator')
    mark = g.probe.mark()
    g.run_until(g.probe.watch('controller/state', lambda m: stamp_ns(m) >= killed_after
                              + DEAD_SAMPLES * PERIOD_NS), 'samples without an estimator')

    # A new estimator in the same namespace: it starts from A0, B0 on the running loop.
    g.new_estimator()
    g.match()
    restarted_at = g.state_at_or_after(0, 'an answer that uses the new estimator',
                                       lambda s: s['estimate_used'] == 1.0)
    g.set_timeout(LONG_TIMEOUT)  # the estimator is alive again (see the module docstring)
    g.run_to_the_end()
    probe = g.probe

    # Every sample was answered, with or without an estimate.
    final = round(0.4 * NS_PER_S)
    stamps = list(range(0, final + 1, PERIOD_NS))
    assert [stamp for stamp, _ in probe.stamped('applied_voltage')] == stamps
    assert sorted({stamp for stamp, _ in probe.states()}) == stamps
    assert_nothing_non_finite(probe)

    # The first sample after the kill that had no estimate was answered after the timeout
    # with the initial gains and no compensation, as was every sample until the new one.
    dead = [(stamp, state) for stamp, state in probe.states(mark['controller/state'])
            if stamp < restarted_at and state['estimate_used'] == 0.0]
    assert len(dead) >= DEAD_SAMPLES
    for _, state in dead:
        assert state['switched'] == 0.0 and state['compensation_on'] == 0.0
        assert state['kp'] == KP0 and state['compensation_voltage'] == 0.0
    assert probe.modes() == [('initial', '0', 'start'), ('identified', '1', 'change'),
                             ('initial', '1', 'change'), ('identified', '2', 'change')]
    assert f'fallback: stale estimate (no estimate within {SHORT_TIMEOUT:g} s)' in \
        probe.events[2]
    controller = g.diagnostics('controller')
    assert int(controller['estimate_timeouts']) >= DEAD_SAMPLES
    assert controller['switch_count'] == '2' and controller['mode'] == 'identified'

    # The new estimator re-identified the motor; the motor stayed in the range of the move.
    assert probe.ready == [False, True, False, True]
    final_estimate = probe.estimates()[-1][1]
    # Within the 1 %: joining a moving motor, the latched A, B are not always exact
    # to 1e-9 as from rest (up to 3e-4 off, depending on the sample it starts at).
    assert relative(final_estimate['A'], PAPER.A) < 0.01
    assert relative(final_estimate['B'], PAPER.B) < 0.01
    # Either set of gains makes the loop overdamped: the motor stays between where it
    # started (0 rad) and the end of the move (1.2 rad).
    positions = [msg.position[0] for msg in probe.messages['ground_truth']]
    print(f'dead estimator: killed after t = {killed_after / NS_PER_S:.3f} s, the new one '
          f'used from t = {restarted_at / NS_PER_S:.3f} s, {controller["estimate_timeouts"]} '
          f'timeouts, A and B off by {relative(final_estimate["A"], PAPER.A):.1e} and '
          f'{relative(final_estimate["B"], PAPER.B):.1e}, position in '
          f'[{min(positions):.4f}, {max(positions):.4f}] rad')
    assert 0.0 <= min(positions) and max(positions) <= 1.2


def test_a_dead_controller_stalls_the_simulator_until_a_new_one_answers(graph) -> None:
    resend = 0.05  # s (wall); the default is 0.5 s
    g = graph(0.2, **{'lockstep.resend_period': resend})
    g.start()
    first_switch = g.state_at_or_after(0, 'the first switch', lambda s: s['switched'] == 1.0)
    g.state_at_or_after(first_switch + 20 * PERIOD_NS, 'samples after the switch')

    g.kill('controller')

    def copies_of_the_newest() -> int:
        stamps = [stamp for stamp, _ in g.probe.stamped('encoder')]
        return stamps.count(stamps[-1])

    # Nothing answers: the simulator holds sample k and re-publishes it every resend period.
    g.wait_until(lambda: copies_of_the_newest() >= 3, 'two resends of the unanswered sample')
    waiting = g.probe.stamped('encoder')[-1][0]
    g.new_controller(LONG_TIMEOUT)
    g.match()
    g.run_to_the_end()
    probe = g.probe

    # Not one sample was skipped: the one that waited was stepped once it was answered.
    stamps = list(range(0, round(0.2 * NS_PER_S) + 1, PERIOD_NS))
    published = [stamp for stamp, _ in probe.stamped('applied_voltage')]
    assert published.count(waiting) >= 3  # sent, then re-sent while nothing answered
    assert list(dict.fromkeys(published)) == stamps  # in order, once each but for resends
    assert sorted({stamp for stamp, _ in probe.states()}) == stamps
    assert_nothing_non_finite(probe)
    # The estimator answered each resend with the same estimate again, so the new controller
    # had an estimate for the sample that waited and switched at once, from the initial gains.
    assert g.diagnostics('estimator')['republished'] != '0'
    assert probe.modes() == [('initial', '0', 'start'), ('identified', '1', 'change')] * 2
    controller = g.diagnostics('controller')
    assert controller['estimate_timeouts'] == '0' and controller['switch_count'] == '1'
    assert probe.ready == [False, True]


# 3. The simulator restarts -------------------------------------------------------------


def test_a_restarted_simulator_restarts_the_estimator_and_the_controller(graph) -> None:
    g = graph(0.3)
    g.start()
    first_switch = g.state_at_or_after(0, 'the first switch', lambda s: s['switched'] == 1.0)
    g.state_at_or_after(first_switch + 20 * PERIOD_NS, 'samples after the switch')

    # The loop is paused: kill the simulator and start a new one, whose time starts at 0.
    old_final = max(stamp for stamp, _ in g.probe.stamped('applied_voltage'))
    g.kill('sim')
    events_before = len(g.probe.events)
    duration = 0.1
    g.new_sim(duration)
    g.start()
    g.run_to_the_end()
    probe = g.probe
    mark = probe.last_run()

    # The new run was stepped and answered from 0, sample by sample.
    stamps = list(range(0, round(duration * NS_PER_S) + 1, PERIOD_NS))
    assert [s for s, _ in probe.stamped('applied_voltage', mark['applied_voltage'])] == stamps
    assert sorted({s for s, _ in probe.states(mark['controller/state'])}) == stamps
    assert old_final > stamps[10]  # a step back far beyond time_restart_threshold
    assert_nothing_non_finite(probe)

    # The estimator started over (ready fell) and re-identified the motor from rest.
    assert probe.ready == [False, True, False, True]
    estimates = probe.estimates(mark['estimator/estimate'])
    assert estimates[0][1]['ready'] == 0.0
    final_estimate = estimates[-1][1]
    assert relative(final_estimate['A'], PAPER.A) < 1e-4
    assert relative(final_estimate['B'], PAPER.B) < 1e-4
    estimator = g.diagnostics('estimator')
    assert estimator['time_reversals'] == '1' and estimator['identifications'] == '2'

    # The controller restarted (initial gains, switch count 0) and switched again.
    assert probe.modes() == [('initial', '0', 'start'), ('identified', '1', 'change'),
                             ('initial', '0', 'restart'), ('identified', '1', 'change')]
    assert len(probe.events) == events_before + 2
    assert probe.events[2].startswith('stamp=0.000000000 ')
    controller = g.diagnostics('controller')
    assert controller['time_reversals'] == '1' and controller['estimate_timeouts'] == '0'
    assert controller['mode'] == 'identified' and controller['switch_count'] == '1'


# 4. A load change ----------------------------------------------------------------------

# B stays clear of 2a = 20 1/s, where the law's kv = (2a - B)/A reaches zero and the
# identified gains would be refused.
NEW_LOAD = MotorParameters(A=80.0, B=18.0, mu=PAPER.mu)
CHANGE_AT = 150  # sample after which the new load acts (t = 0.15 s)


class Cue(Node):
    """Calls ``action`` once, when the simulator has published sample ``k`` and waits."""

    def __init__(self, k: int, action: Callable[[], None], **kwargs: Any) -> None:
        super().__init__(unique('test_cue'), **kwargs)
        self._stamp = k * PERIOD_NS
        self._action: Optional[Callable[[], None]] = action
        self.create_subscription(JointState, 'applied_voltage', self._on_applied, SAMPLE_QOS)

    def _on_applied(self, msg: JointState) -> None:
        if self._action is not None and stamp_ns(msg) == self._stamp:
            action, self._action = self._action, None
            action()


def first(items: List[Tuple[int, Dict[str, float]]], predicate: Callable[[Dict[str, float]],
          bool], after: int) -> Optional[int]:
    return next((stamp for stamp, values in items if stamp > after and predicate(values)), None)


def test_a_load_change_is_reidentified_and_the_controller_switches_to_the_new_gains(
        graph) -> None:
    results: List[SetParametersResult] = []

    def change_load(g: Graph) -> Node:
        # Set from a callback while the simulator waits for the answer to CHANGE_AT, so that
        # the change acts from the same sample in every run.
        return Cue(CHANGE_AT, lambda: results.extend(g.sim.set_parameters(
            overrides({'A': NEW_LOAD.A, 'B': NEW_LOAD.B}))),
            context=g.context, namespace=g.namespace)

    g = graph(0.45, extra=[change_load])
    g.start()
    g.run_to_the_end()
    probe = g.probe
    assert results and all(result.successful for result in results), results
    assert_nothing_non_finite(probe)

    latched = [(stamp_ns(msg), channels(msg)) for msg in probe.parameters]
    assert [(values['A'], values['B']) for _, values in latched] == [
        (PAPER.A, PAPER.B), (NEW_LOAD.A, NEW_LOAD.B)]
    changed = latched[-1][0]
    assert changed == CHANGE_AT * PERIOD_NS
    estimates = probe.estimates()
    states = probe.states()
    fell = first(estimates, lambda e: e['ready'] == 0.0, changed)
    assert fell is not None, 'the estimator never noticed the change'
    rose = first(estimates, lambda e: e['ready'] == 1.0, fell)
    assert rose is not None, 'the estimator did not re-identify within the run'
    switched = first(states, lambda s: s['switch_count'] == 2.0 and s['switched'] == 1.0,
                     changed)
    assert switched is not None, 'the controller did not switch again within the run'

    assert probe.ready == [False, True, False, True]
    final_estimate = estimates[-1][1]
    assert relative(final_estimate['A'], NEW_LOAD.A) < 0.01
    assert relative(final_estimate['B'], NEW_LOAD.B) < 0.01
    assert g.diagnostics('estimator')['parameter_changes'] == '1'
    assert probe.modes() == [('initial', '0', 'start'), ('identified', '1', 'change'),
                             ('initial', '1', 'change'), ('identified', '2', 'change')]
    assert 'fallback: estimator not ready' in probe.events[2]
    final_state = states[-1][1]
    assert relative(final_state['kp'], A_DESIGN ** 2 / NEW_LOAD.A) < 0.01
    # B = 20 1/s = 2a puts kv = (2a - B)/A on its bound 0 (the law refuses kv <= 0): it is
    # compared with the scale of the gain, 2a/A, not with its value.
    kv_scale = 2.0 * A_DESIGN / NEW_LOAD.A
    assert abs(final_state['kv'] - (2 * A_DESIGN - NEW_LOAD.B) / NEW_LOAD.A) < 0.01 * kv_scale

    def ms(stamp: int) -> str:
        return f'{(stamp - changed) / 1e6:.0f} ms'

    print(f'load change A {PAPER.A:g} -> {NEW_LOAD.A:g}, B {PAPER.B:g} -> {NEW_LOAD.B:g} at '
          f't = {changed / NS_PER_S:.3f} s (sim time): estimator not ready after {ms(fell)}, '
          f'ready again after {ms(rose)} (A, B off by '
          f'{relative(final_estimate["A"], NEW_LOAD.A):.1e}, '
          f'{relative(final_estimate["B"], NEW_LOAD.B):.1e}), controller switched after '
          f'{ms(switched)} to '
          f'kp = {final_state["kp"]:.6g} V/rad, kv = {final_state["kv"]:.3g} V s/rad')


# 5. Invalid parameters -----------------------------------------------------------------

# (package, executable, parameter, value as on the command line)
INVALID_AT_START = [
    ('dc_motor_sim', 'motor_sim', 'sample_time', '0.0'),
    ('dc_motor_sim', 'motor_sim', 'mu', '-1.0'),
    ('algebraic_estimator', 'estimator', 'noise_floor', '0.0'),
    ('algebraic_estimator', 'estimator', 'max_abs_position', '-1.0'),
    ('adaptive_pd', 'controller', 'voltage_limit', '0.0'),
    ('adaptive_pd', 'controller', 'B0', '30.0'),  # a = 10 must be > B0/2
]


@pytest.mark.parametrize('how', ['argument', 'params-file'])
@pytest.mark.parametrize(('package', 'executable', 'parameter', 'value'), INVALID_AT_START,
                         ids=[f'{exe}-{name}' for _, exe, name, _ in INVALID_AT_START])
def test_an_invalid_parameter_at_start_names_it_and_exits_non_zero(
        node_process, tmp_path: Path, how: str, package: str, executable: str,
        parameter: str, value: str) -> None:
    if how == 'argument':
        args = ['-p', f'{parameter}:={value}']
    else:
        path = tmp_path / 'invalid.yaml'
        path.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
            parameter: yaml.safe_load(value)}}}))
        args = ['--params-file', str(path)]
    process = node_process(package, executable, [
        '--ros-args', '-r', f'__node:={unique(executable)}', *args])
    code = process.wait()
    stderr = process.stderr
    assert code == 2, stderr  # non-zero: 2, as each main() documents
    message = stderr.split(f'{executable}: invalid parameter:', 1)
    assert len(message) == 2, stderr
    assert parameter in message[1].splitlines()[0]
    assert 'Traceback' not in stderr


# (role, parameter, value, what the reason must say besides the parameter's name)
INVALID_AT_RUN_TIME = {
    'sim': [('A', -1.0, 'out of range'), ('mu', math.inf, 'out of range'),
            ('voltage_limit', 5.0, 'read-only')],
    'estimator': [('pairing_horizon', 0, 'out of range'),
                  ('max_abs_position', 1e200, 'out of range'), ('A0', 2.0, 'read-only')],
    'controller': [('estimate_timeout', 0.0, 'out of range'),
                   ('estimate_timeout', math.nan, 'out of range'),
                   ('max_abs_position', 1.0, 'read-only')],
}


@pytest.mark.parametrize('role', list(INVALID_AT_RUN_TIME))
def test_an_invalid_change_at_run_time_is_rejected_with_the_reason(
        ros_context, add_node, wait_until, spin_until, role: str) -> None:
    namespace = '/' + unique('parameters')
    make = {'sim': MotorSimNode, 'estimator': EstimatorNode, 'controller': ControllerNode}
    node = add_node(make[role](context=ros_context, namespace=namespace))
    client_node = add_node(Node(unique('test_client'), context=ros_context))
    client = AsyncParameterClient(client_node, node.get_fully_qualified_name())
    wait_until(client.services_are_ready, f'the parameter services of {role}')
    for name, value, reason in INVALID_AT_RUN_TIME[role]:
        before = node.get_parameter(name).value
        future = client.set_parameters([Parameter(name, value=value)])
        spin_until(future, f'the answer to {name} = {value!r}')
        result: SetParametersResult = future.result().results[0]
        assert not result.successful, (name, value)
        assert re.search(rf'\b{re.escape(name)}\b', result.reason), result.reason
        assert reason in result.reason, result.reason
        assert node.get_parameter(name).value == before
    # A value of the wrong type is refused by rclpy itself, whose reason names only the types.
    future = client.set_parameters([Parameter(INVALID_AT_RUN_TIME[role][0][0], value='x')])
    spin_until(future, 'the answer to a string')
    result = future.result().results[0]
    assert not result.successful and 'Wrong parameter type' in result.reason
