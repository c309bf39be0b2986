"""Pytest fixtures for in-process node tests: one rclpy Context and one executor per test.

The test-only package of the workspace: every test folder imports these fixtures from its
``conftest.py`` (``from dc_motor_testing import ros_context, ...``) rather than keeping a copy,
and every package whose tests use it declares it as a ``test_depend``; no runtime code imports
it. Usage::

    def test_something(ros_context, add_node, wait_until, spin_until):
        sim = add_node(MotorSimNode(context=ros_context))
        probe = add_node(Node('probe', context=ros_context))
        publisher = probe.create_publisher(...)
        wait_until(lambda: publisher.get_subscription_count() > 0, 'discovery')
        done = Future()          # completed by a subscription callback
        spin_until(done, 'the last sample')

- ``ros_context``: a fresh ``rclpy.Context`` initialized with the session's ROS_DOMAIN_ID
  (set by the top-level conftest.py). At teardown it fails the test if a node of this context
  is still alive, or if the test left the default context initialized.
- ``executor``: a ``SingleThreadedExecutor`` of that context.
- ``add_node(node, spin=True)``: adds the node to the executor (unless ``spin=False``) and
  destroys it at teardown; returns the node.
- ``spin_until(future, what, timeout_sec=20.0)``: spins until the future is done, else fails
  the test naming ``what``. The timeout only bounds a hang; nothing is asserted about time.
- ``wait_until(predicate, what, timeout_sec=20.0)``: completes a Future from a 10 ms wall
  timer once ``predicate()`` is true (discovery, graph changes), spinning meanwhile.

Helpers for the tests' own messages: ``stamp_ns(msg)`` (a stamped message's time, ns) and
``joint_state(stamp, position=(), effort=())`` (a JointState of the joint ``motor``).
"""

from __future__ import annotations

import gc
import os
from typing import Any, Callable, Iterator, List, Sequence, TypeVar

from dc_motor_common.ros_common import stamp_to_ns, time_msg
import pytest
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState

NodeT = TypeVar('NodeT', bound=Node)


def stamp_ns(msg: Any) -> int:
    """Return the header stamp of a message as an integer time [ns]."""
    return stamp_to_ns(msg.header.stamp)


def joint_state(stamp: int, position: Sequence[float] = (),
                effort: Sequence[float] = ()) -> JointState:
    """Return a JointState of the joint ``motor`` stamped ``stamp`` [ns]."""
    msg = JointState(name=['motor'], position=list(position), effort=list(effort))
    msg.header.stamp = time_msg(stamp)
    return msg


# Period [s] of the wall timer that polls a wait_until predicate.
_POLL_PERIOD = 0.01


def _is_alive(node: Node) -> bool:
    """Tell whether ``node`` still owns its rcl handle (destroy_node was not called)."""
    try:
        with node.handle:
            return True
    except Exception:  # InvalidHandle once destroyed; AttributeError if __init__ failed early
        return False


def _live_nodes(context: Context) -> List[Node]:
    gc.collect()
    return [obj for obj in gc.get_objects()
            if isinstance(obj, Node) and getattr(obj, '_context', None) is context
            and _is_alive(obj)]


@pytest.fixture
def ros_context() -> Iterator[Context]:
    """Fresh Context per test on the session's domain; fails on leaked nodes."""
    default_was_ok = rclpy.ok()
    context = Context()
    rclpy.init(context=context, domain_id=int(os.environ['ROS_DOMAIN_ID']))
    try:
        yield context
    finally:
        leaked = _live_nodes(context)
        for node in leaked:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    if leaked:
        names = ', '.join(node.get_name() for node in leaked)
        pytest.fail(f'test leaked nodes: {names}')
    if rclpy.ok() and not default_was_ok:
        rclpy.try_shutdown()
        pytest.fail('test left the default rclpy context initialized')


@pytest.fixture
def executor(ros_context: Context) -> Iterator[SingleThreadedExecutor]:
    """Provide a SingleThreadedExecutor of the test's context."""
    executor = SingleThreadedExecutor(context=ros_context)
    try:
        yield executor
    finally:
        executor.shutdown(timeout_sec=5.0)


@pytest.fixture
def add_node(executor: SingleThreadedExecutor) -> Iterator[Callable[..., Node]]:
    """Register a node: spun by the executor (unless spin=False), destroyed at teardown."""
    nodes: List[Node] = []

    def add(node: NodeT, spin: bool = True) -> NodeT:
        nodes.append(node)
        if spin:
            executor.add_node(node)
        return node

    try:
        yield add
    finally:
        for node in reversed(nodes):
            executor.remove_node(node)
            node.destroy_node()


@pytest.fixture
def spin_until(executor: SingleThreadedExecutor) -> Callable[..., None]:
    """Spin until a Future is done; fail the test (naming what) if it never is."""

    def spin(future: Future, what: str, timeout_sec: float = 20.0) -> None:
        executor.spin_until_future_complete(future, timeout_sec=timeout_sec)
        if not future.done():
            pytest.fail(f'gave up after {timeout_sec} s waiting for {what}')

    return spin


@pytest.fixture
def wait_until(ros_context: Context, executor: SingleThreadedExecutor,
               spin_until: Callable[..., None]) -> Iterator[Callable[..., None]]:
    """Spin until a predicate holds, checked from a wall timer that completes a Future."""
    waiter = Node('test_waiter', context=ros_context, start_parameter_services=False)
    executor.add_node(waiter)
    wall = Clock(clock_type=ClockType.STEADY_TIME)

    def wait(predicate: Callable[[], bool], what: str, timeout_sec: float = 20.0) -> None:
        if predicate():
            return
        future = Future()

        def check() -> None:
            if not future.done() and predicate():
                future.set_result(True)

        timer = waiter.create_timer(_POLL_PERIOD, check, clock=wall)
        try:
            spin_until(future, what, timeout_sec)
        finally:
            waiter.destroy_timer(timer)

    try:
        yield wait
    finally:
        executor.remove_node(waiter)
        waiter.destroy_node()
