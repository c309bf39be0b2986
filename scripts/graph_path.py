"""Where the time of a 1 kHz sample goes, from the simulator's tick to its command.

``python scripts/graph_path.py [--seconds 10] [--out DIR]`` (after ``source scripts/_env.sh``)
runs the recommended deployment in real time at 1 kHz on paper_noisy, as ``graph_bench.py
--deployment`` does (``motor_sim`` and ``adaptive_loop``, the EventsExecutor), with each
executable behind a shim (``--shim ROLE ARGS...``) that stamps every sample's path with the
monotonic clock, which both processes share:

- ``motor_sim``: the timer's callback (the tick), the start and the end of the encoder
  message's publish, the command's callback;
- ``adaptive_loop``: the encoder callback's start and end, the estimator core's start and
  end (``update``, to the estimate), the start and the end of the command's publish, and the
  start and the end of the core's identification after the command (``finish``).

It prints the median, p90 and p99 of each segment of the path over the samples that went
through it, the run's deadline misses and latency as the bench reports them, and what the
/diagnostics reports and the garbage collector took during the run. The shim costs about
1 us per stamp. A benchmark, not a test: the figures follow the machine's load (printed).
"""

from __future__ import annotations

import argparse
import array
import atexit
import gc
import json
from pathlib import Path
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

#: Samples a shim keeps stamps for (600 s at 1 kHz).
_MAX_SAMPLES = 600_000
_NS_PER_MS = 1_000_000
#: The path's segments: (label, from stamp, to stamp).
SEGMENTS = (
    ('motor_sim: tick to encoder publish', 'tick', 'encoder_publish'),
    ('motor_sim: encoder publish (call)', 'encoder_publish', 'encoder_published'),
    ('DDS: encoder publish to loop callback', 'encoder_publish', 'loop_callback'),
    ('adaptive_loop: callback to estimator core', 'loop_callback', 'core'),
    ('adaptive_loop: estimator core', 'core', 'core_done'),
    ('adaptive_loop: core to command publish', 'core_done', 'command_publish'),
    ('adaptive_loop: command publish (call)', 'command_publish', 'command_published'),
    ('adaptive_loop: after the command (same callback)', 'command_published', 'loop_done'),
    ('adaptive_loop: of it, the estimator core after the command (finish)', 'finish',
     'finish_done'),
    ('DDS: command publish to motor_sim callback', 'command_publish', 'command_received'),
    ('sample to command (the bench latency)', 'encoder_publish', 'command_received'),
)


class _Stamps:
    """Monotonic stamps [ns] per sample index and name, durations of the rare events."""

    def __init__(self) -> None:
        self.points: Dict[str, 'array.array[int]'] = {}
        self.events: List[Tuple[str, int, int]] = []  # (what, monotonic end, duration)
        self.last = -1  # the largest sample index stamped

    def mark(self, name: str, k: int) -> None:
        points = self.points.get(name)
        if points is None:
            points = self.points[name] = array.array('q', [0]) * _MAX_SAMPLES
        if 0 <= k < _MAX_SAMPLES and points[k] == 0:
            points[k] = time.monotonic_ns()
            self.last = max(self.last, k)

    def timed(self, owner: Any, attribute: str, what: str) -> None:
        """Replace ``owner.attribute`` by a wrapper that records each call's duration."""
        function = getattr(owner, attribute)

        def wrapper(*args: Any, **kwargs: Any) -> Any:
            begin = time.perf_counter_ns()
            try:
                return function(*args, **kwargs)
            finally:
                self.events.append((what, time.monotonic_ns(), time.perf_counter_ns() - begin))

        setattr(owner, attribute, wrapper)

    def watch_gc(self) -> None:
        begin = [0]

        def on_gc(phase: str, info: Dict[str, Any]) -> None:
            if phase == 'start':
                begin[0] = time.perf_counter_ns()
            else:
                self.events.append((f'gc generation {info["generation"]}', time.monotonic_ns(),
                                    time.perf_counter_ns() - begin[0]))

        gc.callbacks.append(on_gc)

    def dump(self, path: Path) -> None:
        path.write_text(json.dumps({
            'points': {name: list(points[:self.last + 1])
                       for name, points in self.points.items()},
            'events': self.events}))


