"""The node's /diagnostics report (refilled, waiting for the safe point) and publish_if_heard."""

import os
from typing import Iterator, List, Tuple

from dc_motor_common.node_parts import Diagnostics, publish_if_heard, publisher
from dc_motor_common.ros_common import DIAGNOSTICS_QOS
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import String

TIMEOUT = 20.0  # s of wall time before a test gives up waiting

Report = List[Tuple[str, str]]


@pytest.fixture
def context() -> Iterator[Context]:
    """Give one test a Context of the session's domain (conftest.py)."""
    context = Context()
    rclpy.init(context=context, domain_id=int(os.environ['ROS_DOMAIN_ID']))
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


class Probe:
    """A node with a Diagnostics, and a subscriber of what it publishes."""

    def __init__(self, context: Context, wait_for_safe_point: bool) -> None:
        self.node = Node('diagnosed', namespace='/node_parts', context=context)
        self.listener = Node('listener', namespace='/node_parts', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.listener)
        self.received: List[Report] = []
        self.reports = 0
        self.future = Future()
        self.listener.create_subscription(DiagnosticArray, '/diagnostics', self._on_message,
                                          DIAGNOSTICS_QOS)
        self.diagnostics = Diagnostics(self.node, 'test', dict, self._report,
                                       wait_for_safe_point=wait_for_safe_point)

    def _report(self) -> None:
        self.reports += 1
        self.diagnostics.publish(DiagnosticStatus.OK, 'report', {'count': str(self.reports)})

    def _on_message(self, msg: DiagnosticArray) -> None:
        self.received.append([(pair.key, pair.value) for pair in msg.status[0].values])
        if not self.future.done():
            self.future.set_result(True)

    def spin_until(self, predicate, what: str) -> None:
        """Spin one callback at a time until ``predicate()``; fail naming ``what``."""
        clock = self.node.get_clock()
        start = clock.now()
        while not predicate():
            if (clock.now() - start).nanoseconds > TIMEOUT * 1e9:
                pytest.fail(f'gave up after {TIMEOUT} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.1)

    def receive(self, count: int) -> None:
        self.spin_until(lambda: len(self.received) >= count, f'{count} report(s)')

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.listener.destroy_node()


@pytest.fixture
def probe(context: Context, request) -> Iterator[Probe]:
    probe = Probe(context, request.param)
    try:
        yield probe
    finally:
        probe.close()


@pytest.mark.parametrize('probe', [False], indirect=True, ids=['at-once'])
def test_refilled_messages_carry_each_report_as_published(probe) -> None:
    probe.spin_until(lambda: probe.diagnostics.publisher.get_subscription_count() > 0,
                     'the listener')
    probe.diagnostics.publish(DiagnosticStatus.OK, 'first', {'a': '1', 'b': '2'})
    probe.diagnostics.publish(DiagnosticStatus.WARN, 'second', {'b': '3', 'c': '4'})
    probe.receive(2)
    assert probe.received[:2] == [[('a', '1'), ('b', '2')], [('b', '3'), ('c', '4')]]


@pytest.mark.parametrize('probe', [True], indirect=True, ids=['safe-point'])
def test_a_due_report_waits_for_the_safe_point(probe) -> None:
    probe.spin_until(lambda: probe.diagnostics.due, 'the report to fall due')
    assert probe.reports == 0
    probe.diagnostics.safe_point()
    assert (probe.reports, probe.diagnostics.due) == (1, False)
    probe.receive(1)
    assert probe.received[0] == [('count', '1')]
    probe.diagnostics.safe_point()  # nothing due: nothing published
    assert probe.reports == 1


@pytest.mark.parametrize('probe', [True], indirect=True, ids=['no-safe-point'])
def test_a_due_report_goes_out_without_a_safe_point(probe) -> None:
    probe.spin_until(lambda: probe.diagnostics.due, 'the report to fall due')
    probe.spin_until(lambda: probe.reports == 1, 'the report without a safe point')
    assert not probe.diagnostics.due
    probe.receive(1)


@pytest.mark.parametrize('probe', [False], indirect=True, ids=['at-once'])
def test_publish_if_heard_publishes_only_to_a_matched_subscription(probe) -> None:
    topic = publisher(probe.node, String, 'heard', DIAGNOSTICS_QOS)
    assert not publish_if_heard(topic, String(data='nobody'))
    heard: List[str] = []
    probe.listener.create_subscription(String, 'heard', lambda msg: heard.append(msg.data),
                                       DIAGNOSTICS_QOS)
    probe.spin_until(lambda: topic.get_subscription_count() > 0, 'the subscription')
    assert publish_if_heard(topic, String(data='somebody'))
    probe.spin_until(lambda: bool(heard), 'the message')
    assert heard == ['somebody']
