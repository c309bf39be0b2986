"""Benchmarks of the estimator against its targets, printed as a Markdown table.

Run with ``./scripts/bench`` (``--quick`` for a smoke run). Writes ``--out`` (default
``out/bench``): ``bench.md`` with the table and ``bench.json`` with every raw figure. No
benchmark is a test; the test suite only checks that ``--quick`` runs.

What is measured (issue 3's targets), open loop with the exciting input
V = 5 + 2 sin(20 t) V at 1 kHz, on the paper's motor and on two others:

- the first time after which A and B stay within 1 % (and 5 %) of the truth, and the errors at
  0.02, 0.1, 0.4 and 1 s, noise-free, with 1e-3 rad Gaussian noise (over several seeds) and
  with an encoder of 2000 counts per motor revolution behind the paper's gear of 50;
- when the estimator says ready, and its largest error from then on;
- the velocity RMS error after identification, against fifth-order backward differences on
  the same data;
- the cost per sample in microseconds at t = 1 s and, in the full run, at t = 600 s.
"""

import argparse
from dataclasses import dataclass
import json
import math
from pathlib import Path
import platform
import sys
import time
from typing import Callable, Dict, List, Optional, Sequence

from algebraic_estimator import AlgebraicEstimator
from dc_motor_sim import DCMotor, Encoder, EncoderParameters, MotorParameters
import numpy as np

H = 1e-3
MOTORS = {
    'paper': MotorParameters(),
    'slow': MotorParameters(A=12.0, B=3.0, mu=4.0),
    'fast': MotorParameters(A=250.0, B=40.0, mu=80.0),
}
CHECK_TIMES = (0.02, 0.1, 0.4, 1.0)


def exciting(t: float) -> float:
    """Return the open-loop input, V."""
    return 5.0 + 2.0 * math.sin(20.0 * t)


@dataclass
class Case:
    """One data set."""

    motor: str
    noise: float
    counts: int
    seed: int


def simulate(case: Case, duration: float,
             law: Callable[[float], float] = exciting) -> Dict[str, np.ndarray]:
    """Return one open-loop run: t, measured position, applied voltage, true velocity."""
    motor = DCMotor(MOTORS[case.motor])
    encoder = Encoder(EncoderParameters(counts_per_revolution=case.counts,
                                        noise_std=case.noise, seed=case.seed))
    n = int(round(duration / H))
    out = {key: np.zeros(n + 1) for key in ('t', 'position', 'voltage', 'velocity')}
    out['position'][0] = encoder.measure(0.0)
    for k in range(1, n + 1):
        out['voltage'][k] = motor.step(law((k - 1) * H), H)
        out['t'][k] = k * H
        out['position'][k] = encoder.measure(motor.position)
        out['velocity'][k] = motor.velocity
    return out


def run_estimator(data: Dict[str, np.ndarray], **settings: object) -> Dict[str, np.ndarray]:
    """Feed the samples to an estimator; return its outputs and the cost per sample."""
    est = AlgebraicEstimator(sample_time=H, **settings)  # type: ignore[arg-type]
    n = data['t'].size
    out = {key: np.zeros(n) for key in ('A', 'B', 'mu', 'velocity', 'ready', 'cost')}
    clock = time.perf_counter
    for k in range(n):
        start = clock()
        e = est.update(float(data['t'][k]), float(data['position'][k]),
                       float(data['voltage'][k]))
        out['cost'][k] = clock() - start
        out['A'][k], out['B'][k], out['mu'][k] = e.A, e.B, e.mu
        out['velocity'][k], out['ready'][k] = e.velocity, float(e.ready)
    return out


def settle_time(t: np.ndarray, rel_error: np.ndarray, tolerance: float) -> Optional[float]:
    """First time after which the error stays within tolerance to the end, s."""
    outside = np.nonzero(rel_error > tolerance)[0]
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == t.size - 1:
        return None
    return float(t[outside[-1] + 1])


def evaluate(case: Case, duration: float) -> Dict[str, object]:
    """All figures of one data set."""
    params = MOTORS[case.motor]
    data = simulate(case, duration)
    alg = run_estimator(data)
    num = run_estimator(data, state_method='numerical')
    t = data['t']
    rel = np.maximum(np.abs(alg['A'] / params.A - 1.0), np.abs(alg['B'] / params.B - 1.0))
    ready_idx = np.nonzero(alg['ready'] > 0)[0]
    result: Dict[str, object] = {
        'motor': case.motor, 'noise': case.noise, 'counts': case.counts, 'seed': case.seed,
        't_1pct': settle_time(t, rel, 0.01), 't_5pct': settle_time(t, rel, 0.05),
        'errors_at': {f'{tc:g}': float(rel[int(round(tc / H))]) for tc in CHECK_TIMES
                      if tc <= duration},
        't_ready': float(t[ready_idx[0]]) if ready_idx.size else None,
        'max_error_when_ready': float(rel[ready_idx].max()) if ready_idx.size else None,
        'mu_error_end': float(abs(alg['mu'][-1] / params.mu - 1.0)),
        'cost_us_median': float(np.median(alg['cost']) * 1e6),
    }
    if ready_idx.size:
        sl = slice(int(ready_idx[0]), None)
        result['velocity_rms'] = float(np.sqrt(np.mean((alg['velocity'][sl]
                                                        - data['velocity'][sl]) ** 2)))
        result['velocity_rms_numerical'] = float(np.sqrt(np.mean(
            (num['velocity'][sl] - data['velocity'][sl]) ** 2)))
    return result