def _index(stamp: Any) -> int:
    return (stamp.sec * 1_000_000_000 + stamp.nanosec) // _NS_PER_MS


def _wrap_publisher(stamps: _Stamps, owner: Any, attribute: str, before: str,
                    after: str) -> None:
    publisher = getattr(owner, attribute)
    publish = publisher.publish

    def stamped(msg: Any) -> None:
        k = _index(msg.header.stamp)
        stamps.mark(before, k)
        publish(msg)
        stamps.mark(after, k)

    publisher.publish = stamped


def shim(role: str, args: List[str], out: Path) -> int:
    """Run the executable ``role`` with the stamps of the module docstring."""
    stamps = _Stamps()
    stamps.watch_gc()
    atexit.register(stamps.dump, out / f'path_{role}.json')
    argv = [role, *args]
    if role == 'motor_sim':
        from dc_motor_sim import node as sim_node

        sim = sim_node.MotorSimNode
        on_timer = sim._on_realtime_timer
        receive = sim.receive_command
        init = sim.__init__

        def timer(self: Any) -> None:
            stamps.mark('tick', self._sample + 1)
            on_timer(self)

        def command(self: Any, msg: Any, now_ns: int) -> None:
            stamps.mark('command_received', _index(msg.header.stamp))
            receive(self, msg, now_ns)

        def sim_init(self: Any, *a: Any, **kw: Any) -> None:
            init(self, *a, **kw)
            _wrap_publisher(stamps, self, '_encoder_publisher', 'encoder_publish',
                            'encoder_published')

        # On the class: the node hands its bound method to its Diagnostics when built.
        stamps.timed(sim, '_publish_diagnostics', 'motor_sim /diagnostics')
        sim._on_realtime_timer = timer
        sim.receive_command = command
        sim.__init__ = sim_init
        return int(sim_node.main(argv))
    from adaptive_pd import adaptive_loop
    from adaptive_pd.node import ControllerNode
    from algebraic_estimator.node import EstimatorNode

    estimator_init = EstimatorNode.__init__

    def estimator(self: Any, *a: Any, **kw: Any) -> None:
        # The node's own core: adaptive_loop warms a copy of it up first (warm_up), whose
        # samples are not the loop's.
        estimator_init(self, *a, **kw)
        core = self.estimator
        update, finish = core.update, core.finish
        # The sample whose identification finish runs: the newest the core took.
        newest = [0]

        def core_update(t: float, position: float, voltage: float) -> Any:
            k = newest[0] = round(t * 1000.0)
            stamps.mark('core', k)
            estimate = update(t, position, voltage)
            stamps.mark('core_done', k)
            return estimate

        def core_finish() -> None:
            stamps.mark('finish', newest[0])
            finish()
            stamps.mark('finish_done', newest[0])

        core.update, core.finish = core_update, core_finish

    EstimatorNode.__init__ = estimator
    for cls, what in ((EstimatorNode, 'estimator /diagnostics'),
                      (ControllerNode, 'controller /diagnostics')):
        stamps.timed(cls, 'publish_diagnostics', what)
    controller_init = ControllerNode.__init__

    def controller(self: Any, *a: Any, **kw: Any) -> None:
        controller_init(self, *a, **kw)
        _wrap_publisher(stamps, self, '_command_publisher', 'command_publish',
                        'command_published')

    ControllerNode.__init__ = controller
    connect = adaptive_loop.connect

    def connect_stamped(estimator: Any, controller_node: Any) -> None:
        connect(estimator, controller_node)
        for subscription in estimator.subscriptions:
            if subscription.topic_name.endswith('/encoder'):
                callback = subscription.callback

                def stamped(msg: Any, callback: Callable[[Any], None] = callback) -> None:
                    k = _index(msg.header.stamp)
                    stamps.mark('loop_callback', k)
                    callback(msg)
                    stamps.mark('loop_done', k)

                subscription.callback = stamped

    adaptive_loop.connect = connect_stamped
    return int(adaptive_loop.main(argv))


