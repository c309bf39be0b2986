"""The worker processes of the graph benchmarks: the ping loop and the graph on one executor.

``python scripts/graph_bench.py --worker hop ROLE ...`` runs :func:`hop_worker` (a part of the
three-hop JointState ping loop, the raw rclpy ceiling) and ``--worker graph ...`` runs
:func:`graph_worker` (the three nodes, or one, on one executor); ``scripts/graph_bench.py``
says what each measures.
"""

from __future__ import annotations

from dataclasses import replace
import gc
import json
from pathlib import Path
import signal
import time
from typing import Any, Callable, Dict, List, Optional

#: Sample time of every run [s] (the configs' 1 kHz).
SAMPLE_TIME = 1e-3
#: The ping loop re-sends a message that did not come back within this long [s]: the first
#: message of a fresh graph may be lost before discovery completes.
_HOP_RESEND = 0.5
_SPIN_TIMEOUT = 0.1
_NS_PER_S = 1_000_000_000


def make_executor(kind: str, context: Any = None) -> Any:
    """Return rclpy's SingleThreadedExecutor ('single', what the nodes use) or 'events'.

    'events' is rclpy's experimental EventsExecutor (C++), spun with ``spin_once`` as well
    (its ``spin()`` hung holding the GIL here): a what-if for the graph's executor.
    """
    if kind == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor(context=context)


def spin_until(executor: Any, done: Callable[[], bool], timeout_s: float) -> bool:
    """Spin as the nodes' main() does until ``done()``; False on timeout."""
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=_SPIN_TIMEOUT)
    return True


