#!/usr/bin/env python3
"""The closed loop on random motors: whether it switches, settles and stays off the rails.

Usage::

    source scripts/_env.sh
    python scripts/motor_sweep.py                  # 60 motors, 3 s each, about 1 min
    python scripts/motor_sweep.py --motors 20 --seed 7 --jobs 2 --out out/motor_sweep

Each motor (A log-uniform in 10-200 rad/(V s^2), B uniform in 0.5-18 1/s, mu uniform in 0-40 %
of 10 A, so that the +-10 V amplifier can always move it) runs the paper's scenario (A0 = B0
= 1, a = 10, the Bezier reference from 0.2 to 1.2 rad in 1 s, motor at rest at 0) through the
pure cores three times: exact encoder, 1e-3 rad of Gaussian noise, and 2000 counts per
revolution (6.3e-5 rad at the output). B up to 18 keeps a > B/2, which the pole placement needs
(the controller refuses the gains otherwise). The motors and the noise seeds follow from
``--seed``: the same command prints the same table.

Prints a Markdown table (also ``summary.md`` and ``rows.json`` in ``--out``) with, per encoder:
how many runs switched, the switch time, A and B at the switch and at the end of the run, the
tracking error over the last 0.5 s against a tolerance (0.1 mrad exact or behind the
encoder, 1 mrad with noise), and runs that hit the rails after the switch. The loop itself,
``closed_loop``, is also the one ``tests/test_closed_loop_core.py`` runs.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
import math
from pathlib import Path
import statistics
import sys
from typing import Dict, List, Optional, Sequence, Tuple

from adaptive_pd import AdaptivePD
from algebraic_estimator import AlgebraicEstimator
from dc_motor_sim import DCMotor, Encoder, EncoderParameters, MotorParameters, PlantOptions
import numpy as np

H = 1e-3
#: (name, position noise rad, counts per revolution), and the tracking tolerance, rad.
ENCODERS: Tuple[Tuple[str, float, int, float], ...] = (
    ('exact', 0.0, 0, 1e-4), ('noise 1e-3 rad', 1e-3, 0, 1e-3), ('2000 counts', 0.0, 2000, 1e-4))


def closed_loop(duration: float, noise: float = 0.0, seed: int = 0,
                position_source: str = 'estimate',
                params: MotorParameters = MotorParameters(), a: float = 10.0,
                chatter_samples: int = 3,
                estimator_settings: Optional[Dict[str, object]] = None,
                counts_per_revolution: int = 0,
                options: PlantOptions = PlantOptions(),
                encoder_frozen_from: float = math.inf) -> Dict[str, object]:
    """Run motor, estimator and controller as the lock-step graph does, for ``duration`` s.

    The controller's voltage is held over the next sample period, and the estimator is told
    the voltage that was applied over the interval that ends at each sample (the command, as
    the amplifier reports it: with ``options.command_delay`` the motor feels it later).
    ``options`` makes the plant depart from the paper's model, ``encoder_frozen_from`` [s]
    freezes the encoder (a fault). Returns ``log`` (arrays ``t``, ``voltage``, ``error`` =
    reference - true position, ``switched``, ``velocity_error`` = estimated - true velocity,
    and what the estimator published: ``A``, ``B``, ``mu``, ``A_std``, ``B_std``, ``ready``,
    ``status``), ``at_switch`` ((t, estimate) at the first switch, or None), ``controller``
    and ``estimate`` (the last one).
    """
    motor = DCMotor(params, options=options)
    encoder = Encoder(EncoderParameters(noise_std=noise, seed=seed,
                                        counts_per_revolution=counts_per_revolution,
                                        frozen_from=encoder_frozen_from))
    estimator = AlgebraicEstimator(sample_time=H, **(estimator_settings or {}))
    controller = AdaptivePD(a=a, A0=1.0, B0=1.0, position_source=position_source,
                            chatter_samples=chatter_samples)
    applied = 0.0
    log: Dict[str, List[object]] = {
        key: [] for key in ('t', 'voltage', 'error', 'switched', 'velocity_error', 'A', 'B',
                            'mu', 'A_std', 'B_std', 'ready', 'status')}
    at_switch = None
    estimate = None
    for k in range(int(round(duration / H)) + 1):
        t = k * H
        measured = encoder.measure(motor.position, t)
        estimate = estimator.update(t, measured, applied)
        voltage = controller.update(t, measured, estimate)
        state = controller.state
        if state.switched and at_switch is None:
            at_switch = (t, estimate)
        if not (math.isfinite(voltage) and abs(voltage) <= params.voltage_limit):
            raise AssertionError(f'command {voltage!r} V at t = {t:.3f} s')
        log['t'].append(t)
        log['voltage'].append(voltage)
        log['error'].append(state.reference_position - motor.position)
        log['switched'].append(float(state.switched))
        log['velocity_error'].append(estimate.velocity - motor.velocity)
        for key in ('A', 'B', 'mu', 'A_std', 'B_std', 'ready', 'status'):
            log[key].append(getattr(estimate, key))
        applied = motor.step(voltage, H)
    arrays = {key: np.array(val) for key, val in log.items()}
    return {'log': arrays, 'at_switch': at_switch, 'controller': controller,
            'estimate': estimate}


def relative(value: float, truth: float) -> float:
    """|value / truth - 1|, or |value| for a truth of 0."""
    return abs(value / truth - 1.0) if truth != 0.0 else abs(value)


def motors(count: int, seed: int) -> List[Tuple[MotorParameters, List[int]]]:
    """Return random motors, each with one noise seed per encoder."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        A = float(np.exp(rng.uniform(math.log(10.0), math.log(200.0))))
        B = float(rng.uniform(0.5, 18.0))
        mu = float(rng.uniform(0.0, 0.4) * A * 10.0)
        out.append((MotorParameters(A=A, B=B, mu=mu),
                    [int(rng.integers(1000)) for _ in ENCODERS]))
    return out


