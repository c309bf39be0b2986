"""Benchmarks of the node graph (issue 6, parts 4 and 5), printed as Markdown tables.

Run with ``./scripts/bench`` (the graph sections are part of the full run; ``--sections
graph`` runs them alone, ``--quick --sections graph`` is a smoke run) or on its own with
``python scripts/graph_bench.py [--quick] [--out DIR]`` after ``source scripts/_env.sh``
(writes ``graph.md`` and ``graph.json``). No benchmark is a test; the test suite only checks
that the quick mode runs and writes its tables.

What is measured, all in one run, on the paper's motor at 1 kHz (``paper_noise_free``):

1. **The raw rclpy ceiling**: a three-hop ping loop of ``sensor_msgs/JointState`` (source ->
   relay -> relay -> source, as simulator -> estimator -> controller -> simulator) with the
   graph's QoS (RELIABLE, VOLATILE, depth 100), publishers without QoS-event handlers and a
   ``SingleThreadedExecutor`` per process spun as the nodes' ``main()`` spins it; in three
   processes and in one. Each hop publishes one new message; nothing else is computed.
2. **The lock-step loop rate** of the real graph (``motor_sim``, ``estimator``,
   ``controller``, no recorder) in three processes and in one: samples per wall second from
   the first diagnostics report after the warm-up samples to the last sample (the
   simulator's own ``sample`` and ``loop_wall_time``, so start-up and discovery are
   excluded), and its ratio to the ceiling of the same process layout.
3. **Real time at 1 kHz**: the simulator's sample-to-command latency (from the simulator's
   monotonic clock just before it publishes sample k to its callback receiving the command
   stamped t_k) over the whole run from the first command on, median, p99 and max, and the
   fraction of missed deadlines: samples k whose command did not reach the simulator before
   sample k + 1 was due (late or never). Also the simulator's own missed ticks (samples it
   stepped more than one period late).
   A 200 Hz run (``./scripts/soak``'s rate) shows the loop where the CPU suffices.
4. **Scale**: 1, 2, 4 and 8 motors in the recommended deployment, each with its own driver
   process (``motor_sim``) and control process (``adaptive_loop``) in namespace ``/m<i>``:
   the lock-step rate of each loop and, in real time at ``SCALE_RATE_HZ``, the latency
   (median of the motors' medians, worst p99 and max) and the missed deadlines over all; the
   largest N whose loops all hold their deadlines (missed <= ``SCALE_MISSED``) is reported.

The full run repeats 1 to 3 with rclpy's experimental ``EventsExecutor`` (the executables'
default, ``--executor events``) in place of the ``SingleThreadedExecutor`` (``--executor
single``): the same executables, or, in one process, workers of this script. ``--deployment
SECONDS`` runs only the real-time table of the recommended deployment (motor_sim +
adaptive_loop) and the three processes, each after its ping baseline. Workers: ``--worker
hop ROLE ...`` (the ping loop) and ``--worker graph NS MODE DURATION EXECUTOR SCENARIO
[NODE]`` (the three nodes, or one, on one executor).

CPU per sample is the user + system time of the graph's processes (``/proc``) between the
same two reports, per sample and motor: on a 2-core machine 1 ms of CPU per sample is all
of one core at 1 kHz. The load average before each measurement is recorded: other work on
the machine shows in every figure.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, field, replace
import gc
import json
import math
import os
from pathlib import Path
import platform
import random
import signal
import subprocess
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

SCRIPT = Path(__file__).resolve()
if str(SCRIPT.parent) not in sys.path:
    sys.path.insert(0, str(SCRIPT.parent))

#: Sample time of every run [s] (the configs' 1 kHz).
SAMPLE_TIME = 1e-3
SCENARIO = 'paper_noise_free'
#: Issue 6's targets.
TARGET_RATIO = 0.8
TARGET_P99_MS = 1.0
TARGET_MISSED = 0.01
#: Issue 17's scale target: N motors at 500 Hz hold their deadlines when at most 0.1 % of the
#: samples of all loops miss them (the deployment's own 1 kHz target).
SCALE_RATE_HZ = 500.0
SCALE_MISSED = 0.001
#: The ping loop re-sends a message that did not come back within this long [s]: the first
#: message of a fresh graph may be lost before discovery completes.
_HOP_RESEND = 0.5
_SPIN_TIMEOUT = 0.1
_NS_PER_S = 1_000_000_000
_CLOCK_TICKS = os.sysconf('SC_CLK_TCK')


@dataclass(frozen=True)
class GraphConfig:
    """What a graph benchmark run covers."""

    quick: bool
    ceiling_loops: int
    ceiling_warmup: int
    lockstep_samples: int
    warmup_samples: int
    realtime_seconds: float
    scale_motors: Tuple[int, ...]
    executors: Tuple[str, ...]
    extra_rates_hz: Tuple[float, ...]


def graph_config(quick: bool) -> GraphConfig:
    """Return the full run's configuration, or the smoke run's."""
    if quick:
        return GraphConfig(quick=True, ceiling_loops=300, ceiling_warmup=50,
                           lockstep_samples=300, warmup_samples=50, realtime_seconds=1.0,
                           scale_motors=(1, 2), executors=('single',), extra_rates_hz=(200.0,))
    return GraphConfig(quick=False, ceiling_loops=5000, ceiling_warmup=500,
                       lockstep_samples=5000, warmup_samples=500, realtime_seconds=10.0,
                       scale_motors=(1, 2, 4, 8), executors=('single', 'events'),
                       extra_rates_hz=(200.0,))


# -- worker processes -----------------------------------------------------------------------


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


def _spin_until(executor: Any, done: Callable[[], bool], timeout_s: float) -> bool:
    """Spin as the nodes' main() does until ``done()``; False on timeout."""
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=_SPIN_TIMEOUT)
    return True


