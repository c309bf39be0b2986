"""Measuring the graph: the ping loop's ceiling, the real graph's loops, their figures.

Each measurement starts worker processes of ``scripts/graph_bench.py`` (:mod:`graph_workers`)
or the nodes' executables, watches the simulators' ``/diagnostics`` from a probe node in this
process, and returns its raw figures (rates, latencies, missed deadlines, CPU per sample);
``scripts/graph_bench.py`` says what each measures.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import subprocess
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from graph_workers import spin_until

#: The script whose ``--worker`` option runs the workers.
GRAPH_BENCH = Path(__file__).resolve().with_name('graph_bench.py')
SCENARIO = 'paper_noise_free'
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


def cpu_seconds(pid: int) -> Optional[float]:
    """User + system CPU time of a process [s], None once it has gone."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    fields = stat[stat.rfind(')') + 2:].split()
    return (int(fields[11]) + int(fields[12])) / _CLOCK_TICKS


def worker_command(*args: str) -> List[str]:
    return [sys.executable, str(GRAPH_BENCH), '--worker', *args]


def start_process(command: Sequence[str], log: Path,
                  capture: bool = False) -> 'subprocess.Popen[bytes]':
    """Start a process in its own session, its output in ``log`` (stdout piped if asked)."""
    with open(log, 'ab') as out:
        return subprocess.Popen(list(command), stdout=subprocess.PIPE if capture else out,
                                stderr=out, stdin=subprocess.DEVNULL, start_new_session=True)


def stop_all(processes: Sequence['subprocess.Popen[bytes]']) -> None:
    from dc_motor_bringup.processes import stop_processes

    stop_processes(list(processes))
    for process in processes:
        if process.stdout is not None:
            process.stdout.close()


def percentiles(values_ns: Sequence[int]) -> Dict[str, float]:
    import numpy as np

    if not values_ns:
        return {'median_ms': math.nan, 'p99_ms': math.nan, 'max_ms': math.nan}
    array = np.asarray(values_ns, dtype=float) / 1e6
    return {'median_ms': float(np.median(array)), 'p99_ms': float(np.percentile(array, 99)),
            'max_ms': float(array.max())}


def _ping_result(source: 'subprocess.Popen[bytes]',
                 relays: List['subprocess.Popen[bytes]']) -> Optional[Dict[str, Any]]:
    """Wait for the ping source to end, stop the relays; return its JSON result line or None."""
    try:
        assert source.stdout is not None
        output = source.stdout.read().decode()
        source.wait()
    finally:
        stop_all(relays + [source])
    try:
        return json.loads(output.strip().splitlines()[-1])
    except (IndexError, ValueError):
        return None


def ceiling(processes: int, config: GraphConfig, logs: Path,
            kind: str = 'single') -> Dict[str, Any]:
    """Run the three-hop ping loop in 1 or 3 processes; return its rate and loop times."""
    loops, warmup = str(config.ceiling_loops), str(config.ceiling_warmup)
    timeout = str(60.0 + config.ceiling_loops / 50.0)
    load = os.getloadavg()[0]
    log = logs / f'ceiling_{processes}p_{kind}.log'
    relays: List['subprocess.Popen[bytes]'] = []
    if processes == 3:
        relays = [start_process(worker_command('hop', role, loops, warmup, timeout, kind), log)
                  for role in ('relay1', 'relay2')]
    source = start_process(worker_command('hop', 'source' if processes == 3 else 'all', loops,
                                          warmup, timeout, kind), log, capture=True)
    result = _ping_result(source, relays)
    if result is None:
        return {'status': 'failed', 'processes': processes, 'load_average': load,
                'reason': f'no result (see {log})'}
    loops_done = int(result['loops'])
    figures = {'status': 'done' if result['ok'] else 'failed', 'processes': processes,
               'executor': kind,
               'loops': loops_done, 'seconds': result['seconds'],
               'rate_hz': loops_done / result['seconds'] if result['seconds'] > 0 else math.nan,
               'resends': result['resends'], 'load_average': load,
               'loop': percentiles(result['loop_ns'])}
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
    relays = [start_process(worker_command('hop', role, '0', '0', timeout, kind), log)
              for role in roles]
    time.sleep(2.0)  # discovery before the first sample (the ping has no start gate)
    source = start_process(worker_command('hop', f'rtsource:{rate_hz:g}', str(samples), '0',
                                          timeout, kind), log, capture=True)
    result = _ping_result(source, relays)
    if result is None:
        return {'status': 'failed', 'reason': f'no result (see {log})', 'load_average': load}
    deadlines = int(result['deadlines'])
    return {'status': 'done' if result['ok'] else 'failed', 'processes': processes,
            'executor': kind, 'rate_hz': rate_hz, 'deadlines': deadlines,
            'missed_fraction': 1.0 - int(result['in_time']) / deadlines if deadlines else math.nan,
            'latency': percentiles(result['latency_ns']), 'load_average': load}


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
        return spin_until(self.executor, done, timeout_s)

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
                cpu = sum(cpu_seconds(pid) or 0.0 for pid in pids_of[ns])
                marks.setdefault(name, []).append((_number(values, 'sample'), cpu))

    probe.on_report = on_report
    status, reason = 'done', ''
    timeout = 120.0 + (duration_s * 3 if realtime else final / 50.0) + 10.0 * motors
    try:
        if single_process:
            for ns in namespaces:
                process = start_process(worker_command('graph', ns, mode, repr(duration_s),
                                                       kind, str(scenario)), log)
                children.append(process)
                pids_of[ns].append(process.pid)
        else:
            for ns in namespaces:
                if layout == graph_plan.TWO_PROCESS:
                    loop_args = graph_plan.loop_ros_args(
                        plans[ns], logs / f'{label}{ns.replace("/", "_")}.params.yaml')
                    process = start_process(
                        [executable('adaptive_pd', graph_plan.LOOP_EXECUTABLE), '--executor',
                         kind, *loop_args], log)
                    children.append(process)
                    pids_of[ns].append(process.pid)
                    continue
                for node_plan in plans[ns].nodes:
                    if node_plan.node_name == 'motor_sim':
                        continue
                    process = start_process(command(ns, node_plan), log)
                    children.append(process)
                    pids_of[ns].append(process.pid)
            if not probe.spin_until(lambda: all(probe.peers_ready(ns, layout)
                                                for ns in namespaces),
                                    60.0 + 10.0 * motors):
                raise RuntimeError('the estimators and controllers did not come up')
            for ns in namespaces:
                sim = plans[ns].node('motor_sim')
                process = start_process(command(ns, sim), log)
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
        stop_all(children)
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
