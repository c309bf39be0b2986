"""Benchmark: the estimator on the real EMPS drive, beside the published parameters.

``./scripts/bench --sections emps`` (or ``python scripts/emps_bench.py [--out DIR]
[--quick]``) runs the offline identification (``dc_motor_bringup.identify``, the estimator
node's core with ``algebraic_estimator/config/emps.yaml``) on both EMPS recordings, and
prints:

1. A, B, mu and c against the values published by the benchmark's authors (IDIM-LS, the
   symmetric model), with the relative errors and the issue's targets (A and B within 5 %, mu
   within 10 %);
2. the direction estimates (A, B and the Coulomb level per direction) against the authors'
   asymmetric model;
3. the fit of the re-simulated position (short horizons from the measured state);
4. the sensitivity to the window length (``max_window`` 0.5, 1 and 2 s): the figure that
   decides the result on this data (docs/derivation.md, section 9).

The data are looked for in ``$EMPS_DATA_DIR``, then in the repository's ``data/emps``.
``--quick`` runs the first 6 s of DATA_EMPS only, at one window length.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import json
import os
from pathlib import Path
import sys
import time
from typing import Any, Dict, List, Optional, Tuple

ROOT = Path(__file__).resolve().parents[1]
#: Where the recordings are looked for: $EMPS_DATA_DIR, then the repository's data/emps.
DATA_CANDIDATES = tuple(Path(p) for p in (
    os.environ.get('EMPS_DATA_DIR', ''), ROOT / 'data' / 'emps') if str(p))
DEFAULT_DATA = next((p for p in DATA_CANDIDATES if (p / 'DATA_EMPS.mat').exists()),
                    DATA_CANDIDATES[0])
CONFIG = ROOT / 'ros2_ws' / 'src' / 'algebraic_estimator' / 'config' / 'emps.yaml'
FILES = ('DATA_EMPS', 'DATA_EMPS_PULSES')
GTAU = 35.150652  # N/V, the drive gain (the data's gtau)
#: The authors' IDIM-LS estimates (their README): M, Fv, Fc, OF, and the asymmetric model.
PUBLISHED = {'M': 95.1089, 'Fv': 203.5034, 'Fc': 20.3935, 'OF': -3.1648}
PUBLISHED_ASYMMETRIC = {'M': 95.1540, 'Fv+': 166.7061, 'Fc+': 20.1440, 'Fv-': 240.4236,
                        'Fc-': 20.6277}
TARGETS = {'A': 0.05, 'B': 0.05, 'mu': 0.10}
WINDOWS = (0.5, 1.0, 2.0)
QUICK_DURATION = 6.0  # s of DATA_EMPS in --quick


def published() -> Dict[str, float]:
    """Return the published parameters in the estimator's form (per unit mass)."""
    mass = PUBLISHED['M']
    return {'A': GTAU / mass, 'B': PUBLISHED['Fv'] / mass, 'mu': PUBLISHED['Fc'] / mass,
            'c': PUBLISHED['OF'] / mass}


def published_asymmetric() -> Dict[str, float]:
    """Return the authors' asymmetric model in the form of ``direction_estimates()``."""
    mass = PUBLISHED_ASYMMETRIC['M']
    return {'A': GTAU / mass, 'B_pos': PUBLISHED_ASYMMETRIC['Fv+'] / mass,
            'B_neg': PUBLISHED_ASYMMETRIC['Fv-'] / mass,
            'mu_pos': PUBLISHED_ASYMMETRIC['Fc+'] / mass,
            'mu_neg': PUBLISHED_ASYMMETRIC['Fc-'] / mass}


def load_recording(path: Path, duration: Optional[float] = None) -> Any:
    """Load an EMPS recording (its first ``duration`` seconds if given) as a Record."""
    from dc_motor_bringup.recording import load

    record = load(path, time='t', position='qm', voltage='vir')
    return record if duration is None else record.piece(None, duration)


def identify_file(record: Any, out: Path, max_window: Optional[float]) -> Dict[str, Any]:
    """Run the offline identification of one recording; return identification.json."""
    from dc_motor_bringup.identify import estimator_settings, identify

    settings, _, _ = estimator_settings([CONFIG], record.sample_time)
    if max_window is not None:
        settings = replace(settings, max_window=max_window)
    return identify(record, settings, out, figures=max_window is None, position_unit='m')


def _rel(value: float, truth: float) -> float:
    return value / truth - 1.0


def _pct(value: float) -> str:
    return f'{100.0 * value:+.1f} %'