def _segments(points: Dict[str, List[int]]) -> List[Tuple[str, int, float, float, float]]:
    import numpy as np

    rows = []
    for label, start, end in SEGMENTS:
        a = np.asarray(points.get(start, []), dtype=np.int64)
        b = np.asarray(points.get(end, []), dtype=np.int64)
        n = min(len(a), len(b))
        a, b = a[:n], b[:n]
        both = (a > 0) & (b > 0)
        d = (b[both] - a[both]) / 1e3
        if len(d) == 0:
            continue
        rows.append((label, len(d), float(np.median(d)), float(np.percentile(d, 90)),
                     float(np.percentile(d, 99))))
    return rows


def analyse(out: Path) -> Dict[str, Any]:
    """Return the segments and the events within the run from the shims' files in ``out``."""
    points: Dict[str, List[int]] = {}
    events: List[Tuple[str, int, int]] = []
    for role in ('motor_sim', 'adaptive_loop'):
        data = json.loads((out / f'path_{role}.json').read_text())
        points.update(data['points'])
        events += [tuple(event) for event in data['events']]
    stamped = [t for values in points.values() for t in values if t]
    begin, end = min(stamped), max(stamped)
    during: Dict[str, List[float]] = {}
    for what, when, duration in events:
        if begin <= when <= end:
            during.setdefault(what, []).append(duration / 1e3)
    return {'segments': _segments(points), 'events': during,
            'seconds': (end - begin) / 1e9}


def report(result: Dict[str, Any], run: Dict[str, Any]) -> List[str]:
    """Markdown lines: the path's segments, then the rare events during the run."""
    import numpy as np

    latency = run.get('latency', {})
    lines = [f'paper_noisy, motor_sim + adaptive_loop, 1 kHz, {result["seconds"]:.0f} s, load '
             f'average {run.get("load_average", float("nan")):.2f}: missed deadlines '
             f'{100 * run.get("missed_fraction", float("nan")):.1f} %, latency median / p99 '
             f'{latency.get("median_ms", float("nan")):.2f} / '
             f'{latency.get("p99_ms", float("nan")):.2f} ms', '',
             '| segment of the path | samples | median, us | p90, us | p99, us |',
             '|---|---|---|---|---|']
    for label, n, median, p90, p99 in result['segments']:
        lines.append(f'| {label} | {n} | {median:.0f} | {p90:.0f} | {p99:.0f} |')
    lines += ['', '| during the run | count | median, us | max, us |', '|---|---|---|---|']
    for what, durations in sorted(result['events'].items()):
        lines.append(f'| {what} | {len(durations)} | {np.median(durations):.0f} | '
                     f'{max(durations):.0f} |')
    return lines


def _shim_executables(out: Path) -> Callable[[str, str], str]:
    """Return a stand-in of ``open_loop.executable`` that runs the two executables shimmed."""
    from dc_motor_bringup import open_loop

    real = open_loop.executable
    paths = {}
    for role in ('motor_sim', 'adaptive_loop'):
        path = out / f'shim_{role}'
        path.write_text(f'#!/bin/sh\nexec {sys.executable} {Path(__file__).resolve()} '
                        f'--out {out} --shim {role} "$@"\n')
        path.chmod(0o755)
        paths[role] = str(path)

    def executable(package: str, name: str) -> str:
        return paths.get(name) or real(package, name)

    return executable


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or '').split('\n')[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='real-time run [s]')
    parser.add_argument('--out', type=Path, default=Path('out/graph_path'),
                        help='output folder')
    parser.add_argument('--shim', nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.shim:
        role, *rest = args.shim
        return shim(role, rest, args.out)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from dc_motor_bringup import graph_plan, open_loop
    from graph_bench import isolate_environment
    from graph_runs import run_graph

    args.out.mkdir(parents=True, exist_ok=True)
    for old in args.out.glob('path_*.json'):
        old.unlink()
    isolate_environment()
    open_loop.executable = _shim_executables(args.out.resolve())
    logs = args.out / 'logs'
    logs.mkdir(exist_ok=True)
    run = run_graph(1, True, False, args.seconds, 0, logs, 'events',
                    graph_plan.resolve_scenario('paper_noisy'), layout=graph_plan.TWO_PROCESS,
                    rate_hz=1000.0)
    if run['status'] != 'done':
        print(f'the run failed: {run.get("reason")}', file=sys.stderr)
        return 1
    lines = report(analyse(args.out), run)
    print('\n'.join(lines))
    (args.out / 'graph_path.md').write_text('\n'.join(lines) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