def run_motor(job: Tuple[MotorParameters, List[int], float, Dict[str, object]]
              ) -> List[Dict[str, object]]:
    """Run one motor behind each encoder; return one row of figures per encoder."""
    params, seeds, duration, settings = job
    rows = []
    for (name, noise, counts, tolerance), seed in zip(ENCODERS, seeds):
        run = closed_loop(duration, noise=noise, seed=seed, params=params,
                          counts_per_revolution=counts, estimator_settings=settings)
        log = run['log']
        last = log['t'] > duration - 0.5
        row: Dict[str, object] = {
            'encoder': name, 'A': params.A, 'B': params.B, 'mu': params.mu, 'seed': seed,
            'tracking_rms': math.sqrt(float(np.mean(np.square(log['error'][last])))),
            'tolerance': tolerance, 't_switch': None}
        end = run['estimate']
        row['end_AB'] = max(relative(end.A, params.A), relative(end.B, params.B))
        row['end_mu'] = relative(end.mu, params.mu)
        if run['at_switch'] is not None:
            t_switch, at = run['at_switch']
            after = log['t'] > t_switch
            row.update(t_switch=t_switch,
                       switch_AB=max(relative(at.A, params.A), relative(at.B, params.B)),
                       switch_mu=relative(at.mu, params.mu),
                       railed=bool(np.any(np.abs(log['voltage'][after])
                                          >= params.voltage_limit)))
        rows.append(row)
    return rows


def _count(rows: Sequence[Dict[str, object]], test) -> int:
    return sum(1 for row in rows if test(row))


