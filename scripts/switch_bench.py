#!/usr/bin/env python3
"""When the paper's closed loop switches, how right it is then, and whether the deviations say so.

Usage (from ``source scripts/_env.sh``)::

    python scripts/switch_bench.py                 # 30 seeds, both estimators, 2 jobs
    python scripts/switch_bench.py --seeds 4 --jobs 1 --no-docs

Runs the paper's scenario through the pure cores (``closed_loop`` of ``scripts/motor_sweep.py``:
A0 = B0 = 1, the Bezier reference from 0.2 rad, the motor at rest at 0) with the estimator's
output-error stage off (``algebraic``: the windows alone) and on (``output-error``), and
measures issue 15's target 1:

- the noisy loop (1e-3 rad of Gaussian noise) at a = 10 and a = 20 for each seed: the
  certified switch time (the first sample the controller switches on a ready estimate), A and
  B at the switch, and their predicted deviations there;
- the calibration of those deviations: how often |A - A_true| and |B - B_true| are within
  two predicted deviations (at least 90 % is the target; 95 % for Gaussian errors);
- the noise-free loop and the loop behind an encoder of 2000 counts per revolution (one run
  each: nothing random);
- the cost of one estimator update with and without the stage, on the recorded samples of the
  noisy loop of seed 0 (median and 99th percentile over the samples, microseconds, this
  machine under its load).

Prints Markdown tables and writes them into the ``switch`` block of
``docs/benchmarks/switch.md`` (with the command, the date and the machine) unless ``--no-docs``.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
import math
from pathlib import Path
import statistics
import sys
import time
from typing import Dict, List, Optional, Sequence, Tuple

from adaptive_pd import AdaptivePD
from algebraic_estimator import AlgebraicEstimator, EstimatorSettings
from algebraic_estimator.output_error import OutputErrorFilter
import benchmark_docs
from dc_motor_sim import DCMotor, Encoder, EncoderParameters, MotorParameters
from motor_sweep import closed_loop, H
import numpy as np

TRUE = MotorParameters()
NOISE = 1e-3
DOC = benchmark_docs.ROOT / 'docs' / 'benchmarks' / 'switch.md'
#: (name, estimator settings).
VARIANTS: Tuple[Tuple[str, Dict[str, object]], ...] = (
    ('algebraic', {'output_error': False}), ('output-error', {'output_error': True}))
#: Issue 15, target 1: certified switch median and worst (s), A and B within this at the
#: switch on all seeds but one, the a = 20 loop's allowance over the a = 10 one (s), the loop
#: behind 2000 counts by this (s), and the calibration's share within two deviations.
MEDIAN_TARGET, WORST_TARGET, ACCURACY, A20_ALLOWANCE, COUNTS_TARGET, CALIBRATION = (
    0.40, 0.5, 0.01, 0.1, 0.1, 0.9)


def run(job: Tuple[str, float, int, float, int, float]) -> Dict[str, object]:
    """Run one closed loop; return the switch time and A, B and their deviations there."""
    variant, noise, seed, a, counts, duration = job
    settings = dict(VARIANTS)[variant]
    result = closed_loop(duration, noise=noise, seed=seed, a=a, estimator_settings=settings,
                         counts_per_revolution=counts)
    row: Dict[str, object] = {'variant': variant, 'noise': noise, 'seed': seed, 'a': a,
                              'counts': counts, 't_switch': None}
    if result['at_switch'] is not None:
        t_switch, at = result['at_switch']
        row.update(t_switch=t_switch, A=at.A, B=at.B, A_std=at.A_std, B_std=at.B_std)
    return row


def _relative(row: Dict[str, object]) -> Tuple[float, float]:
    return (abs(float(row['A']) / TRUE.A - 1.0), abs(float(row['B']) / TRUE.B - 1.0))


def _within_two(row: Dict[str, object]) -> List[bool]:
    return [abs(float(row['A']) - TRUE.A) <= 2.0 * float(row['A_std']),
            abs(float(row['B']) - TRUE.B) <= 2.0 * float(row['B_std'])]


def noisy_table(rows: List[Dict[str, object]], seeds: int) -> List[str]:
    """Return the noisy loops' table: switch times, accuracy, calibration; then the verdicts."""
    lines = ['| estimator | a, 1/s | switched | switch median / worst, s '
             '| A and B within 1 % at the switch | A, B within 2 predicted deviations '
             '| worst of A, B at the switch, % |',
             '|---|---|---|---|---|---|---|']
    verdict = []
    for variant, _ in VARIANTS:
        medians = {}
        per_seed: Dict[float, Dict[int, float]] = {}
        for a in (10.0, 20.0):
            mine = [r for r in rows if r['variant'] == variant and r['a'] == a
                    and r['noise'] > 0.0]
            switched = [r for r in mine if r['t_switch'] is not None]
            times = [float(r['t_switch']) for r in switched]
            per_seed[a] = {int(r['seed']): float(r['t_switch']) for r in switched}
            accurate = sum(1 for r in switched if max(_relative(r)) <= ACCURACY)
            calibrated = [ok for r in switched for ok in _within_two(r)]
            worst = max((max(_relative(r)) for r in switched), default=math.nan)
            timing = (f'{statistics.median(times):.3f} / {max(times):.3f}' if times else '-')
            share = (f'{sum(calibrated)} of {len(calibrated)} '
                     f'({100.0 * sum(calibrated) / len(calibrated):.0f} %)'
                     if calibrated else '-')
            lines.append(f'| {variant} | {a:g} | {len(switched)} of {len(mine)} | {timing} '
                         f'| {accurate} of {len(mine)} | {share} | {100.0 * worst:.2f} |')
            medians[a] = statistics.median(times) if times else math.inf
            if a == 10.0:
                ok = (len(switched) == len(mine) and bool(times)
                      and medians[a] <= MEDIAN_TARGET and max(times) <= WORST_TARGET
                      and accurate >= len(mine) - 1
                      and sum(calibrated) >= CALIBRATION * len(calibrated))
                verdict.append(f'{variant}: a = 10 {"meets" if ok else "misses"} target 1 '
                               f'(median <= {MEDIAN_TARGET} s, worst <= {WORST_TARGET} s, '
                               f'1 % on all but one seed, >= {100 * CALIBRATION:.0f} % '
                               'within two deviations)')
        later = sum(1 for seed, t20 in per_seed[20.0].items()
                    if seed in per_seed[10.0] and t20 > per_seed[10.0][seed] + A20_ALLOWANCE)
        missing = seeds - len(per_seed[20.0])
        verdict.append(
            f'{variant}: a = 20 median {medians[20.0]:.3f} s against a = 10 '
            f'{medians[10.0]:.3f} s + {A20_ALLOWANCE:g} s; seeds where a = 20 switches more '
            f'than {A20_ALLOWANCE:g} s after a = 10: {later}, never switched: {missing}')
    return lines + [''] + [f'- {line}' for line in verdict]