def run(data_dir: Path, out: Path, quick: bool) -> Tuple[List[str], Dict[str, Any]]:
    """Run the benchmark; return the Markdown lines and the raw figures."""
    files = FILES[:1] if quick else FILES
    missing = [name for name in files if not (data_dir / f'{name}.mat').exists()]
    if missing:
        note = f'EMPS data not found in {data_dir} ({", ".join(missing)}): skipped.'
        return [note], {'skipped': note}
    truth, asym = published(), published_asymmetric()
    raw: Dict[str, Any] = {'published': truth, 'published_asymmetric': asym, 'files': {}}
    main: List[str] = [
        '| recording | | A [m/(s^2 V)] | B [1/s] | mu [m/s^2] | c [m/s^2] | first ready [s] |',
        '|---|---|---|---|---|---|---|',
        f'| published (IDIM-LS) | | {truth["A"]:.4f} | {truth["B"]:.4f} | {truth["mu"]:.4f} | '
        f'{truth["c"]:.4f} | |']
    directions: List[str] = [
        '| recording | A | B_pos | B_neg | mu_pos | mu_neg |', '|---|---|---|---|---|---|',
        f'| published (asymmetric) | {asym["A"]:.4f} | {asym["B_pos"]:.4f} | '
        f'{asym["B_neg"]:.4f} | {asym["mu_pos"]:.4f} | {asym["mu_neg"]:.4f} |']
    fits: List[str] = ['| recording | horizon [s] | RMS error [mm] | fit % | '
                       'fit % vs constant velocity |', '|---|---|---|---|---|']
    windows: List[str] = ['| recording | max_window [s] | A | B | mu | c |',
                          '|---|---|---|---|---|---|']
    duration = QUICK_DURATION if quick else None
    for name in files:
        path = data_dir / f'{name}.mat'
        print(f'emps: {name} (emps.yaml)', file=sys.stderr, flush=True)
        record = load_recording(path, duration)
        result = identify_file(record, out / name, None)
        final = result['final']
        errors = {key: _rel(final[key], truth[key]) for key in ('A', 'B', 'mu', 'c')}
        met = all(abs(errors[key]) <= limit for key, limit in TARGETS.items())
        raw['files'][name] = {'final': final, 'errors': errors, 'targets_met': met,
                              'first_ready_time': result['first_ready_time'],
                              'direction_estimates': result['direction_estimates'],
                              'resimulation': result['resimulation']['horizons'],
                              'second_half': result['second_half']}
        ready = result['first_ready_time']
        main.append(
            f'| {name} | ours | {final["A"]:.4f} | {final["B"]:.4f} | {final["mu"]:.4f} | '
            f'{final["c"]:.4f} | {ready:.2f} |' if ready is not None else
            f'| {name} | ours | {final["A"]:.4f} | {final["B"]:.4f} | {final["mu"]:.4f} | '
            f'{final["c"]:.4f} | never |')
        main.append(
            f'| | error | {_pct(errors["A"])} | {_pct(errors["B"])} | {_pct(errors["mu"])} | '
            f'{_pct(errors["c"])} | targets (5 / 5 / 10 %): {"met" if met else "MISSED"} |')
        d = result['direction_estimates']
        if d:
            directions.append(
                f'| {name} | {d["A"]:.4f} ({_pct(_rel(d["A"], asym["A"]))}) | '
                f'{d["B_pos"]:.4f} ({_pct(_rel(d["B_pos"], asym["B_pos"]))}) | '
                f'{d["B_neg"]:.4f} ({_pct(_rel(d["B_neg"], asym["B_neg"]))}) | '
                f'{d["mu_pos"]:.4f} ({_pct(_rel(d["mu_pos"], asym["mu_pos"]))}) | '
                f'{d["mu_neg"]:.4f} ({_pct(_rel(d["mu_neg"], asym["mu_neg"]))}) |')
        for horizon, fit in result['resimulation']['horizons'].items():
            if 'rms_error' in fit:
                fits.append(f'| {name} | {horizon} | {1e3 * fit["rms_error"]:.3f} | '
                            f'{fit["fit_percent"]:.2f} | '
                            f'{fit["fit_percent_vs_constant_velocity"]:.1f} |')
        for window in (() if quick else WINDOWS):
            print(f'emps: {name} max_window {window:g} s', file=sys.stderr, flush=True)
            sens = identify_file(record, out / f'{name}-window-{window:g}', window)['final']
            raw['files'][name].setdefault('max_window', {})[f'{window:g}'] = sens
            windows.append(
                f'| {name} | {window:g} | {_pct(_rel(sens["A"], truth["A"]))} | '
                f'{_pct(_rel(sens["B"], truth["B"]))} | {_pct(_rel(sens["mu"], truth["mu"]))} '
                f'| {_pct(_rel(sens["c"], truth["c"]))} |')
    lines = ['Symmetric model, against the published IDIM-LS values '
             '(`./scripts/identify ... --params-file config/emps.yaml`):', '', *main, '',
             "Direction-dependent friction (`direction_estimates()`), against the authors' "
             'asymmetric model (relative errors in brackets):', '', *directions, '',
             'Re-simulated position, segments of each horizon started from the measured '
             'state:', '', *fits]
    if not quick:
        lines += ['', 'Sensitivity to the window length (errors against the published '
                  'values):', '', *windows]
    return lines, raw


def main(argv: Optional[List[str]] = None) -> int:
    """Command line; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', type=Path, default=Path('out/bench/emps'))
    parser.add_argument('--data', type=Path, default=DEFAULT_DATA,
                        help='folder of DATA_EMPS.mat and DATA_EMPS_PULSES.mat '
                        '(default: $EMPS_DATA_DIR, else data/emps of the repository)')
    parser.add_argument('--quick', action='store_true')
    options = parser.parse_args(argv)
    start = time.monotonic()
    lines, raw = run(options.data, options.out, options.quick)
    options.out.mkdir(parents=True, exist_ok=True)
    (options.out / 'emps.json').write_text(json.dumps(raw, indent=1, default=float) + '\n')
    print('\n'.join(lines))
    print(f'\n({time.monotonic() - start:.0f} s; raw figures in {options.out / "emps.json"})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