def summary(rows: Sequence[Dict[str, object]], count: int, seed: int,
            duration: float) -> List[str]:
    """Return the Markdown table of the sweep, then its worst runs."""
    lines = [f'Motor sweep: {count} random motors (--seed {seed}), {duration:g} s each, '
             'pure cores.', '',
             '| encoder | switched | switch time, median / max, s '
             '| A, B > 1 % off at the switch | A, B > 1 % off at the end '
             '| mu > 5 % off at the end (mu > 1) | tracking RMS, last 0.5 s, median / max '
             '| above tolerance | on a rail after the switch |',
             '|---|---|---|---|---|---|---|---|---|']
    for name, _, _, tolerance in ENCODERS:
        mine = [row for row in rows if row['encoder'] == name]
        switched = [row for row in mine if row['t_switch'] is not None]
        times = [float(row['t_switch']) for row in switched]
        tracking = [float(row['tracking_rms']) for row in mine]
        timing = (f'{statistics.median(times):.3f} / {max(times):.3f}' if times else '-')
        lines.append(
            f'| {name} | {len(switched)} of {len(mine)} | {timing} '
            f'| {_count(switched, lambda r: r["switch_AB"] > 0.01)} '
            f'| {_count(mine, lambda r: r["end_AB"] > 0.01)} '
            f'| {_count(mine, lambda r: r["end_mu"] > 0.05 and r["mu"] > 1.0)} '
            f'| {statistics.median(tracking):.2g} / {max(tracking):.2g} rad '
            f'| {_count(mine, lambda r: r["tracking_rms"] > tolerance)} '
            f'(tolerance {tolerance:g} rad) '
            f'| {_count(switched, lambda r: r["railed"])} |')
    worst = sorted((row for row in rows if row['t_switch'] is None
                    or row['tracking_rms'] > row['tolerance']),
                   key=lambda r: (r['encoder'], -float(r['tracking_rms'])))
    if worst:
        lines += ['', 'Runs that did not switch or did not settle within the tolerance:', '',
                  '| encoder | A | B | mu | mu/A, V | seed | switch, s | tracking RMS, rad |',
                  '|---|---|---|---|---|---|---|---|']
        for row in worst:
            t_switch = '-' if row['t_switch'] is None else f'{row["t_switch"]:.3f}'
            lines.append(f'| {row["encoder"]} | {row["A"]:.2f} | {row["B"]:.2f} '
                         f'| {row["mu"]:.2f} | {row["mu"] / row["A"]:.2f} | {row["seed"]} '
                         f'| {t_switch} | {row["tracking_rms"]:.2g} |')
    return lines


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--motors', type=int, default=60, help='how many motors (60)')
    parser.add_argument('--seed', type=int, default=1, help='seed of the motors (1)')
    parser.add_argument('--duration', type=float, default=3.0, help='s per run (3)')
    parser.add_argument('--jobs', type=int, default=2, help='processes (2)')
    parser.add_argument('--out', type=Path, default=Path('out/motor_sweep'))
    parser.add_argument('--windows-only', action='store_true',
                        help='the estimator without its output-error stage (output_error false)')
    args = parser.parse_args(argv)
    if args.motors < 1 or args.jobs < 1 or not args.duration > 0.5:
        parser.error('--motors and --jobs must be >= 1, --duration > 0.5 s')
    settings: Dict[str, object] = {'output_error': False} if args.windows_only else {}
    jobs = [(params, seeds, args.duration, settings)
            for params, seeds in motors(args.motors, args.seed)]
    rows: List[Dict[str, object]] = []
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for done, result in enumerate(pool.map(run_motor, jobs), start=1):
            rows.extend(result)
            print(f'motor_sweep: {done}/{len(jobs)} motors', file=sys.stderr, flush=True)
    lines = summary(rows, args.motors, args.seed, args.duration)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'summary.md').write_text('\n'.join(lines) + '\n')
    (args.out / 'rows.json').write_text(json.dumps(rows, indent=1) + '\n')
    print('\n'.join(lines))
    return 0


if __name__ == '__main__':
    sys.exit(main())
