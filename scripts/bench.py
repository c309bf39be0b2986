"""Benchmarks of the estimator against its targets and its peers, printed as Markdown tables.

Run with ``./scripts/bench`` (``--quick`` for a smoke run of a few seconds). A run that is not
``--quick`` rewrites the block of each suite it ran in ``docs/benchmarks.md``
(:mod:`benchmark_docs`; ``--no-docs``: it does not). Writes ``--out`` (default ``out/bench``):
``bench.md`` with the tables and ``bench.json`` with every raw figure. No benchmark is a test;
the test suite only checks that ``--quick`` runs and writes both files. ``--sections`` chooses
the suites: ``estimator`` (below), ``graph`` (the node graph's loop rate, real-time latency and
scale: :mod:`graph_bench`) and ``emps`` (the real EMPS drive against its published parameters:
:mod:`emps_bench`); the full run has all three, ``--quick`` only the estimator unless
``--sections`` says otherwise.

Data sets, at 1 kHz, on the paper's motor (A = 61.13, B = 15.15, mu = 34.74) and two others
('slow' A = 12, B = 3, mu = 4; 'fast' A = 250, B = 40, mu = 80), each noise-free, with 1e-3 rad
Gaussian noise (several seeds) and with an encoder of 2000 counts per motor revolution behind
the paper's gear of 50:

- open loop, V = 5 + 2 sin(20 t) V from rest;
- closed loop, the paper's scheme with the pure cores in a plain loop (as
  ``tests/test_closed_loop_core.py``): ``DCMotor`` + ``AlgebraicEstimator`` + ``AdaptivePD``
  with a = 10, A0 = B0 = 1 and the default Bezier reference. The loop records (t, measured
  position, applied voltage), and every method gets that same record.

What is measured (issue 3's targets, then issue 6's peers):

1. The estimator against its targets (open loop): when A and B stay within 1 % (5 %), the
   errors at 0.02, 0.1, 0.4 and 1 s, when it says ready and its largest error from then on.
2. Identification against peers (:mod:`peers`): the time after which A, B and mu all stay
   within 1 % (5 %) and the error at the fixed times, for the algebraic estimator, fifth-order
   numerical derivatives with least squares, a state-variable filter with recursive least
   squares, an extended Kalman filter on (theta, theta', A, B, mu), and (at the fixed times
   only) the batch output-error fit with theta'(0) = 0 known; each peer as a ratio to the
   algebraic estimator on the same data, median and worst over the noise seeds. The race to
   1 % against each on-line peer, and the Cramer-Rao bound (:mod:`closed_loop_bound`, the
   motor starting at rest) beside every method's errors at the fixed times (issue 15).
3. State estimation: velocity and acceleration RMS errors from the estimator's ready time to
   the end, against fifth-order backward differences and a causal Savitzky-Golay
   differentiator with the estimator's state window.
4. The targets of issue 6 and issue 15's target 3, met or not and why.
5. The cost per sample at t = 1 s and, in the full run, at t = 600 s.

Further benchmarks (graph, latency, scale) plug in as functions of the :data:`BENCHMARKS`
tuple: each takes the :class:`BenchConfig` and returns :class:`Section` objects.
"""
import argparse
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
import importlib
import json
import os
from pathlib import Path
import platform
import sys
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from adaptive_pd import AdaptivePD, SafetySettings
from algebraic_estimator import AlgebraicEstimator
import numpy as np

SCRIPTS = Path(__file__).resolve().parent
if str(SCRIPTS) not in sys.path:
    sys.path.insert(0, str(SCRIPTS))
peers = importlib.import_module('peers')
benchmark_docs = importlib.import_module('benchmark_docs')
bench_runs = importlib.import_module('bench_runs')
bench_tables = importlib.import_module('bench_tables')


@dataclass(frozen=True)
class BenchConfig:
    """What a benchmark run covers."""

    quick: bool
    seeds: int
    duration: float
    motors: Tuple[str, ...]
    cost_seconds: float
    jobs: int
    sections: Tuple[str, ...] = ('estimator',)
    out: str = 'out/bench'


@dataclass
class Section:
    """One topic of the report: its Markdown lines and its raw figures."""

    title: str
    markdown: List[str]
    raw: Dict[str, object] = field(default_factory=dict)