def hop_worker(role: str, loops: int, warmup: int, timeout_s: float, kind: str) -> int:
    """Run one part of the three-hop ping loop (or all of it: role 'all')."""
    import rclpy
    from rclpy.event_handler import PublisherEventCallbacks
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from dc_motor_common.ros_common import LATEST_QOS, SAMPLE_QOS

    quiet = PublisherEventCallbacks(use_default_callbacks=False)

    class Relay(Node):
        """Answers every message of ``source`` with a new one on ``target``.

        With ``forward`` the new message also goes to that callable right after it is
        published, and nothing subscribes ``source`` (``subscribe`` False): the direct
        hand-over of adaptive_loop.
        """

        def __init__(self, name: str, source: str, target: str, subscribe: bool = True,
                     forward: Optional[Callable[[Any], None]] = None) -> None:
            super().__init__(name)
            self._publisher = self.create_publisher(JointState, target, SAMPLE_QOS,
                                                    event_callbacks=quiet)
            self._forward = forward
            if subscribe:
                self.create_subscription(JointState, source, self.on_message, SAMPLE_QOS)

        def on_message(self, msg: Any) -> None:
            out = JointState(name=list(msg.name), position=[float(msg.position[0])])
            out.header.stamp = msg.header.stamp
            self._publisher.publish(out)
            if self._forward is not None:
                self._forward(out)

    class RealtimeSource(Node):
        """Sends sample k at start + k h from a wall timer; counts answers in time."""

        def __init__(self, rate_hz: float, samples: int) -> None:
            super().__init__('hop_source')
            self._publisher = self.create_publisher(JointState, 'hop1', SAMPLE_QOS,
                                                    event_callbacks=quiet)
            self.create_subscription(JointState, 'hop3', self._on_back, LATEST_QOS)
            self.period_ns = round(_NS_PER_S / rate_hz)
            self.samples = samples
            self.k = -1
            self.start_ns = 0
            self.sent_ns: Dict[int, int] = {}
            self.in_time: set[int] = set()
            self.latency_ns: List[int] = []
            self.done = False
            self.timer = self.create_timer(1.0 / rate_hz, self.tick)

        def tick(self) -> None:
            now = time.monotonic_ns()
            if self.k < 0:
                self.start_ns = now
                self.timer.reset()
            due = 0 if self.k < 0 else (now - self.start_ns) // self.period_ns
            if due <= self.k:
                return
            self.k = min(int(due), self.samples)
            if self.k >= self.samples:
                self.done = True
                return
            msg = JointState(name=['motor'], position=[float(self.k)])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(
                self.k * self.period_ns, _NS_PER_S)
            self.sent_ns[self.k] = time.monotonic_ns()
            self._publisher.publish(msg)

        def _on_back(self, msg: Any) -> None:
            now = time.monotonic_ns()
            k = int(msg.position[0])
            if k in self.sent_ns and k not in self.in_time:
                self.latency_ns.append(now - self.sent_ns.pop(k))
                if k == self.k and now < self.start_ns + (k + 1) * self.period_ns:
                    self.in_time.add(k)

    class Source(Node):
        """Sends sample k, waits for it to come back, sends k + 1; times each loop."""

        def __init__(self) -> None:
            super().__init__('hop_source')
            self._publisher = self.create_publisher(JointState, 'hop1', SAMPLE_QOS,
                                                    event_callbacks=quiet)
            self.create_subscription(JointState, 'hop3', self._on_back, SAMPLE_QOS)
            self.k = 0
            self.sent_ns = 0
            self.loop_ns: List[int] = []
            self.resends = 0
            self.done = False

        def send(self) -> None:
            msg = JointState(name=['motor'], position=[float(self.k)])
            stamp_ns = self.k * round(SAMPLE_TIME * _NS_PER_S)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, _NS_PER_S)
            self.sent_ns = time.monotonic_ns()
            self._publisher.publish(msg)

        def _on_back(self, msg: Any) -> None:
            if int(msg.position[0]) != self.k:
                return  # the answer to a re-sent copy
            self.loop_ns.append(time.monotonic_ns() - self.sent_ns)
            self.k += 1
            if self.k >= warmup + loops:
                self.done = True
                return
            self.send()

        def check_resend(self) -> None:
            if time.monotonic_ns() - self.sent_ns > _HOP_RESEND * _NS_PER_S:
                self.resends += 1
                self.send()

    rclpy.init()
    executor = make_executor(kind)
    nodes: List[Any] = []
    if role in ('all', 'source'):
        source = Source()
        nodes.append(source)
    if role.startswith('rtsource:'):
        rt_source = RealtimeSource(float(role.split(':', 1)[1]), loops)
        nodes.append(rt_source)
    if role in ('all', 'relay1'):
        nodes.append(Relay('hop_relay1', 'hop1', 'hop2'))
    if role in ('all', 'relay2'):
        nodes.append(Relay('hop_relay2', 'hop2', 'hop3'))
    if role == 'relays':
        # The two relays of the two-process layout: the second one fed by a direct call.
        second = Relay('hop_relay2', 'hop2', 'hop3', subscribe=False)
        nodes += [Relay('hop_relay1', 'hop1', 'hop2', forward=second.on_message), second]
    for node in nodes:
        executor.add_node(node)
    gc.collect()
    gc.freeze()
    try:
        if role.startswith('rtsource:'):
            ok = spin_until(executor, lambda: rt_source.done, timeout_s)
            # The samples whose deadline passed: 0 .. samples - 1.
            print(json.dumps({'ok': ok, 'deadlines': rt_source.samples,
                              'in_time': len(rt_source.in_time),
                              'latency_ns': rt_source.latency_ns}))
            return 0 if ok else 1
        if role not in ('all', 'source'):
            while rclpy.ok():
                executor.spin_once(timeout_sec=_SPIN_TIMEOUT)
            return 0
        source.create_timer(_HOP_RESEND / 5, source.check_resend)
        source.send()
        begin = 0.0
        ok = spin_until(executor, lambda: source.k >= warmup or source.done, timeout_s)
        begin = time.monotonic()
        ok = ok and spin_until(executor, lambda: source.done, timeout_s)
        elapsed = time.monotonic() - begin
        measured = source.loop_ns[warmup:]
        print(json.dumps({'ok': ok, 'loops': len(measured), 'seconds': elapsed,
                          'loop_ns': measured, 'resends': source.resends}))
        return 0 if ok else 1
    except KeyboardInterrupt:
        return 0
    finally:
        for node in nodes:
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()


def graph_worker(namespace: str, realtime: bool, duration_s: float, kind: str,
                 scenario: Path, only: str = '') -> int:
    """Run motor_sim, estimator and controller (or only the one named) on one executor."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    from dc_motor_bringup.bringup import build_in_process_nodes
    from dc_motor_bringup.graph_plan import plan_graph

    stop: List[int] = []
    signal.signal(signal.SIGINT, lambda signum, frame: stop.append(signum))
    signal.signal(signal.SIGTERM, lambda signum, frame: stop.append(signum))
    plan = plan_graph(scenario, duration_s, realtime, namespace, recorder=False)
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    if only:
        plan = replace(plan, nodes=(plan.node(only),))
    executor = make_executor(kind, context)
    nodes = build_in_process_nodes(plan, context)
    for node in nodes:
        executor.add_node(node)
    gc.collect()
    gc.freeze()
    try:
        while not stop and context.ok():
            executor.spin_once(timeout_sec=_SPIN_TIMEOUT)
    except ExternalShutdownException:
        pass
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
    return 0