def cost_profile(seconds: float) -> Dict[str, float]:
    """Cost per sample around t = 1 s and at the end of a long noisy run, microseconds."""
    data = simulate(Case('paper', 1e-3, 0, 0), seconds)
    out = run_estimator(data)
    k1 = int(round(1.0 / H))
    end = out['cost'].size
    return {'t_1s_us': float(np.median(out['cost'][k1 - 500:k1 + 500]) * 1e6),
            'end_s': seconds,
            'end_us': float(np.median(out['cost'][end - 1000:end]) * 1e6)}


def fmt(value: object, percent: bool = False) -> str:
    if value is None:
        return 'never'
    if isinstance(value, float) and math.isnan(value):
        return 'n/a'
    if isinstance(value, float):
        return f'{100 * value:.3g} %' if percent else f'{value:.3g}'
    return str(value)


def summarize(results: List[Dict[str, object]], label: str) -> List[str]:
    """Median and worst over seeds for each (motor, case), as table rows."""
    rows = []
    groups: Dict[tuple, List[Dict[str, object]]] = {}
    for r in results:
        groups.setdefault((r['motor'], r['noise'], r['counts']), []).append(r)
    for (motor, noise, counts), items in groups.items():
        case = 'noise-free' if not noise and not counts else (
            f'noise {noise:g} rad' if noise else f'{counts} counts/rev')

        def worst(key: str) -> object:
            vals = [it[key] for it in items]
            return None if any(v is None for v in vals) else max(vals)  # type: ignore

        def med(key: str) -> object:
            vals = [it[key] for it in items]
            return None if any(v is None for v in vals) else float(np.median(vals))

        err = {tc: max(it['errors_at'].get(tc, math.nan) for it in items)  # type: ignore
               for tc in ('0.02', '0.1', '0.4', '1')}
        vel = [it.get('velocity_rms') for it in items]
        veln = [it.get('velocity_rms_numerical') for it in items]
        vel_txt = (f'{np.median(vel):.2g} / {np.median(veln):.2g}'
                   if all(v is not None for v in vel) else 'n/a')
        rows.append(
            f'| {motor} | {case} | {len(items)} | {fmt(med("t_1pct"))} / {fmt(worst("t_1pct"))}'
            f' | {fmt(worst("t_5pct"))} | ' + ' | '.join(fmt(err[tc], True) for tc in err)
            + f' | {fmt(worst("t_ready"))} | {fmt(worst("max_error_when_ready"), True)}'
            f' | {vel_txt} |')
    del label
    return rows


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='a smoke run (seconds)')
    parser.add_argument('--out', default='out/bench', help='output folder')
    args = parser.parse_args(argv)
    seeds = 2 if args.quick else 10
    duration = 0.5 if args.quick else 1.2
    cases: List[Case] = []
    motors = ['paper'] if args.quick else list(MOTORS)
    for motor in motors:
        cases.append(Case(motor, 0.0, 0, 0))
        cases.extend(Case(motor, 1e-3, 0, s) for s in range(seeds))
        cases.append(Case(motor, 0.0, 2000, 0))
    results = []
    for i, case in enumerate(cases):
        print(f'[bench] {i + 1}/{len(cases)} {case.motor} noise={case.noise:g} '
              f'counts={case.counts} seed={case.seed}', file=sys.stderr, flush=True)
        results.append(evaluate(case, duration))
    cost = cost_profile(5.0 if args.quick else 600.0)
    lines = [
        f'Estimator benchmark ({"quick" if args.quick else "full"}), open loop V = 5 + 2 sin(20 t)'
        f' V, 1 kHz, {duration:g} s per run; machine: {platform.machine()}, '
        f'{platform.python_implementation()} {platform.python_version()}, '
        f'numpy {np.__version__}.',
        '',
        '| motor | data | runs | t to 1 % (median / worst), s | t to 5 % (worst), s '
        '| err at 0.02 s | err at 0.1 s | err at 0.4 s | err at 1 s '
        '| ready at (worst), s | max err once ready | velocity RMS after ready, algebraic / '
        'fifth-order differences, rad/s |',
        '|---|---|---|---|---|---|---|---|---|---|---|---|',
    ]
    lines += summarize(results, 'estimator')
    lines += [
        '',
        'Errors are the larger of |A/A_true - 1| and |B/B_true - 1| (worst over the runs). '
        'Paper: A, B in 0.02 s noise-free, 0.4 s with 1e-3 rad noise.',
        '',
        f'Cost per sample: {cost["t_1s_us"]:.0f} us at t = 1 s, {cost["end_us"]:.0f} us at '
        f't = {cost["end_s"]:g} s (median; Python, one core).',
    ]
    table = '\n'.join(lines)
    print(table)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'bench.md').write_text(table + '\n')
    (out / 'bench.json').write_text(json.dumps({'results': results, 'cost': cost}, indent=1))
    print(f'[bench] wrote {out / "bench.md"} and {out / "bench.json"}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