def estimator_benchmarks(config: BenchConfig) -> List[Section]:
    """Run the estimator's benchmarks: targets, peers, states and cost per sample."""
    cases: List[bench_runs.Case] = []
    for loop in bench_runs.LOOPS:
        for motor in config.motors:
            cases.append(bench_runs.Case(motor, 0.0, 0, 0, loop))
            cases.extend(bench_runs.Case(motor, 1e-3, 0, s, loop) for s in range(config.seeds))
            cases.append(bench_runs.Case(motor, 0.0, 2000, 0, loop))
    begin = time.perf_counter()
    results: List[Dict[str, object]] = []
    jobs = [(case, config.duration) for case in cases]

    def progress(i: int, case: bench_runs.Case) -> None:
        print(f'[bench] {i + 1}/{len(cases)} {case.loop} loop {case.motor} {case.data} '
              f'seed={case.seed} ({time.perf_counter() - begin:.0f} s)', file=sys.stderr,
              flush=True)

    if config.jobs > 1:
        with ProcessPoolExecutor(max_workers=config.jobs) as pool:
            for i, result in enumerate(pool.map(bench_runs.evaluate_job, jobs)):
                progress(i, cases[i])
                results.append(result)
    else:
        for i, job in enumerate(jobs):
            results.append(bench_runs.evaluate_job(job))
            progress(i, cases[i])
    print(f'[bench] cost per sample over {config.cost_seconds:g} s of samples',
          file=sys.stderr, flush=True)
    cost = bench_runs.cost_profile(config.cost_seconds)
    times = [f'{tc:g}' for tc in bench_runs.CHECK_TIMES if tc <= config.duration + 1e-12]
    target_rows, target_raw = bench_tables.issue6_targets(results, times)
    race_rows, race_raw = bench_tables.issue15_targets(results, times)
    seeds_text = f'{config.seeds} noise seeds'
    sections = [
        Section('The estimator against its targets (open loop; A and B)',
                bench_tables.targets_table(results, times)
                + ['', 'Errors are the larger of |A/A_true - 1| and |B/B_true - 1| (worst over '
                   'the runs). Paper: A, B in 0.02 s noise-free, 0.4 s with 1e-3 rad noise.']),
        Section('Identification, open loop: every method on the same record',
                bench_tables.identification_table(results, 'open', times)
                + ['', bench_tables.ident_note(seeds_text)]),
        Section('Identification, closed loop (a = 10, A0 = B0 = 1, Bezier reference): every '
                'method on the recorded loop',
                bench_tables.identification_table(results, 'closed', times)
                + ['', bench_tables.ident_note(seeds_text)]),
        Section('Identification: peers over the algebraic estimator, same data',
                bench_tables.ratio_table(results, times) + ['', bench_tables.ratio_note()]),
        Section('State estimation after identification', bench_tables.states_table(results)
                + ['', bench_tables.states_note()]),
        Section('Issue 6 targets', target_rows + ['', 'Noisy runs: 1e-3 rad noise and the '
                                                  '2000-count encoder.'],
                {'targets': target_raw}),
        Section('The race to 1 % on A, B and mu against every on-line peer',
                bench_tables.race_table(results)
                + ['', bench_tables.race_note()]),
        Section("The Cramer-Rao bound beside the results (theta'(0) = 0 known)",
                bench_tables.bound_table(results, times) + ['', bench_tables.bound_note()]),
        Section('Issue 15 target 3', race_rows + ['', 'Noisy runs: 1e-3 rad noise and the '
                                                  '2000-count encoder.'],
                {'issue15_targets': race_raw}),
        Section('Cost per sample',
                [f'{cost["t_1s_us"]:.0f} us at t = 1 s, {cost["end_us"]:.0f} us at '
                 f't = {cost["end_s"]:g} s (median; Python, one core).'], {'cost': cost}),
    ]
    sections[0].raw = {'results': results, 'cost': cost,
                       'settings': {'svf_cutoff': bench_runs.SVF_CUTOFF,
                                    'svf_forgetting': bench_runs.SVF_FORGETTING,
                                    'direction_half_width': peers.DIRECTION_HALF_WIDTH,
                                    'state_window_samples': bench_runs.STATE_WINDOW_SAMPLES,
                                    'savgol_orders': list(bench_runs.SAVGOL_ORDERS),
                                    'ekf_prior_mean': list(peers.EKF_PRIOR_MEAN),
                                    'ekf_prior_std': list(peers.EKF_PRIOR_STD),
                                    'ideal_sensor_std': bench_runs.IDEAL_SENSOR_STD}}
    return sections