def exact_table(rows: List[Dict[str, object]]) -> List[str]:
    """Return the table of the noise-free loop and the loop behind 2000 counts."""
    lines = ['| estimator | encoder | switch, s | A off at the switch, % '
             '| B off at the switch, % |', '|---|---|---|---|---|']
    for variant, _ in VARIANTS:
        for counts, name in ((0, 'exact'), (2000, '2000 counts')):
            row = next(r for r in rows if r['variant'] == variant and r['noise'] == 0.0
                       and r['counts'] == counts)
            if row['t_switch'] is None:
                lines.append(f'| {variant} | {name} | never | - | - |')
                continue
            rel_a, rel_b = _relative(row)
            lines.append(f'| {variant} | {name} | {float(row["t_switch"]):.3f} '
                         f'| {100.0 * rel_a:.4f} | {100.0 * rel_b:.4f} |')
    return lines


def record(duration: float, seed: int) -> List[Tuple[float, float, float]]:
    """Return (t, measured position, applied voltage) of the noisy loop of ``seed``."""
    motor = DCMotor(TRUE)
    encoder = Encoder(EncoderParameters(noise_std=NOISE, seed=seed))
    estimator = AlgebraicEstimator(sample_time=H, output_error=True)
    controller = AdaptivePD(a=10.0, A0=1.0, B0=1.0)
    applied, samples = 0.0, []
    for k in range(int(round(duration / H)) + 1):
        t = k * H
        measured = encoder.measure(motor.position)
        samples.append((t, measured, applied))
        applied = motor.step(controller.update(t, measured,
                                               estimator.update(t, measured, applied)), H)
    return samples


