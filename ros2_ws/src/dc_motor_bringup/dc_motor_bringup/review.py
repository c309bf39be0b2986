"""Review of a closed-loop bag: the paper's figures, metrics.json and summary.md.

``python -m dc_motor_bringup.review BAG --out DIR`` (console script ``review``) reads a rosbag2
bag (``rosbags`` AnyReader, MCAP or sqlite3) of the graph and writes into DIR:

- PNG figures (matplotlib, Agg) of what figures 3-10 of Mamani, Becedas and Feliu-Batlle
  show: the estimates of A, B and mu against the truth, the estimated velocity and
  acceleration against the true ones, the tracking of the reference, the tracking error and
  the voltage; and the comparison of the algebraic state estimates with the fifth-order
  numerical derivatives (the paper's comparison), computed here by running the pure
  ``StampedEstimator`` offline on the bag's encoder and applied_voltage samples with
  ``state_method='numerical'``;
- ``metrics.json``: switch time, final A, B, mu and their errors against
  ``ground_truth/parameters``, velocity RMS error after the switch, tracking RMS error over
  the last 0.5 s, fraction of saturated commands after the switch, message counts;
- ``summary.md``: those metrics next to the paper's values.

A bag without ground truth (a real motor: encoder and applied_voltage only) is identified
offline with the algebraic estimator; the truth columns are then absent and the metrics say
so. ``dc_motor_bringup.bag_reader`` reads the bag, ``dc_motor_bringup.review_metrics``
computes the metrics (and defines the true acceleration) and
``dc_motor_bringup.review_figures`` draws the figures.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
from typing import Any, Dict, Optional, Sequence

from dc_motor_bringup.bag_reader import load_recording
from dc_motor_bringup.review_figures import write_figures
from dc_motor_bringup.review_metrics import metrics, offline_estimates
import numpy as np

__all__ = ['PAPER', 'main', 'review', 'summary_markdown']

#: The paper's values (section 4 and Table 1): switch time noise-free / noisy [s], A
#: [rad/(s^2 V)], B [1/s], mu [rad/s^2].
PAPER = {'t_switch_noise_free': 0.02, 't_switch_noisy': 0.4, 'A': 61.13, 'B': 15.15,
         'mu': 34.74}


def _format(value: Any, digits: int = 4) -> str:
    if value is None:
        return '-'
    if isinstance(value, float):
        return f'{value:.{digits}g}'
    return str(value)


def summary_markdown(result: Dict[str, Any], figures: Sequence[str]) -> str:
    """summary.md: the metrics next to the paper's values."""
    truth = result['ground_truth']
    header = '| quantity | this run |' + (' truth |' if truth else '') + (
        ' paper, noise-free | paper, noisy (1e-3 rad) |')
    rule = '|---|---|' + ('---|' if truth else '') + '---|---|'
    rows = [header, rule]

    def row(label: str, value: Any, true_value: Any, paper_free: Any, paper_noisy: Any
            ) -> None:
        cells = [label, _format(value)]
        if truth:
            cells.append(_format(true_value))
        cells += [_format(paper_free), _format(paper_noisy)]
        rows.append('| ' + ' | '.join(cells) + ' |')

    row('switch time t_switch [s]', result['t_switch'], None, PAPER['t_switch_noise_free'],
        PAPER['t_switch_noisy'])
    row('A [rad/(s^2 V)]', result['A'], result['A_true'], PAPER['A'], PAPER['A'])
    row('B [1/s]', result['B'], result['B_true'], PAPER['B'], PAPER['B'])
    row('mu [rad/s^2]', result['mu'], result['mu_true'], PAPER['mu'], PAPER['mu'])
    if truth:
        for name in ('A', 'B', 'mu'):
            row(f'{name} relative error', result[f'{name}_rel_error'], None, None, None)
        row('velocity RMS error after the switch [rad/s]', result['velocity_rms_error'],
            None, None, None)
        row('  same, numerical derivatives (offline) [rad/s]',
            result['velocity_rms_error_numerical'], None, None, None)
    row('tracking RMS error, last 0.5 s [rad]', result['tracking_rms_error'], None, None,
        None)
    row('saturated commands after the switch', result['saturated_fraction_after_switch'],
        None, None, None)
    lines = [f'# Review: {result.get("scenario") or "recording"}', '',
             f'Estimates from {result["estimate_source"]}; {result["samples"]} samples to '
             f't = {result["duration"]:g} s. The paper\'s A, B, mu are Table 1 (its motor); '
             'its switch times are those of section 4.', '', *rows, '']
    for note in result['notes']:
        lines.append(f'- {note}')
    if result['notes']:
        lines.append('')
    lines.append('Messages per topic: ' + ', '.join(
        f'`{topic}` {count}' for topic, count in result['message_counts'].items()))
    lines += ['', 'Figures: ' + ', '.join(f'[{name}]({name})' for name in figures), '']
    return '\n'.join(lines)


def review(bag: Path, out: Path, namespace: Optional[str] = None, figures: bool = True
           ) -> Dict[str, Any]:
    """Read ``bag``, write the figures, metrics.json and summary.md into ``out``.

    Returns
    -------
    dict
        The metrics (as in metrics.json), with ``figures`` listing the files written.
    """
    recording = load_recording(bag, namespace)
    out.mkdir(parents=True, exist_ok=True)
    numerical = offline_estimates(recording, 'numerical')
    if len(recording.estimate):
        estimate, source = recording.estimate, 'the estimator node (/estimator/estimate)'
        offline = offline_estimates(recording, 'algebraic')
    else:
        estimate = offline = offline_estimates(recording, 'algebraic')
        source = 'the AlgebraicEstimator run offline on encoder and applied_voltage'
    result = metrics(recording, estimate, source, numerical)
    if offline is not estimate and len(offline):
        # Lock-step runs are deterministic: the node and the pure core agree exactly.
        differences = [np.max(np.abs(offline.values[name] - estimate.at(offline.t, name)))
                       for name in ('A', 'B', 'velocity') if name in estimate.values]
        result['offline_algebraic_max_difference'] = (
            float(max(differences)) if differences else None)
    written = write_figures(recording, estimate, numerical, result, out) if figures else []
    result['figures'] = written
    (out / 'metrics.json').write_text(json.dumps(result, indent=1) + '\n')
    (out / 'summary.md').write_text(summary_markdown(result, written))
    return result


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Command line of review; returns the exit code (1 if the bag cannot be read)."""
    parser = argparse.ArgumentParser(
        prog='review', description='Figures, metrics.json and summary.md from a bag of the '
        'closed loop (or an open-loop recording without ground truth).')
    parser.add_argument('bag', type=Path, help='rosbag2 directory')
    parser.add_argument('--out', type=Path, default=None,
                        help='output directory (default: next to the bag)')
    parser.add_argument('--namespace', default=None, help='namespace of the graph')
    parser.add_argument('--no-figures', action='store_true', help='metrics only')
    options = parser.parse_args(argv)
    out = options.out if options.out is not None else options.bag.parent
    try:
        result = review(options.bag, out, options.namespace, not options.no_figures)
    except (FileNotFoundError, ValueError) as error:
        print(f'review: {error}', file=sys.stderr)
        return 1
    print(summary_markdown(result, result['figures']))
    return 0


if __name__ == '__main__':
    sys.exit(main())
