#!/usr/bin/env python3
"""The paper's closed loop on plants off the paper's model: issue 13's target 1, measured.

Usage::

    source scripts/_env.sh
    python scripts/off_model_bench.py --jobs 2  # 162 runs, 2-3 min; docs/benchmarks/off_model.md
    python scripts/off_model_bench.py --quick   # the paper's motor, a = 10, five plants
    python scripts/off_model_bench.py --plants 'lag 0.2 ms' --encoders exact --gains 20 --no-write

Each run is ``closed_loop`` of scripts/motor_sweep.py (motor, estimator and controller pure
cores in lock step; A0 = B0 = 1, the Bezier reference from 0.2 to 1.2 rad in 1 s) for
``--duration`` s, on one plant of the family below, behind one encoder, with one closed-loop
bandwidth a:

- plants: the paper's model, then each departure alone: a first-order electrical lag tau_e of
  0.05, 0.2 and 0.5 ms; the command applied one sample late; breakaway friction 1.3 times
  Coulomb; Coulomb friction +25 % and -25 % forwards (the mean stays mu); a constant load
  offset of 0.2 V worth of drive (c = 0.2 A rad/s^2);
- encoders: exact, 1e-3 rad of Gaussian noise, 2000 counts per motor turn behind the gear of
  50 (6.3e-5 rad at the output);
- a = 10 and a = 20 1/s;
- motors: the paper's (Table 1) and ``--motors`` random ones drawn as the motor sweep draws
  them (``motors`` of scripts/motor_sweep.py, ``--seed``).

Checks per run (issue 13, target 1); a run passes when all hold:

- **ready**: the estimator says ready by 1.0 s;
- **A, B 5 %**: the published A and B within 5 % of the plant's at every ready sample and at
  the end;
- **signs**: no ready sample publishes B < 0 or mu < 0;
- **covered**: before the first ready sample, of the samples where the estimator publishes
  deviations (A_std and B_std below UNKNOWN_STD) and its status does not say that the model
  does not fit ('mismatch' or 'not fit' in it), at most 5 % have |A - A_true| > 3 A_std or
  |B - B_true| > 3 B_std. Calibrated Gaussian deviations leave 0.27 % of each beyond 3; the
  samples of one identification window are strongly correlated, so one unlucky window counts
  tens of samples, and 5 % of the 600 or so published samples is about one such window.
  The estimator publishes deviations from its second window on (docs/derivation.md,
  section 9): a run ready within its first window publishes none, and passes this check
  with nothing to check; the column *deviations before ready* counts the runs that publish
  some;
- **rails**: it switched, and no command after the switch reaches the amplifier's limit;
- **rest**: over the last 0.2 s the true position stays within 3 counts of the target
  (2000 counts), 3 noise deviations (3 mrad), or, for the exact encoder, the motor sweep's
  0.1 mrad. The reference stops at 1.0 s with an error of 0.056 rad at a = 10 (the law has
  no feedforward); the linear loop brings that within 3 counts by 1.66 s, so the window
  from 1.8 s leaves 0.14 s for the friction near rest (docs/derivation.md, section 11).

Besides the checks, each run reports the safety fault its controller latched, if any (the
safety limits are on, as by default; a fault commands 0 V from then on): the column
*faults* counts them per plant, and each run names its fault's check and time.

The table is the measurement of the estimator and the controller of the commit it runs on,
not a target this script tunes for: failing rows are expected until issue 13 is done.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
import datetime
import os
from pathlib import Path
import platform
import resource
import shlex
import subprocess
import sys
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from algebraic_estimator import UNKNOWN_STD
from dc_motor_sim import EncoderParameters, MotorParameters, PlantOptions
from motor_sweep import closed_loop, motors, relative
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / 'docs' / 'benchmarks' / 'off_model.md'

#: Issue 13, target 1.
READY_BY = 1.0  # s
AB_TOLERANCE = 0.05  # relative
COVER_DEVIATIONS = 3.0  # published standard deviations that must cover the actual error
COVER_FRACTION = 0.05  # of the published samples that may lie beyond them (docstring)
REST_COUNTS = 3.0  # encoder counts
REST_DEVIATIONS = 3.0  # noise standard deviations
#: Exact encoder: the motor sweep's tracking tolerance (scripts/motor_sweep.py), rad.
EXACT_REST_TOLERANCE = 1e-4
#: The last stretch of a run over which the motor must be at rest at the target, s.
REST_WINDOW = 0.2
#: Words of an estimator status that says the model does not fit the data.
MISFIT_WORDS = ('mismatch', 'not fit')
#: The load offset of the family as a voltage: c = OFFSET_VOLTS A, rad/s^2.
OFFSET_VOLTS = 0.2

PlantMaker = Callable[[MotorParameters], PlantOptions]
#: name -> the options of that plant for a motor.
PLANTS: Dict[str, PlantMaker] = {
    'paper model': lambda motor: PlantOptions(),
    'lag 0.05 ms': lambda motor: PlantOptions(electrical_lag=5e-5),
    'lag 0.2 ms': lambda motor: PlantOptions(electrical_lag=2e-4),
    'lag 0.5 ms': lambda motor: PlantOptions(electrical_lag=5e-4),
    'delay 1 sample': lambda motor: PlantOptions(command_delay=1),
    'breakaway 1.3': lambda motor: PlantOptions(breakaway_ratio=1.3),
    'asymmetry +25 %': lambda motor: PlantOptions(friction_asymmetry=0.25),
    'asymmetry -25 %': lambda motor: PlantOptions(friction_asymmetry=-0.25),
    f'offset {OFFSET_VOLTS:g} V': lambda motor: PlantOptions(offset=OFFSET_VOLTS * motor.A),
}
#: (name, position noise rad, counts per motor revolution).
ENCODERS: Tuple[Tuple[str, float, int], ...] = (
    ('exact', 0.0, 0), ('noise 1e-3 rad', 1e-3, 0), ('2000 counts', 0.0, 2000))
GAINS = (10.0, 20.0)
QUICK_PLANTS = ('paper model', 'lag 0.2 ms', 'delay 1 sample', 'breakaway 1.3',
                'asymmetry +25 %')
CHECKS = ('ready', 'A, B 5 %', 'signs', 'covered', 'rails', 'rest')

Job = Tuple[str, MotorParameters, str, str, float, int, float, Dict[str, object]]


def rest_tolerance(noise: float, counts: int) -> float:
    """Distance from the target within which the motor must come to rest [rad]."""
    if counts:
        return REST_COUNTS * EncoderParameters(counts_per_revolution=counts).resolution
    if noise:
        return REST_DEVIATIONS * noise
    return EXACT_REST_TOLERANCE


def says_misfit(status: str) -> bool:
    """Tell whether an estimator status says that the model does not fit the data."""
    lowered = status.lower()
    return any(word in lowered for word in MISFIT_WORDS)


def evaluate(job: Job) -> Dict[str, object]:
    """Run one plant, encoder and a; return its row of figures and checks."""
    motor_name, params, plant, encoder, a, seed, duration, settings = job
    _, noise, counts = next(e for e in ENCODERS if e[0] == encoder)
    run = closed_loop(duration, noise=noise, seed=seed, params=params, a=a,
                      counts_per_revolution=counts, options=PLANTS[plant](params),
                      estimator_settings=settings)
    log = run['log']
    t = log['t']
    ready = log['ready'].astype(bool)
    error_A = np.abs(log['A'] - params.A)
    error_B = np.abs(log['B'] - params.B)
    relative_AB = np.maximum(error_A / abs(params.A), error_B / params.B)
    row: Dict[str, object] = {
        'motor': motor_name, 'A': params.A, 'B': params.B, 'mu': params.mu, 'plant': plant,
        'encoder': encoder, 'a': a, 'seed': seed}
    first_ready = int(np.argmax(ready)) if ready.any() else len(t)
    row['t_ready'] = float(t[first_ready]) if first_ready < len(t) else None
    row['ready_AB'] = float(np.max(relative_AB[ready])) if ready.any() else None
    end = run['estimate']
    row['end_AB'] = max(relative(end.A, params.A), relative(end.B, params.B))
    row['negative'] = int(np.count_nonzero(ready & ((log['B'] < 0.0) | (log['mu'] < 0.0))))
    before = np.arange(len(t)) < first_ready
    published = before & (log['A_std'] < UNKNOWN_STD) & (log['B_std'] < UNKNOWN_STD)
    covered = ((error_A <= COVER_DEVIATIONS * log['A_std'])
               & (error_B <= COVER_DEVIATIONS * log['B_std']))
    misfit = np.array([says_misfit(str(status)) for status in log['status']], dtype=bool)
    row['published'] = int(np.count_nonzero(published))
    # The largest error in published deviations: how much of the 3 they use.
    row['worst'] = float(np.max(np.maximum(error_A[published] / log['A_std'][published],
                                           error_B[published] / log['B_std'][published]))
                         ) if row['published'] else None
    row['uncovered'] = int(np.count_nonzero(published & ~covered & ~misfit))
    row['t_switch'] = None if run['at_switch'] is None else float(run['at_switch'][0])
    row['railed'] = None
    if row['t_switch'] is not None:
        after = t > row['t_switch']
        row['railed'] = bool(np.any(np.abs(log['voltage'][after]) >= params.voltage_limit))
    last = t > t[-1] - REST_WINDOW
    row['rest_error'] = float(np.max(np.abs(log['error'][last])))
    row['rest_tolerance'] = rest_tolerance(noise, counts)
    fault = run['controller'].fault
    row['fault'] = None if fault is None else f'{fault.check} at {fault.t:.3f} s'
    row['checks'] = {
        'ready': row['t_ready'] is not None and row['t_ready'] <= READY_BY,
        'A, B 5 %': (row['ready_AB'] is not None and row['ready_AB'] <= AB_TOLERANCE
                     and row['end_AB'] <= AB_TOLERANCE),
        'signs': row['negative'] == 0,
        'covered': row['uncovered'] <= COVER_FRACTION * row['published'],
        'rails': row['t_switch'] is not None and not row['railed'],
        'rest': row['rest_error'] <= row['rest_tolerance'],
    }
    row['pass'] = all(row['checks'].values())
    return row


def _seconds(value: Optional[float]) -> str:
    return '-' if value is None else f'{value:.3f}'


def _percent(value: Optional[float]) -> str:
    return '-' if value is None else f'{100.0 * value:.3g} %'


def _mark(ok: bool) -> str:
    return 'yes' if ok else '**no**'


def summary(rows: Sequence[Dict[str, object]]) -> List[str]:
    """Markdown: how many runs of each plant pass each check, then every run."""
    lines = ['| plant | runs | ' + ' | '.join(CHECKS)
             + ' | deviations before ready | all | faults |',
             '|---|---|' + '---|' * (len(CHECKS) + 3)]
    plants = list(dict.fromkeys(str(row['plant']) for row in rows))
    for plant in plants + ['all plants']:
        mine = [row for row in rows if plant in (row['plant'], 'all plants')]
        counts = [sum(1 for row in mine if row['checks'][check]) for check in CHECKS]
        passed = sum(1 for row in mine if row['pass'])
        faults = sum(1 for row in mine if row['fault'] is not None)
        publishing = sum(1 for row in mine if row['published'])
        lines.append(f'| {plant} | {len(mine)} | ' + ' | '.join(str(n) for n in counts)
                     + f' | {publishing} | {passed} | {faults} |')
    lines += ['', 'Every run (A, B off: the larger relative error of the two; B/mu < 0: ready '
              'samples publishing either; uncovered: samples before ready whose published '
              'deviations do not cover the error within 3, of those that publish one, at '
              'most 5 % to pass, and the largest error there in published deviations; '
              'fault: the safety fault latched, if any):', '',
              '| motor | plant | encoder | a | ready, s | A, B off while ready (max) '
              '| A, B off at the end | B/mu < 0 | uncovered | switch, s | rails after it '
              '| rest error, rad (tolerance) | pass | fault |',
              '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for row in rows:
        checks = row['checks']
        railed = '-' if row['railed'] is None else ('**yes**' if row['railed'] else 'no')
        worst = '' if row['worst'] is None else f' (worst {row["worst"]:.2g})'
        lines.append(
            f'| {row["motor"]} | {row["plant"]} | {row["encoder"]} | {row["a"]:g} '
            f'| {_seconds(row["t_ready"])}{"" if checks["ready"] else " ✗"} '
            f'| {_percent(row["ready_AB"])} | {_percent(row["end_AB"])} '
            f'| {row["negative"]} | {row["uncovered"]} of {row["published"]}{worst}'
            f'{"" if checks["covered"] else " ✗"} '
            f'| {_seconds(row["t_switch"])} | {railed} '
            f'| {row["rest_error"]:.3g} ({row["rest_tolerance"]:.3g}) '
            f'| {_mark(bool(row["pass"]))} '
            f'| {"-" if row["fault"] is None else "**" + str(row["fault"]) + "**"} |')
    return lines


def machine() -> str:
    """One line naming the machine: CPU model, cores, Python, numpy."""
    model = platform.processor() or platform.machine()
    try:
        with open('/proc/cpuinfo') as cpuinfo:
            for line in cpuinfo:
                if line.startswith('model name'):
                    model = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    return (f'{model}, {os.cpu_count()} cores, Python {platform.python_version()}, '
            f'numpy {np.__version__}')


def commit() -> str:
    """Return the commit the script runs on (short hash, '+ changes' if dirty), or '?'."""
    try:
        head = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=ROOT, text=True,
                              capture_output=True, check=True).stdout.strip()
        dirty = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no'],
                               cwd=ROOT, text=True, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return '?'
    return head + (' + changes' if dirty.strip() else '')


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--motors', type=int, default=2,
                        help="random motors besides the paper's (2)")
    parser.add_argument('--seed', type=int, default=1, help='seed of the motors (1)')
    parser.add_argument('--duration', type=float, default=2.0, help='s per run (2)')
    parser.add_argument('--jobs', type=int, default=2, help='processes (2)')
    parser.add_argument('--quick', action='store_true',
                        help="the paper's motor, a = 10, five plants (about 30 s)")
    parser.add_argument('--plants', help='comma-separated plant names (all)')
    parser.add_argument('--encoders', help='comma-separated encoder names (all)')
    parser.add_argument('--gains', help='comma-separated values of a, 1/s (10,20)')
    parser.add_argument('--out', type=Path, default=DEFAULT_OUT,
                        help='Markdown file to write (docs/benchmarks/off_model.md)')
    parser.add_argument('--no-write', action='store_true', help='print only')
    parser.add_argument('--windows-only', action='store_true',
                        help='the estimator without its output-error stage (output_error false)')
    args = parser.parse_args(argv)
    plants = list(QUICK_PLANTS if args.quick else PLANTS)
    if args.plants:
        plants = [name.strip() for name in args.plants.split(',')]
    encoders = [name for name, _, _ in ENCODERS]
    if args.encoders:
        encoders = [name.strip() for name in args.encoders.split(',')]
    gains = [10.0] if args.quick else list(GAINS)
    if args.gains:
        gains = [float(value) for value in args.gains.split(',')]
    unknown = ([p for p in plants if p not in PLANTS]
               + [e for e in encoders if e not in {name for name, _, _ in ENCODERS}])
    if unknown:
        parser.error(f'unknown plants or encoders {unknown}; plants: {list(PLANTS)}, '
                     f'encoders: {[name for name, _, _ in ENCODERS]}')
    if args.motors < 0 or args.jobs < 1 or not args.duration > REST_WINDOW:
        parser.error(f'--motors must be >= 0, --jobs >= 1, --duration > {REST_WINDOW} s')
    chosen = [('paper', MotorParameters(), [0] * len(ENCODERS))]
    if not args.quick:
        chosen += [(f'random {i + 1}', params, seeds)
                   for i, (params, seeds) in enumerate(motors(args.motors, args.seed))]
    settings: Dict[str, object] = {'output_error': False} if args.windows_only else {}
    jobs: List[Job] = []
    for name, params, seeds in chosen:
        for plant in plants:
            for encoder in encoders:
                index = [e[0] for e in ENCODERS].index(encoder)
                for a in gains:
                    jobs.append((name, params, plant, encoder, a, seeds[index],
                                 args.duration, settings))
    started = time.monotonic()
    rows: List[Dict[str, object]] = []
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for done, row in enumerate(pool.map(evaluate, jobs), start=1):
            rows.append(row)
            if done % 10 == 0 or done == len(jobs):
                print(f'off_model_bench: {done}/{len(jobs)} runs', file=sys.stderr, flush=True)
    elapsed = time.monotonic() - started
    # The workers have exited with the pool: their CPU time is in the children's usage.
    cpu = resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime
    command = 'python scripts/off_model_bench.py' + ''.join(
        f' {shlex.quote(arg)}' for arg in (sys.argv[1:] if argv is None else argv))
    motor_lines = [f'- {name}: A = {params.A:.4g} rad/(s^2 V), B = {params.B:.4g} 1/s, '
                   f'mu = {params.mu:.4g} rad/s^2' for name, params, _ in chosen]
    header = [
        "# The closed loop off the paper's model (issue 13, target 1)", '',
        f'Command: `{command}`  ',
        f'Date: {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC  ',
        f'Commit: {commit()}  ',
        f'Machine: {machine()}  ',
        f'Run time: {elapsed:.0f} s with {args.jobs} process(es), {cpu:.0f} s of CPU in them '
        f'(the machine is shared: the wall time grows with its load); {len(jobs)} runs of '
        f'{args.duration:g} s.', '',
        'What each check means, the plants and the encoders: the docstring of '
        '`scripts/off_model_bench.py`. The runs are the pure cores of this commit in lock '
        'step (`closed_loop` of `scripts/motor_sweep.py`); the table measures them, it is '
        'not a target the script was tuned for.', '',
        'Motors:', '', *motor_lines, '']
    lines = header + summary(rows)
    print('\n'.join(lines))
    if not args.no_write:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text('\n'.join(lines) + '\n')
        print(f'off_model_bench: wrote {args.out}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