def graph_benchmarks(config: BenchConfig) -> List[Section]:
    """Run the graph's benchmarks (:mod:`graph_bench`): loop rate, real time, scale."""
    graph_bench = importlib.import_module('graph_bench')
    result = graph_bench.run_benchmarks(config.quick, Path(config.out))
    sections = [Section(title, markdown, {}) for title, markdown, _ in result.sections]
    targets: Dict[str, object] = {}
    for _, _, figures in result.sections:
        targets.update(figures)
    sections[0].raw = {'graph': result.raw, 'graph_targets': targets}
    return sections


def emps_benchmarks(config: BenchConfig) -> List[Section]:
    """Run the estimator on the real EMPS drive (:mod:`emps_bench`) beside the published data."""
    emps_bench = importlib.import_module('emps_bench')
    markdown, raw = emps_bench.run(emps_bench.DEFAULT_DATA, Path(config.out) / 'emps',
                                   config.quick)
    return [Section('A real drive: EMPS, against the published parameters', markdown,
                    {'emps': raw})]


#: Replays per path in the cost suite, alternated so that a change of the machine's load
#: falls on both paths alike.
COST_REPEATS = 3


def _replay_costs(record: bench_runs.Record,
                  reference: bool) -> Tuple[np.ndarray, np.ndarray]:
    """Return each sample's cost (s) replaying ``record`` open loop: to the estimate, after it.

    ``update`` returns the estimate the command needs; ``finish`` identifies from the sample
    afterwards (on line: after the command went out). A sample costs their sum.
    """
    estimator = AlgebraicEstimator(sample_time=bench_runs.H, reference=reference)
    samples = list(zip(record['t'].tolist(), record['position'].tolist(),
                       record['voltage'].tolist()))
    to_estimate = np.zeros(len(samples))
    after = np.zeros(len(samples))
    clock = time.perf_counter
    for k, (t, position, voltage) in enumerate(samples):
        start = clock()
        estimator.update(t, position, voltage)
        middle = clock()
        estimator.finish()
        to_estimate[k], after[k] = middle - start, clock() - middle
    return to_estimate, after


