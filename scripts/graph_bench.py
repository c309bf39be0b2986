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

The workers are :mod:`graph_workers`, the measurements :mod:`graph_runs`, the tables and the
targets :mod:`graph_report`; this module runs them in order and writes the report.

CPU per sample is the user + system time of the graph's processes (``/proc``) between the
same two reports, per sample and motor: on a 2-core machine 1 ms of CPU per sample is all
of one core at 1 kHz. The load average before each measurement is recorded: other work on
the machine shows in every figure.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, field
import json
import math
import os
from pathlib import Path
import random
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from benchmark_docs import update_block
from graph_report import (
    deployment_table, measurement_key, render, SCALE_RATE_HZ, sections_from_raw)
from graph_runs import ceiling, graph_config, GraphConfig, rate_scenario, realtime_ping, run_graph
from graph_workers import graph_worker, hop_worker, SAMPLE_TIME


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
            key = measurement_key(kind, processes)
            step(f'raw ceiling, {kind}, {processes} process(es)')
            raw['ceiling'][key] = ceiling(processes, config, logs, kind)
            step(f'lock-step graph, {kind}, {processes} process(es)')
            raw['lockstep'][key] = run_graph(1, False, processes == 1, duration,
                                             config.warmup_samples, logs, kind)
    for kind in config.executors:
        for processes in (3, 1):
            step(f'real time at 1 kHz, {kind}, {processes} process(es)')
            raw['realtime'][measurement_key(kind, processes, 1000.0)] = run_graph(
                1, True, processes == 1, config.realtime_seconds, 0, logs, kind)
    for rate in config.extra_rates_hz:
        step(f'real time at {rate:g} Hz, 3 processes')
        raw['realtime'][measurement_key('single', 3, rate)] = run_graph(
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
    parser.add_argument('--no-docs', action='store_true',
                        help='--deployment: leave docs/benchmarks.md as it is')
    parser.add_argument('--worker', nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        kind, *rest = args.worker
        if kind == 'hop':
            role, loops, warmup, timeout, executor = rest
            return hop_worker(role, int(loops), int(warmup), float(timeout), executor)
        namespace, mode, duration, executor, scenario, *only = rest
        return graph_worker(namespace, mode == 'realtime', float(duration), executor,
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
        if not args.no_docs:
            update_block('deployment', '\n'.join(
                ['# Real time in the recommended deployment', '',
                 f'{args.deployment:g} s per run, paper_noisy, EventsExecutor, no priority. The '
                 'ping rows are the raw rclpy loop of the same layout in real time, run just '
                 'before each graph row: the baseline on a shared machine.', ''] +
                deployment_table(rows)), ['python', 'scripts/graph_bench.py',
                                          *(argv if argv is not None else sys.argv[1:])])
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