def _hop_worker(role: str, loops: int, warmup: int, timeout_s: float, kind: str) -> int:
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
            ok = _spin_until(executor, lambda: rt_source.done, timeout_s)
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
        ok = _spin_until(executor, lambda: source.k >= warmup or source.done, timeout_s)
        begin = time.monotonic()
        ok = ok and _spin_until(executor, lambda: source.done, timeout_s)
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


def _graph_worker(namespace: str, realtime: bool, duration_s: float, kind: str,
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


# -- measuring ------------------------------------------------------------------------------


def _cpu_seconds(pid: int) -> Optional[float]:
    """User + system CPU time of a process [s], None once it has gone."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    fields = stat[stat.rfind(')') + 2:].split()
    return (int(fields[11]) + int(fields[12])) / _CLOCK_TICKS


def _worker_command(*args: str) -> List[str]:
    return [sys.executable, str(SCRIPT), '--worker', *args]


def _start(command: Sequence[str], log: Path,
           capture: bool = False) -> 'subprocess.Popen[bytes]':
    """Start a process in its own session, its output in ``log`` (stdout piped if asked)."""
    with open(log, 'ab') as out:
        return subprocess.Popen(list(command), stdout=subprocess.PIPE if capture else out,
                                stderr=out, stdin=subprocess.DEVNULL, start_new_session=True)


def _stop(processes: Sequence['subprocess.Popen[bytes]']) -> None:
    from dc_motor_bringup.processes import stop_processes

    stop_processes(list(processes))
    for process in processes:
        if process.stdout is not None:
            process.stdout.close()


def _percentiles(values_ns: Sequence[int]) -> Dict[str, float]:
    import numpy as np

    if not values_ns:
        return {'median_ms': math.nan, 'p99_ms': math.nan, 'max_ms': math.nan}
    array = np.asarray(values_ns, dtype=float) / 1e6
    return {'median_ms': float(np.median(array)), 'p99_ms': float(np.percentile(array, 99)),
            'max_ms': float(array.max())}


def ceiling(processes: int, config: GraphConfig, logs: Path,
            kind: str = 'single') -> Dict[str, Any]:
    """Run the three-hop ping loop in 1 or 3 processes; return its rate and loop times."""
    loops, warmup = str(config.ceiling_loops), str(config.ceiling_warmup)
    timeout = str(60.0 + config.ceiling_loops / 50.0)
    load = os.getloadavg()[0]
    log = logs / f'ceiling_{processes}p_{kind}.log'
    relays: List['subprocess.Popen[bytes]'] = []
    if processes == 3:
        relays = [_start(_worker_command('hop', role, loops, warmup, timeout, kind), log)
                  for role in ('relay1', 'relay2')]
    source = _start(_worker_command('hop', 'source' if processes == 3 else 'all', loops,
                                    warmup, timeout, kind), log, capture=True)
    try:
        assert source.stdout is not None
        output = source.stdout.read().decode()
        source.wait()
    finally:
        _stop(relays + [source])
    try:
        result = json.loads(output.strip().splitlines()[-1])
    except (IndexError, ValueError):
        return {'status': 'failed', 'processes': processes, 'load_average': load,
                'reason': f'no result (see {log})'}
    loops_done = int(result['loops'])
    figures = {'status': 'done' if result['ok'] else 'failed', 'processes': processes,
               'executor': kind,
               'loops': loops_done, 'seconds': result['seconds'],
               'rate_hz': loops_done / result['seconds'] if result['seconds'] > 0 else math.nan,
               'resends': result['resends'], 'load_average': load,
               'loop': _percentiles(result['loop_ns'])}
    return figures


def realtime_ping(processes: int, rate_hz: float, seconds: float, logs: Path,
                  kind: str = 'events') -> Dict[str, Any]:
    """Run the raw rclpy ping loop in real time: the baseline of a real-time graph row.

    A source publishes sample k at start + k h from a wall timer and takes the answers
    KEEP_LAST 1, as motor_sim does; the two relays answer as the estimator and the controller
    would, in one process with a direct call between them (``processes`` 2) or in two (3).
    A deadline is missed when the answer of sample k did not come before sample k + 1 was due.
    """
    samples = int(round(rate_hz * seconds))
    timeout = str(60.0 + 3.0 * seconds)
    load = os.getloadavg()[0]
    log = logs / f'rtping_{processes}p_{kind}_{rate_hz:g}hz.log'
    roles = ['relays'] if processes == 2 else ['relay1', 'relay2']
    relays = [_start(_worker_command('hop', role, '0', '0', timeout, kind), log)
              for role in roles]
    time.sleep(2.0)  # discovery before the first sample (the ping has no start gate)
    source = _start(_worker_command('hop', f'rtsource:{rate_hz:g}', str(samples), '0',
                                    timeout, kind), log, capture=True)
    try:
        assert source.stdout is not None
        output = source.stdout.read().decode()
        source.wait()
    finally:
        _stop(relays + [source])
    try:
        result = json.loads(output.strip().splitlines()[-1])
    except (IndexError, ValueError):
        return {'status': 'failed', 'reason': f'no result (see {log})', 'load_average': load}
    deadlines = int(result['deadlines'])
    return {'status': 'done' if result['ok'] else 'failed', 'processes': processes,
            'executor': kind, 'rate_hz': rate_hz, 'deadlines': deadlines,
            'missed_fraction': 1.0 - int(result['in_time']) / deadlines if deadlines else math.nan,
            'latency': _percentiles(result['latency_ns']), 'load_average': load}


def deployment_benchmarks(seconds: float, logs: Path,
                          progress: Callable[[str], None]) -> Dict[str, Any]:
    """Real time in the recommended deployment and in three processes, with ping baselines.

    paper_noisy, the EventsExecutor (the executables' default): motor_sim + adaptive_loop
    at 1 kHz, and the three executables at 1 kHz and 500 Hz, each right after the ping loop
    of its layout at its rate.
    """
    from dc_motor_bringup import graph_plan

    scenario = graph_plan.resolve_scenario('paper_noisy')
    rows: Dict[str, Any] = {}
    for processes, rate in ((2, 1000.0), (3, 1000.0), (3, 500.0)):
        layout = graph_plan.TWO_PROCESS if processes == 2 else graph_plan.THREE_PROCESS
        key = f'{processes}p_{rate:g}hz'
        progress(f'[graph] real-time ping, {processes} processes, {rate:g} Hz')
        rows[f'ping_{key}'] = realtime_ping(processes, rate, seconds, logs)
        progress(f'[graph] paper_noisy in real time, {layout}, {rate:g} Hz')
        rows[f'graph_{key}'] = run_graph(1, True, False, seconds, 0, logs, 'events', scenario,
                                         layout=layout, rate_hz=rate)
    return rows


def deployment_table(rows: Dict[str, Any]) -> List[str]:
    """Markdown rows of ``deployment_benchmarks``."""
    lines = ['| loop | processes | rate, Hz | missed deadlines | latency median / p99 / max, '
             'ms | stale commands | CPU per sample, ms | load avg |',
             '|---|---|---|---|---|---|---|---|']
    for key, row in rows.items():
        kind, processes, rate = key.split('_')
        name = ('raw rclpy ping (baseline)' if kind == 'ping' else
                'paper_noisy: motor_sim + adaptive_loop' if processes == '2p' else
                'paper_noisy: the three executables')
        head = f'| {name} | {processes[0]} | {rate[:-2]}'
        complete = row.get('status') == 'done' and (kind == 'ping' or row.get('complete'))
        if not complete:
            lines.append(f'{head} | failed: {row.get("reason", "")} | | | | |')
            continue
        lat = row['latency']
        stale = cpu = '-'
        if kind == 'graph':
            stale = _f(sum(loop.get('stale_commands', 0) for loop in row['loops']), 6)
            cpu = _f(row['cpu_ms_per_sample'])
        lines.append(f'{head} | {_pct(row["missed_fraction"])} | {_f(lat["median_ms"])} / '
                     f'{_f(lat["p99_ms"])} / {_f(lat["max_ms"])} | {stale} | {cpu} | '
                     f'{row["load_average"]:.2f} |')
    return lines


class _Probe:
    """A node in this process that watches the graph and the simulators' diagnostics."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from diagnostic_msgs.msg import DiagnosticArray

        from dc_motor_common.ros_common import DIAGNOSTICS_QOS

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node('graph_bench_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.reports: Dict[str, List[Dict[str, Any]]] = {}
        self.on_report: Optional[Callable[[str, Dict[str, Any]], None]] = None
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      DIAGNOSTICS_QOS)

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if status.hardware_id != 'dc_motor_sim':
                continue
            values: Dict[str, Any] = {kv.key: kv.value for kv in status.values}
            values['received'] = time.monotonic()
            self.reports.setdefault(status.name, []).append(values)
            if self.on_report is not None:
                self.on_report(status.name, values)

    def endpoints(self, topic: str, publishers: bool) -> set[Tuple[str, str]]:
        infos = (self.node.get_publishers_info_by_topic(topic) if publishers
                 else self.node.get_subscriptions_info_by_topic(topic))
        return {(info.node_namespace, info.node_name) for info in infos}

    def peers_ready(self, namespace: str, layout: str = 'three-process') -> bool:
        """Tell whether the estimator's and controller's endpoints of one loop are seen."""
        prefix = namespace.rstrip('/')
        if layout == 'two-process':
            two = (('encoder', False, ('estimator',)), ('voltage_command', True, ('controller',)))
            return all(all((namespace, name) in self.endpoints(f'{prefix}/{topic}', publishers)
                           for name in names) for topic, publishers, names in two)
        checks = (('encoder', False, ('estimator', 'controller')),
                  ('estimator/estimate', False, ('controller',)),
                  ('estimator/estimate', True, ('estimator',)),
                  ('voltage_command', True, ('controller',)))
        for topic, publishers, names in checks:
            present = self.endpoints(f'{prefix}/{topic}', publishers)
            if not all((namespace, name) in present for name in names):
                return False
        return True

    def spin_until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        return _spin_until(self.executor, done, timeout_s)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _namespaces(motors: int) -> List[str]:
    return ['/'] if motors == 1 else [f'/m{i}' for i in range(motors)]


def _sim_name(namespace: str) -> str:
    return f'{namespace.rstrip("/")}/motor_sim'


def _number(report: Dict[str, Any], key: str) -> float:
    try:
        return float(report.get(key, 'nan'))
    except ValueError:
        return math.nan


def run_graph(motors: int, realtime: bool, single_process: bool, duration_s: float,
              warmup_samples: int, logs: Path, kind: str = 'single',
              scenario: Optional[Path] = None, layout: str = 'three-process',
              rate_hz: Optional[float] = None) -> Dict[str, Any]:
    """Run ``motors`` loops (three nodes each) to the end; return the simulators' figures.

    With ``kind`` 'single' the three processes of a loop are the nodes' executables (as
    ``ros2 run`` starts them); with 'events' each is a worker of this script running the
    same node class with the same arguments on the EventsExecutor.
    """
    from dc_motor_bringup import graph_plan
    from dc_motor_bringup.open_loop import executable

    namespaces = _namespaces(motors)
    scenario = scenario or graph_plan.resolve_scenario(SCENARIO)
    plans = {ns: graph_plan.plan_graph(scenario, duration_s, realtime, ns, recorder=False,
                                       layout=layout, rate_hz=rate_hz)
             for ns in namespaces}
    final = plans[namespaces[0]].final_sample
    mode = 'realtime' if realtime else 'lockstep'
    processes = 1 if single_process else (2 if layout == graph_plan.TWO_PROCESS else 3)
    label = (f'{mode}_{motors}m_{processes}p_{kind}_{scenario.stem}'
             + ('' if rate_hz is None else f'_{rate_hz:g}hz'))

    def command(namespace: str, node_plan: Any) -> List[str]:
        return [executable(node_plan.package, node_plan.executable), '--executor', kind,
                *node_plan.ros_args(namespace)]

    log = logs / f'{label}.log'
    load = os.getloadavg()[0]
    probe = _Probe()
    children: List['subprocess.Popen[bytes]'] = []
    # CPU seconds of every graph process at each simulator report: (sample, cpu) per motor.
    marks: Dict[str, List[Tuple[float, float]]] = {}
    pids_of: Dict[str, List[int]] = {ns: [] for ns in namespaces}

    def on_report(name: str, values: Dict[str, Any]) -> None:
        for ns in namespaces:
            if _sim_name(ns) == name:
                cpu = sum(_cpu_seconds(pid) or 0.0 for pid in pids_of[ns])
                marks.setdefault(name, []).append((_number(values, 'sample'), cpu))

    probe.on_report = on_report
    status, reason = 'done', ''
    timeout = 120.0 + (duration_s * 3 if realtime else final / 50.0) + 10.0 * motors
    try:
        if single_process:
            for ns in namespaces:
                process = _start(_worker_command('graph', ns, mode, repr(duration_s), kind,
                                                 str(scenario)), log)
                children.append(process)
                pids_of[ns].append(process.pid)
        else:
            for ns in namespaces:
                if layout == graph_plan.TWO_PROCESS:
                    loop_args = graph_plan.loop_ros_args(
                        plans[ns], logs / f'{label}{ns.replace("/", "_")}.params.yaml')
                    process = _start([executable('adaptive_pd', graph_plan.LOOP_EXECUTABLE),
                                      '--executor', kind, *loop_args], log)
                    children.append(process)
                    pids_of[ns].append(process.pid)
                    continue
                for node_plan in plans[ns].nodes:
                    if node_plan.node_name == 'motor_sim':
                        continue
                    process = _start(command(ns, node_plan), log)
                    children.append(process)
                    pids_of[ns].append(process.pid)
            if not probe.spin_until(lambda: all(probe.peers_ready(ns, layout)
                                                for ns in namespaces),
                                    60.0 + 10.0 * motors):
                raise RuntimeError('the estimators and controllers did not come up')
            for ns in namespaces:
                sim = plans[ns].node('motor_sim')
                process = _start(command(ns, sim), log)
                children.append(process)
                pids_of[ns].append(process.pid)

        def finished() -> bool:
            if any(child.poll() is not None for child in children):
                raise RuntimeError('a graph process exited early')
            return all(any(_number(r, 'sample') >= final
                           for r in probe.reports.get(_sim_name(ns), []))
                       for ns in namespaces)

        if not probe.spin_until(finished, timeout):
            raise RuntimeError(f'not done within {timeout:g} s')
    except RuntimeError as error:
        status, reason = 'failed', f'{error} (see {log})'
    finally:
        _stop(children)
        probe.close()
    loops = [_loop_figures(probe.reports.get(_sim_name(ns), []),
                           marks.get(_sim_name(ns), []), final, warmup_samples)
             for ns in namespaces]
    return {'status': status, 'reason': reason, 'motors': motors, 'mode': mode,
            'processes': processes, 'layout': layout, 'scenario': scenario.stem,
            'executor': kind,
            'sample_time_s': plans[namespaces[0]].sample_time_s, 'duration_s': duration_s,
            'final_sample': final, 'load_average': load, 'loops': loops,
            **_combine(loops)}


def _loop_figures(reports: List[Dict[str, Any]], marks: List[Tuple[float, float]],
                  final: int, warmup: int) -> Dict[str, Any]:
    """Return one simulator's figures from its diagnostics reports."""
    ends = [r for r in reports if _number(r, 'sample') >= final]
    if not ends:
        return {'done': False}
    end = ends[0]
    # The first report after the warm-up, if it leaves at least half of the run to measure;
    # else sample 0 (a short run then includes its start-up).
    starts = [r for r in reports if warmup <= _number(r, 'sample') <= final / 2]
    start = starts[0] if starts else {'sample': '0', 'loop_wall_time': '0.0'}
    samples = _number(end, 'sample') - _number(start, 'sample')
    wall = _number(end, 'loop_wall_time') - _number(start, 'loop_wall_time')
    cpu_ms = math.nan
    sample_cpu: Dict[float, float] = {}
    for sample, cpu in marks:
        sample_cpu.setdefault(sample, cpu)  # the first report of a sample (the last repeats)
    if _number(start, 'sample') in sample_cpu and final in sample_cpu and samples > 0:
        cpu_ms = (sample_cpu[final] - sample_cpu[_number(start, 'sample')]) / samples * 1e3
    first = _number(end, 'first_answered_sample')
    deadlines = _number(end, 'deadlines') if first >= 0 else math.nan
    in_time = deadlines - _number(end, 'deadline_misses')
    return {
        'done': True, 'samples': samples, 'wall_s': wall,
        'rate_hz': samples / wall if wall > 0 else math.nan,
        'from_sample': _number(start, 'sample'), 'cpu_ms_per_sample': cpu_ms,
        'latency': {'median_ms': _number(end, 'run_latency_median_ms'),
                    'p99_ms': _number(end, 'run_latency_p99_ms'),
                    'max_ms': _number(end, 'run_latency_max_ms'),
                    'count': _number(end, 'run_latency_samples')},
        'first_answered_sample': first, 'deadlines': deadlines, 'answered_in_time': in_time,
        'missed_fraction': 1.0 - in_time / deadlines if deadlines and deadlines > 0 else math.nan,
        'late_commands': _number(end, 'late_commands'),
        'sim_missed_ticks': _number(end, 'missed_ticks'),
        'stale_commands': _number(end, 'commands_stale'),
        'command_timeouts': _number(end, 'command_timeouts'),
        'windows': [{key: r.get(key) for key in (
            'sample', 'latency_median_ms', 'latency_p99_ms', 'latency_max_ms')}
            for r in reports],
    }


def _combine(loops: List[Dict[str, Any]]) -> Dict[str, Any]:
    """Figures over all motors: median rate and latency, worst p99 and max, total misses."""
    import numpy as np

    done = [loop for loop in loops if loop.get('done')]
    if len(done) < len(loops) or not done:
        return {'complete': False}

    def finite(values: List[float]) -> List[float]:
        return [v for v in values if math.isfinite(v)]

    rates = finite([loop['rate_hz'] for loop in done])
    medians = finite([loop['latency']['median_ms'] for loop in done])
    p99s = finite([loop['latency']['p99_ms'] for loop in done])
    maxima = finite([loop['latency']['max_ms'] for loop in done])
    deadlines = sum(loop['deadlines'] for loop in done if math.isfinite(loop['deadlines']))
    in_time = sum(loop['answered_in_time'] for loop in done
                  if math.isfinite(loop['deadlines']))
    cpu = finite([loop['cpu_ms_per_sample'] for loop in done])
    ticks = sum(loop['sim_missed_ticks'] for loop in done)
    # Every step of every simulator since sample 0 (the tick counter is cumulative).
    samples = sum(loop['samples'] + loop['from_sample'] for loop in done)
    return {
        'complete': True,
        'rate_hz': float(np.median(rates)) if rates else math.nan,
        'aggregate_rate_hz': float(sum(rates)) if rates else math.nan,
        'latency': {'median_ms': float(np.median(medians)) if medians else math.nan,
                    'p99_ms': max(p99s) if p99s else math.nan,
                    'max_ms': max(maxima) if maxima else math.nan},
        'missed_fraction': 1.0 - in_time / deadlines if deadlines > 0 else math.nan,
        'sim_missed_tick_fraction': ticks / samples if samples > 0 else math.nan,
        'cpu_ms_per_sample': float(np.median(cpu)) if cpu else math.nan,
    }


# -- the report -----------------------------------------------------------------------------


def _f(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return 'n/a'
    return f'{value:.{digits}g}'


def _pct(value: Any) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return 'n/a'
    return f'{100.0 * value:.3g} %'


def _met(ok: Optional[bool]) -> str:
    return 'n/a' if ok is None else ('yes' if ok else '**no**')


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)


def _key(kind: str, processes: int, rate_hz: Optional[float] = None) -> str:
    """Key of a measurement in the raw figures: '<executor>_<n>p[_<rate>hz]'."""
    return f'{kind}_{processes}p' + ('' if rate_hz is None else f'_{rate_hz:g}hz')


EXECUTOR_NAMES = {'single': 'SingleThreadedExecutor',
                  'events': "EventsExecutor (the executables' default)"}


def lockstep_table(ceilings: Dict[str, Dict[str, Any]], graphs: Dict[str, Dict[str, Any]],
                   kinds: Sequence[str]) -> Tuple[List[str], Dict[str, Any]]:
    """Return the loop-rate table: the ceilings, the real graph and their ratio."""
    rows = ['| loop | executor | processes | samples | rate, Hz | x real time at 1 kHz | '
            'per loop, ms (median / p99) | CPU per sample, ms | ratio to the ceiling | >= 80 % '
            'of the ceiling | load avg |', '|---|---|---|---|---|---|---|---|---|---|---|']
    raw: Dict[str, Any] = {}
    for kind in kinds:
        for processes in (3, 1):
            c = ceilings.get(_key(kind, processes), {})
            head = (f'| raw rclpy ceiling (3-hop JointState ping) | {EXECUTOR_NAMES[kind]} | '
                    f'{processes}')
            if c.get('status') == 'done':
                rows.append(f'{head} | {c["loops"]} | {_f(c["rate_hz"], 4)} | '
                            f'{_f(c["rate_hz"] / 1000.0)} | {_f(c["loop"]["median_ms"])} / '
                            f'{_f(c["loop"]["p99_ms"])} | - | 1 | - | {c["load_average"]:.2f} |')
            else:
                rows.append(f'{head} | failed: {c.get("reason", "")} | | | | | | | |')
        for processes in (3, 1):
            g = graphs.get(_key(kind, processes), {})
            c = ceilings.get(_key(kind, processes), {})
            head = f'| motor_sim + estimator + controller | {EXECUTOR_NAMES[kind]} | {processes}'
            if g.get('status') != 'done' or not g.get('complete'):
                rows.append(f'{head} | failed: {g.get("reason", "")} | | | | | | | |')
                continue
            rate = g['rate_hz']
            ratio = rate / c['rate_hz'] if c.get('status') == 'done' else math.nan
            met = ratio >= TARGET_RATIO if _finite(ratio) else None
            raw[_key(kind, processes)] = {'ratio': ratio, 'met': met}
            loop = g['loops'][0]
            rows.append(f'{head} | {int(loop["samples"])} | {_f(rate, 4)} | {_f(rate / 1000.0)}'
                        f' | {_f(1e3 / rate)} / - | {_f(g["cpu_ms_per_sample"])} | {_f(ratio)} | '
                        f'{_met(met)} | {g["load_average"]:.2f} |')
    return rows, raw


REALTIME_HEAD = ['| executor | processes | rate, Hz | seconds | latency median, ms | p99, ms | '
                 'max, ms | missed deadlines | simulator ticks missed | CPU per sample, ms | '
                 'p99 < 1 ms / missed < 1 % | load avg |',
                 '|---|---|---|---|---|---|---|---|---|---|---|---|']


def realtime_row(g: Dict[str, Any]) -> Tuple[str, Dict[str, Any]]:
    """Return one row of the real-time table and whether it meets the targets."""
    rate = f'{1.0 / g["sample_time_s"]:g}' if g.get('sample_time_s') else '?'
    head = f'| {EXECUTOR_NAMES.get(g.get("executor", ""), "?")} | {g.get("processes")} | {rate}'
    if g.get('status') != 'done' or not g.get('complete'):
        return f'{head} | failed: {g.get("reason", "")} | | | | | | | | |', {}
    lat = g['latency']
    p99_met = lat['p99_ms'] < TARGET_P99_MS if _finite(lat['p99_ms']) else None
    missed_met = (g['missed_fraction'] < TARGET_MISSED if _finite(g['missed_fraction'])
                  else None)
    row = (f'{head} | {_f(g["duration_s"])} | {_f(lat["median_ms"])} | {_f(lat["p99_ms"])}'
           f' | {_f(lat["max_ms"])} | {_pct(g["missed_fraction"])} | '
           f'{_pct(g["sim_missed_tick_fraction"])} | {_f(g["cpu_ms_per_sample"])} | '
           f'{_met(p99_met)} / {_met(missed_met)} | {g["load_average"]:.2f} |')
    return row, {'p99_met': p99_met, 'missed_met': missed_met}


def scale_table(lockstep: Dict[str, Dict[str, Any]], realtime: Dict[str, Dict[str, Any]]
                ) -> Tuple[List[str], Dict[str, Any]]:
    """Return the scale table: N motors, lock-step rate, real-time latency and misses."""
    rows = ['| motors | processes | lock-step rate per loop, Hz | all loops, samples/s | '
            f'CPU per sample and motor, ms | real time at {SCALE_RATE_HZ:g} Hz: latency median '
            '/ p99 / max, ms | missed deadlines | load avg | holds the deadlines |',
            '|---|---|---|---|---|---|---|---|---|']
    raw: Dict[str, Any] = {'holds_up_to': 0}
    previous = 0
    for motors in sorted({int(key) for key in set(lockstep) | set(realtime)}):
        ls, rt = lockstep.get(str(motors), {}), realtime.get(str(motors), {})
        if ls.get('complete'):
            ls_text = (f'{_f(ls["rate_hz"], 4)} | {_f(ls["aggregate_rate_hz"], 4)} | '
                       f'{_f(ls["cpu_ms_per_sample"])}')
        else:
            ls_text = f'failed: {ls.get("reason", "")} | |'
        holds: Optional[bool] = None
        if rt.get('complete'):
            lat = rt['latency']
            rt_text = (f'{_f(lat["median_ms"])} / {_f(lat["p99_ms"])} / {_f(lat["max_ms"])} | '
                       f'{_pct(rt["missed_fraction"])} | {_f(rt.get("load_average"))}')
            if _finite(rt['missed_fraction']):
                holds = rt['missed_fraction'] <= SCALE_MISSED
        else:
            rt_text = f'failed: {rt.get("reason", "")} | |'
        raw[str(motors)] = {'holds': holds}
        # The largest N below which every N measured held too.
        if holds and raw['holds_up_to'] == previous:
            raw['holds_up_to'] = motors
        previous = motors
        rows.append(f'| {motors} | {2 * motors} | {ls_text} | {rt_text} | {_met(holds)} |')
    return rows, raw


NOTES = [
    'Rates are samples (loops) per wall second after the warm-up; "x real time" is the rate '
    "over 1 kHz. The ratio divides the real loop rate by the ping loop's with the same executor "
    "and process layout, measured in the same run. Both executors run the nodes' "
    'executables (--executor single / events; events is their default); in one process, '
    'workers of this script with the same node classes and parameters.',
]
REALTIME_NOTES = [
    "Latency: from the simulator's monotonic clock just before it publishes sample k to its "
    'callback receiving the command stamped t_k, every sample from the first command on '
    '(10 us bins). Missed deadline: the command of sample k did not reach the simulator before '
    'sample k + 1 was due (start + (k + 1) h), late or never. Simulator ticks missed: samples '
    'the simulator itself stepped more than one period late. CPU per sample: user + system '
    "time of the graph's processes between the same two reports; 2 cores give 2 ms of CPU per "
    'ms. The 200 Hz row is the rate of ./scripts/soak.',
]
SCALE_NOTES = [
    'Two processes per motor, the recommended deployment (motor_sim and adaptive_loop, the '
    'EventsExecutor), motor i in namespace /m<i>, paper_noise_free. Per loop: the median over '
    "the motors of rate and latency median, the worst motor's p99 and max, the missed "
    f'deadlines over all motors; CPU per sample and motor. N holds the deadlines when at most '
    f'{100 * SCALE_MISSED:g} % of all samples miss them.',
]


def graph_benchmarks_raw(config: GraphConfig, logs: Path,
                         progress: Callable[[str], None]) -> Dict[str, Any]:
    """Run every graph measurement; return the raw figures."""
    begin = time.perf_counter()
    raw: Dict[str, Any] = {'config': asdict(config), 'ceiling': {}, 'lockstep': {},
                           'realtime': {}, 'scale_lockstep': {}, 'scale_realtime': {}}
    duration = config.lockstep_samples * SAMPLE_TIME

    def step(text: str) -> None:
        progress(f'[graph] {text} ({time.perf_counter() - begin:.0f} s)')

    for kind in config.executors:
        for processes in (3, 1):
            key = _key(kind, processes)
            step(f'raw ceiling, {kind}, {processes} process(es)')
            raw['ceiling'][key] = ceiling(processes, config, logs, kind)
            step(f'lock-step graph, {kind}, {processes} process(es)')
            raw['lockstep'][key] = run_graph(1, False, processes == 1, duration,
                                             config.warmup_samples, logs, kind)
    for kind in config.executors:
        for processes in (3, 1):
            step(f'real time at 1 kHz, {kind}, {processes} process(es)')
            raw['realtime'][_key(kind, processes, 1000.0)] = run_graph(
                1, True, processes == 1, config.realtime_seconds, 0, logs, kind)
    for rate in config.extra_rates_hz:
        step(f'real time at {rate:g} Hz, 3 processes')
        raw['realtime'][_key('single', 3, rate)] = run_graph(
            1, True, False, config.realtime_seconds, 0, logs,
            scenario=rate_scenario(logs, rate))
    from dc_motor_bringup.graph_plan import TWO_PROCESS

    for motors in config.scale_motors:
        step(f'scale: {motors} motors in lock-step, two processes each')
        raw['scale_lockstep'][str(motors)] = run_graph(
            motors, False, False, duration, config.warmup_samples, logs, 'events',
            layout=TWO_PROCESS)
        step(f'scale: {motors} motors in real time at {SCALE_RATE_HZ:g} Hz, two processes each')
        raw['scale_realtime'][str(motors)] = run_graph(
            motors, True, False, config.realtime_seconds, 0, logs, 'events',
            layout=TWO_PROCESS, rate_hz=SCALE_RATE_HZ)
    raw['seconds'] = time.perf_counter() - begin
    return raw


def rate_scenario(folder: Path, rate_hz: float) -> Path:
    """Write the paper's noise-free scenario at another sample rate; return its path."""
    sample_time = 1.0 / rate_hz
    path = folder / f'{SCENARIO}_{rate_hz:g}hz.yaml'
    path.write_text(
        f'# graph_bench: {SCENARIO} at {rate_hz:g} Hz\n'
        '/**/motor_sim:\n  ros__parameters:\n'
        f'    sample_time: {sample_time!r}\n'
        '    encoder:\n      counts_per_revolution: 0\n      noise_std: 0.0\n'
        '/**/estimator:\n  ros__parameters:\n'
        f'    sample_time: {sample_time!r}\n')
    return path


def sections_from_raw(raw: Dict[str, Any]) -> List[Tuple[str, List[str], Dict[str, Any]]]:
    """Return (title, Markdown lines, target figures) of each graph section."""
    kinds = raw['config']['executors']
    ls_rows, ls_targets = lockstep_table(raw['ceiling'], raw['lockstep'], kinds)
    rt_rows = list(REALTIME_HEAD)
    rt_targets: Dict[str, Any] = {}
    for key, run in raw['realtime'].items():
        row, met = realtime_row(run)
        rt_rows.append(row)
        rt_targets[key] = met
    scale_rows, scale_targets = scale_table(raw['scale_lockstep'], raw['scale_realtime'])
    scale_rows += ['', f'Holds the deadlines at {SCALE_RATE_HZ:g} Hz up to '
                   f'{scale_targets["holds_up_to"]} motor(s) on this machine.']
    return [
        ('The graph in lock-step against the raw rclpy ceiling', ls_rows + [''] + NOTES,
         {'lockstep': ls_targets}),
        ('The graph in real time', rt_rows + [''] + REALTIME_NOTES, {'realtime': rt_targets}),
        ('Scale: 1 to 8 motors, each with its own driver and control process',
         scale_rows + [''] + SCALE_NOTES, {'scale': scale_targets}),
    ]


def render(raw: Dict[str, Any]) -> str:
    """Return the Markdown report of the graph benchmarks alone."""
    config = raw['config']
    lines = [f'# Graph benchmark ({"quick" if config["quick"] else "full"})', '',
             f'Machine: {platform.machine()}, {os.cpu_count()} cores, '
             f'{platform.python_implementation()} {platform.python_version()}; '
             f'{raw["seconds"]:.0f} s.']
    for title, markdown, _ in sections_from_raw(raw):
        lines += ['', f'## {title}', ''] + markdown
    return '\n'.join(lines)


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(key): _json_safe(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(item) for item in value]
    return value


def _plain(raw: Dict[str, Any]) -> Dict[str, Any]:
    """Return the raw figures as JSON has them (string keys, None for NaN)."""
    return json.loads(json.dumps(_json_safe(raw)))


def isolate_environment() -> None:
    """Use the bring-up's discovery profile, stay on this machine and in a domain of its own."""
    from dc_motor_bringup.bringup import use_discovery_profile

    # A domain of its own unless the caller chose one (a test session, ./scripts/soak).
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(101, 200)))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    use_discovery_profile()