def _controller_costs(
        record: bench_runs.Record) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-update cost (s) of the controller, of it without the safety monitor, and of a PD law.

    The estimates are the estimator's on the record; the PD law (two products and a
    clamp, in plain floats) is the baseline the controller's figure is a ratio to. The
    controller with ``SafetySettings(enabled=False)`` gives the same commands on this record
    (no check fires) and shows what the monitor's checks cost.
    """
    estimator = AlgebraicEstimator(sample_time=bench_runs.H)
    samples = list(zip(record['t'].tolist(), record['position'].tolist(),
                       record['voltage'].tolist()))
    estimates = [estimator.update(t, position, voltage) for t, position, voltage in samples]
    controller = AdaptivePD(a=10.0, A0=1.0, B0=1.0)
    unchecked = AdaptivePD(a=10.0, A0=1.0, B0=1.0, safety=SafetySettings(enabled=False))
    law = np.zeros(len(samples))
    costs = np.zeros(len(samples))
    unchecked_costs = np.zeros(len(samples))
    clock = time.perf_counter
    kp, kv, limit = 100.0, 20.0, 10.0
    for k, ((t, position, _), estimate) in enumerate(zip(samples, estimates)):
        start = clock()
        controller.update(t, position, estimate)
        costs[k] = clock() - start
        start = clock()
        unchecked.update(t, position, estimate)
        unchecked_costs[k] = clock() - start
        start = clock()
        command = kp * (1.0 - position) + kv * (0.0 - estimate.velocity)
        min(max(command, -limit), limit)
        law[k] = clock() - start
    return costs, unchecked_costs, law


def cost_benchmarks(config: BenchConfig) -> List[Section]:
    """Per-sample cost of the estimator core and the controller core (issue 17).

    The estimator's default (batched) path against its plain formulation
    (``reference=True``), each replaying the same record open loop, alternated
    :data:`COST_REPEATS` times; the medians are of every sample of every replay, and the
    ratio is the load-independent figure. The default path's sample also in its two parts:
    ``update``, to the estimate the command needs, and ``finish``, after it. Records: the
    paper's noisy closed loop (the paper_noisy scenario's motor, noise, seed and controller,
    from the pure cores) and the open loop V = 5 + 2 sin(20 t) V, whose identification window
    grows for the whole run.
    """
    duration_closed, duration_open = (1.0, 0.5) if config.quick else (8.0, 3.0)
    load_before = os.getloadavg()
    records = {
        f'closed loop, paper_noisy, {duration_closed:g} s':
            bench_runs.closed_loop(bench_runs.Case('paper', 1e-3, 0, 1, 'closed'),
                                   duration_closed)[0],
        f'open loop, 1e-3 rad noise, {duration_open:g} s':
            bench_runs.simulate(bench_runs.Case('paper', 1e-3, 0, 0), duration_open),
    }
    rows = ['| record | path | median, us | p90, us | p99, us | samples | ratio to the plain '
            'path |', '|---|---|---|---|---|---|---|']
    raw: Dict[str, object] = {}
    for name, record in records.items():
        costs: Dict[bool, List[Tuple[np.ndarray, np.ndarray]]] = {False: [], True: []}
        for _ in range(1 if config.quick else COST_REPEATS):
            for reference in (True, False):
                costs[reference].append(_replay_costs(record, reference))
        parts = {reference: (np.concatenate([c[0] for c in runs]),
                             np.concatenate([c[1] for c in runs]))
                 for reference, runs in costs.items()}
        fast = parts[False][0] + parts[False][1]
        plain = parts[True][0] + parts[True][1]
        ratio = float(np.median(fast) / np.median(plain))
        to_estimate, after = parts[False]
        for label, values, shown in (
                ('plain (reference=True), per sample', plain, '1'),
                ('default, per sample (update + finish)', fast, f'{ratio:.2f}'),
                ('default, sample to estimate (update)', to_estimate, '-'),
                ('default, after the estimate (finish)', after, '-')):
            rows.append(f'| {name} | {label} | {np.median(values) * 1e6:.0f} | '
                        f'{np.percentile(values, 90) * 1e6:.0f} | '
                        f'{np.percentile(values, 99) * 1e6:.0f} | {values.size} | {shown} |')
        raw[name] = {'default_us': float(np.median(fast) * 1e6),
                     'reference_us': float(np.median(plain) * 1e6), 'ratio': ratio,
                     'update_us': float(np.median(to_estimate) * 1e6),
                     'update_p99_us': float(np.percentile(to_estimate, 99) * 1e6),
                     'finish_us': float(np.median(after) * 1e6),
                     'finish_p99_us': float(np.percentile(after, 99) * 1e6)}
    closed = records[next(iter(records))]
    controller, unchecked, law = _controller_costs(closed)
    ctl_ratio = float(np.median(controller) / np.median(law))
    rows += ['', '| core | median, us | p90, us | ratio to a bare PD law in floats |',
             '|---|---|---|---|',
             f'| controller (AdaptivePD.update, closed-loop record) | '
             f'{np.median(controller) * 1e6:.1f} | {np.percentile(controller, 90) * 1e6:.1f} | '
             f'{ctl_ratio:.0f} |',
             f'| controller, safety monitor off (SafetySettings(enabled=False)) | '
             f'{np.median(unchecked) * 1e6:.1f} | {np.percentile(unchecked, 90) * 1e6:.1f} | '
             f'{np.median(unchecked) / np.median(law):.0f} |',
             f'| bare PD law (baseline) | {np.median(law) * 1e6:.2f} | '
             f'{np.percentile(law, 90) * 1e6:.2f} | 1 |']
    raw['controller'] = {'median_us': float(np.median(controller) * 1e6),
                         'safety_off_us': float(np.median(unchecked) * 1e6),
                         'law_us': float(np.median(law) * 1e6), 'ratio': ctl_ratio}
    load_after = os.getloadavg()
    rows += ['', f'Load average {load_before[0]:.2f} before, {load_after[0]:.2f} after (1 min); '
             'one Python thread, time.perf_counter around each call. The two estimator paths '
             'give the same estimates to rounding (tests/test_estimator_fast_path.py). A '
             'sample is update (the checks, the buffers and the state estimates: what the '
             'command waits for) and finish (the identification from the sample, which the '
             'loop runs after the command went out).']
    return [Section('Cost per sample of the cores', rows, {'cost_per_sample': raw})]


#: The benchmark suites by name, in report order. Each takes the configuration and returns
#: its sections.
BENCHMARKS: Tuple[Tuple[str, Callable[[BenchConfig], List[Section]]], ...] = (
    ('estimator', estimator_benchmarks), ('graph', graph_benchmarks), ('emps', emps_benchmarks),
    ('cost', cost_benchmarks))


def render(config: BenchConfig, sections: List[Section], elapsed: float) -> str:
    """Return the Markdown report."""
    machine = (f'Machine: {platform.machine()}, {platform.python_implementation()} '
               f'{platform.python_version()}, numpy {np.__version__}; {elapsed:.0f} s with '
               f'{config.jobs} job(s).')
    if 'estimator' not in config.sections:
        lines = [f'# Benchmark: {", ".join(config.sections)} '
                 f'({"quick" if config.quick else "full"})', '', machine]
    else:
        lines = [
            f'# Estimator benchmark ({"quick" if config.quick else "full"})',
            '',
            f'1 kHz, {config.duration:g} s per run, motors {", ".join(config.motors)}, open '
            f'loop V = 5 + 2 sin(20 t) V and the closed loop; {config.seeds} noise seeds. '
            + machine,
        ]
    for section in sections:
        lines += ['', f'## {section.title}', ''] + section.markdown
    return '\n'.join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or '').split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='a smoke run (seconds)')
    parser.add_argument('--out', default='out/bench', help='output folder')
    parser.add_argument('--jobs', type=int, default=None,
                        help='worker processes for the data sets (default 1 quick, 2 full)')
    parser.add_argument('--sections', default=None,
                        help='comma-separated suites: estimator, graph, emps, cost (default '
                        'all; estimator only with --quick)')
    parser.add_argument('--no-docs', dest='docs', action='store_false',
                        help='leave docs/benchmarks.md as it is (a run rewrites the blocks of '
                        'the suites it ran; --quick never does)')
    args = parser.parse_args(argv)
    args.docs = args.docs and not args.quick
    names = [name for name, _ in BENCHMARKS]
    sections = (tuple(args.sections.split(',')) if args.sections
                else ('estimator',) if args.quick else tuple(names))
    unknown = [name for name in sections if name not in names]
    if unknown:
        parser.error(f'unknown section(s) {", ".join(unknown)}: choose from {", ".join(names)}')
    config = BenchConfig(
        quick=args.quick, seeds=2 if args.quick else 10, duration=0.5 if args.quick else 1.2,
        motors=('paper',) if args.quick else tuple(bench_runs.MOTORS),
        cost_seconds=5.0 if args.quick else 600.0,
        jobs=args.jobs if args.jobs is not None else (1 if args.quick else 2),
        sections=sections, out=args.out)
    begin = time.perf_counter()
    results: List[Section] = []
    for name, bench in BENCHMARKS:
        if name in config.sections:
            start = time.perf_counter()
            suite = bench(config)
            results += suite
            if args.docs:
                benchmark_docs.update_block(name, render(
                    replace(config, sections=(name,)), suite, time.perf_counter() - start),
                    ['./scripts/bench', '--sections', name])
    report = render(config, results, time.perf_counter() - begin)
    print(report)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'bench.md').write_text(report + '\n')
    raw: Dict[str, object] = {'config': asdict(config)}
    for section in results:
        raw.update(section.raw)
    (out / 'bench.json').write_text(json.dumps(raw, indent=1, allow_nan=False))
    print(f'[bench] wrote {out / "bench.md"} and {out / "bench.json"}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