def bound_ready_time(samples: List[Tuple[float, float, float]], until: float) -> float:
    """When the Cramer-Rao bound of a record meets the stage's readiness, s (inf: never).

    One pass of the stage's fit (:class:`OutputErrorFilter`) linearized at the true motor, with
    the stage's priors (30 % of A, of max(B, viscous_scale) and of max(mu, A max|V|)): its
    covariance is the bound of that record with theta'(0) = 0 known, and the time is the first
    sample at which its deviations of A and B, relative as the stage's readiness takes them,
    are within ``output_error_ready_rel_std``. The stage's own covariance is that of its
    linearization, near the truth but not at it; where the model sticks at the truth and
    slides at the fit (or the reverse) the two differ by up to a tenth (seed 1: 0.544 % on B
    at the truth, 0.49 % at the stage's fit, at 0.332 s).
    """
    settings = EstimatorSettings()
    prior = settings.output_error_prior_rel_std
    truth = (TRUE.A, TRUE.B, TRUE.mu)
    largest = max(abs(v) for t, _, v in samples if t <= until)
    fit = OutputErrorFilter(H, samples[0][1], truth, truth,
                            (prior * TRUE.A, prior * max(TRUE.B, settings.viscous_scale),
                             prior * max(TRUE.mu, TRUE.A * largest)), NOISE)
    ready = settings.output_error_ready_rel_std
    for t, measured, applied in samples[1:]:
        if t > until:
            break
        fit.step(applied, measured, NOISE)
        state = fit.state()
        if (state.A_std / TRUE.A <= ready
                and state.B_std / max(TRUE.B, 1.0 / state.t) <= ready):
            return t
    return math.inf


def late_table(rows: List[Dict[str, object]], duration: float) -> List[str]:
    """Return the a = 10 output-error seeds beyond the worst target beside their bound."""
    late = sorted((r for r in rows if r['variant'] == 'output-error' and r['a'] == 10.0
                   and r['noise'] > 0.0 and r['t_switch'] is not None
                   and float(r['t_switch']) > WORST_TARGET), key=lambda r: int(r['seed']))
    if not late:
        return [f'No seed switches after {WORST_TARGET:g} s.']
    lines = ['| seed | switch, s | bound of the record meets the readiness, s |', '|---|---|---|']
    for row in late:
        bound = bound_ready_time(record(duration, int(row['seed'])), duration)
        lines.append(f'| {row["seed"]} | {float(row["t_switch"]):.3f} | {bound:.3f} |')
    return lines


def cost_table(duration: float) -> List[str]:
    """Median and 99th percentile of one estimator update, us, with and without the stage."""
    samples = record(duration, 0)
    lines = ['| estimator | update median, us | 99th percentile, us |', '|---|---|---|']
    for variant, settings in VARIANTS:
        estimator = AlgebraicEstimator(sample_time=H, **settings)
        costs = []
        for t, measured, applied in samples:
            start = time.perf_counter_ns()
            estimator.update(t, measured, applied)
            costs.append((time.perf_counter_ns() - start) / 1e3)
        lines.append(f'| {variant} | {statistics.median(costs):.0f} '
                     f'| {float(np.percentile(costs, 99)):.0f} |')
    return lines


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or '').split('\n')[0])
    parser.add_argument('--seeds', type=int, default=30, help='noise seeds 0..N-1 (30)')
    parser.add_argument('--duration', type=float, default=1.0,
                        help='s per run (1.0; a run that has not switched by then never did)')
    parser.add_argument('--jobs', type=int, default=2, help='processes (2)')
    parser.add_argument('--no-docs', dest='docs', action='store_false',
                        help='do not write the switch block of the Markdown file')
    parser.add_argument('--doc', type=Path, default=DOC,
                        help='the Markdown file of the block (docs/benchmarks/switch.md)')
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.jobs < 1 or not args.duration > 0.0:
        parser.error('--seeds and --jobs must be >= 1, --duration > 0 s')
    jobs = [(variant, NOISE, seed, a, 0, args.duration) for variant, _ in VARIANTS
            for a in (10.0, 20.0) for seed in range(args.seeds)]
    jobs += [(variant, 0.0, 0, 10.0, counts, args.duration) for variant, _ in VARIANTS
             for counts in (0, 2000)]
    started = time.monotonic()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(run, jobs))
    elapsed = time.monotonic() - started
    lines = [f"# Switch benchmark: the paper's closed loop, {args.seeds} noise seeds", '',
             f'Pure cores, 1 kHz, {args.duration:g} s per run, A0 = B0 = 1, noise '
             f'{NOISE:g} rad; {len(jobs)} runs in {elapsed:.0f} s on {args.jobs} job(s).', '',
             '## Noisy closed loop: the certified switch', ''] + noisy_table(rows, args.seeds)
    lines += ['', f'## Output-error seeds after {WORST_TARGET:g} s (a = 10): the information '
              'in their records', ''] + late_table(rows, args.duration)
    lines += ['', '## Noise-free and behind 2000 counts', ''] + exact_table(rows)
    lines += ['', '## Cost of an estimator update (noisy loop, seed 0)', '']
    lines += cost_table(args.duration)
    text = '\n'.join(lines)
    print(text)
    if args.docs:
        benchmark_docs.update_block('switch', text, path=args.doc)
    return 0


if __name__ == '__main__':
    sys.exit(main())