@dataclass
class GraphResult:
    """The graph benchmarks' raw figures and report sections."""

    raw: Dict[str, Any]
    sections: List[Tuple[str, List[str], Dict[str, Any]]] = field(default_factory=list)


def run_benchmarks(quick: bool, out: Path,
                   progress: Callable[[str], None] = lambda text: print(
                       text, file=sys.stderr, flush=True)) -> GraphResult:
    """Run the graph benchmarks; node logs go to ``out/graph_logs``."""
    isolate_environment()
    logs = out / 'graph_logs'
    logs.mkdir(parents=True, exist_ok=True)
    raw = graph_benchmarks_raw(graph_config(quick), logs, progress)
    raw = _plain(raw)
    return GraphResult(raw, sections_from_raw(raw))


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or '').split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='a smoke run (seconds)')
    parser.add_argument('--out', type=Path, default=Path('out/bench'), help='output folder')
    parser.add_argument('--deployment', type=float, default=None, metavar='SECONDS',
                        help='only the real-time deployment table, runs of this long')
    parser.add_argument('--worker', nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        kind, *rest = args.worker
        if kind == 'hop':
            role, loops, warmup, timeout, executor = rest
            return _hop_worker(role, int(loops), int(warmup), float(timeout), executor)
        namespace, mode, duration, executor, scenario, *only = rest
        return _graph_worker(namespace, mode == 'realtime', float(duration), executor,
                             Path(scenario), *only)
    if args.deployment is not None:
        isolate_environment()
        logs = args.out / 'graph_logs'
        logs.mkdir(parents=True, exist_ok=True)
        rows = _plain(deployment_benchmarks(args.deployment, logs, lambda text: print(
            text, file=sys.stderr, flush=True)))
        report = '\n'.join(
            [f'Real time, {args.deployment:g} s per run, {os.cpu_count()} cores', ''] +
            deployment_table(rows))
        print(report)
        (args.out / 'deployment.md').write_text(report + '\n')
        (args.out / 'deployment.json').write_text(json.dumps(rows, indent=1))
        return 0
    result = run_benchmarks(args.quick, args.out)
    report = render(result.raw)
    print(report)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'graph.md').write_text(report + '\n')
    (args.out / 'graph.json').write_text(json.dumps(result.raw, indent=1, allow_nan=False))
    print(f'[graph] wrote {args.out / "graph.md"} and {args.out / "graph.json"}',
          file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
