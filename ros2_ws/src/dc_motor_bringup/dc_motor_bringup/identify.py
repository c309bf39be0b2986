"""Offline identification from a recording: the estimator node's core, run on every sample.

``./scripts/identify RECORDING --out DIR`` (``python -m dc_motor_bringup.identify``) reads a
recording with ``dc_motor_bringup.recording`` (a MAT or CSV file whose variables are named with
``--time``, ``--position``, ``--voltage``, or a bag of our ``encoder`` and ``applied_voltage``
topics), runs the streaming ``AlgebraicEstimator`` over it exactly as the estimator node does
(same settings, same (t, position, voltage) per sample: t = stamp / 1e9, the voltage held over
the interval that ends at t; ``dc_motor_bringup.record`` says what that means for a file), and
writes into DIR:

- ``identification.json``: the final A, B, mu and c (and the whole final estimate), their
  spread over the second half of the run (median, 5th and 95th percentiles, standard
  deviation, mean), when the estimator was first ready and for what fraction of the run, its
  counters, ``direction_estimates()`` when the estimator has it, the sample count and step,
  the settings used, and the fit of the identified model per re-simulation horizon;
- ``estimates.png``: A, B, mu and c over time (ready shaded);
- ``resimulation.png``: the measured position against the position re-simulated from the
  identified model driven by the recorded voltage, with its error.

The model is theta'' + B theta' + mu sign(theta') + c = A V in the recording's units (m for
EMPS). A real drive runs in closed loop and the open-loop model drifts, so the model is
re-simulated over short segments (``--horizons``, default 0.1, 0.5 and 2 s), each started
from the measured position and, as velocity, the slope of the least-squares cubic through the
measured positions ``SLOPE_HALF_WIDTH`` samples either side (``measured_velocity``). The
integration is motor_sim's exact zero-order-hold model with stiction
(``dc_motor_sim.motor.DCMotor``), with the offset c
entered as a shift of the voltage by -c / A (exact: A (V - c/A) = A V - c, stiction included),
no amplifier saturation (the recorded voltage is what was applied). Per horizon:

- ``rms_error``, ``max_abs_error``: of measured - simulated over the samples after each
  segment's start, in the position unit;
- ``nrmse``: rms_error / the standard deviation of the measured position over the record;
  ``fit_percent`` = 100 (1 - nrmse) (MATLAB ``compare``'s fit, pooled over the segments);
- ``fit_percent_vs_constant_velocity``: 100 (1 - ||error|| / ||error of the constant-velocity
  extrapolation from the same initial state||): above 0, the model predicts better than
  kinematics alone.

Estimator settings come from ``--params-file`` (the node's YAML format, ``estimator:
ros__parameters: {...}``, any key that matches ``--node-name``, merged as rcl does, with
``dc_motor_common.parameter_files.node_parameters``), mapped onto ``EstimatorSettings`` through the
node's own parameter table (``algebraic_estimator.settings.CORE_PARAMETERS``: names,
defaults, types and ranges) as the node would declare them; the node's own parameters
(``pairing_horizon``, ...) are accepted and unused. Without a ``sample_time`` (or with 0, the
node's default: from the stamps) the record's step is used, inferred from its time column;
with one, it must agree with the record's step within ``--tolerance``.

Exit codes: 0 done, 1 the output cannot be written, 2 bad arguments, an unusable recording or
invalid settings.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, is_dataclass
import json
import math
from pathlib import Path
import sys
import time
from typing import Any, Dict, IO, List, Optional, Sequence, Tuple

from dc_motor_bringup.record import Record
from dc_motor_bringup.recording import add_source_arguments, load_from_options
import numpy as np
from numpy.typing import NDArray

__all__ = ['DEFAULT_HORIZONS', 'EstimatorRun', 'SLOPE_HALF_WIDTH', 'measured_velocity',
           'estimator_settings', 'fit_metrics', 'identify', 'main', 'resimulate',
           'run_estimator', 'spread', 'table']

FloatArray = NDArray[np.float64]

#: Re-simulation horizons [s].
DEFAULT_HORIZONS = (0.1, 0.5, 2.0)
#: Half-width [samples] of the least-squares cubic whose slope is each segment's initial
#: velocity: 10 samples at 1 kHz is a 21 ms window, long enough to average the encoder's
#: quantization (50 nm on EMPS: about 2e-6 m/s of velocity error), short against the motion.
SLOPE_HALF_WIDTH = 10
#: The horizon drawn in resimulation.png: the one nearest to this [s].
_FIGURE_HORIZON = 0.5
#: Quantities reported with their spread.
_PARAMETERS = ('A', 'B', 'mu', 'c')
_PROGRESS_PERIOD = 1.0  # s, wall


# Settings -------------------------------------------------------------------------------


def _ros_type(value: Any) -> str:
    """Name of the ROS parameter type of a Python value, as rclpy infers it."""
    from rclpy.parameter import Parameter

    return str(Parameter.Type.from_parameter_value(value).name)


def estimator_settings(params_files: Sequence[Path], sample_time_s: float,
                       node_fqn: str = '/estimator', tolerance: float = 1e-3
                       ) -> Tuple[Any, Dict[str, Any], List[str]]:
    """Build the EstimatorSettings the estimator node would run with these params files.

    Parameters
    ----------
    params_files : sequence of Path
        ROS 2 parameter files, as ``--params-file`` of the node (in order).
    sample_time_s : float
        The record's step [s]: the sample_time when the files give none.
    node_fqn : str
        Fully qualified name of the node the files are matched against.
    tolerance : float
        Largest relative difference between a given sample_time and the record's step.

    Returns
    -------
    tuple
        (EstimatorSettings, the parameters the files give the node, the ones that are not
        estimator settings and were not used).

    Raises
    ------
    ValueError
        For a value of the wrong ROS type (a double written without a decimal point), out of
        the node's descriptor range, refused by EstimatorSettings (naming the parameter), or
        a sample_time that is not the record's step.
    """
    from algebraic_estimator import EstimatorSettings
    from algebraic_estimator.settings import CORE_PARAMETERS
    from dc_motor_common.parameter_files import node_parameters

    given = node_parameters(list(params_files), node_fqn) if params_files else {}
    values: Dict[str, Any] = {}
    used = set()
    for item in CORE_PARAMETERS:
        name, default = item.name, item.default
        if name not in given:
            values[name] = default
            continue
        value = given[name]
        used.add(name)
        if _ros_type(value) != _ros_type(default):
            raise ValueError(
                f'{name} = {value!r}: the estimator node declares it as '
                f'{_ros_type(default)}, got {_ros_type(value)} (a double needs a decimal '
                'point)')
        bounds = item.bounds
        if bounds is not None and not bounds[0] <= value <= bounds[1]:
            raise ValueError(f"{name} = {value!r} is out of the node's range "
                             f'[{bounds[0]}, {bounds[1]}]')
        values[name] = value
    if 'sample_time' in used and values['sample_time'] != 0.0:
        given_step = float(values['sample_time'])
        if abs(given_step - sample_time_s) > tolerance * sample_time_s:
            raise ValueError(f'sample_time = {given_step!r} s in the parameters, but the '
                             f"recording's step is {sample_time_s!r} s: set sample_time to "
                             f'{sample_time_s!r} s, or to 0 (or leave it out) to take the '
                             "record's step")
    else:
        values['sample_time'] = sample_time_s
    unused = sorted(set(given) - used)
    return EstimatorSettings(**values), given, unused


# The run --------------------------------------------------------------------------------


@dataclass
class EstimatorRun:
    """The estimates of one run over a record, one row per accepted sample.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times [s].
    values : dict of numpy.ndarray
        ``A``, ``B``, ``mu``, ``c``, ``velocity``, ``acceleration``, ``A_std``, ``B_std``,
        ``noise_std`` and ``ready`` (1/0) at those times.
    final : Any
        The last Estimate.
    estimator : Any
        The AlgebraicEstimator after the run (its counters, direction_estimates()).
    """

    t: FloatArray
    values: Dict[str, FloatArray]
    final: Any
    estimator: Any


def run_estimator(record: Record, settings: Any,
                  progress: Optional[IO[str]] = None) -> EstimatorRun:
    """Feed every sample of ``record`` to a fresh AlgebraicEstimator (as the node does).

    Parameters
    ----------
    record : Record
        The samples: ``update(t_k, position_k, voltage_k)`` with t_k = stamp / 1e9 s and
        the voltage held over the interval that ends at t_k.
    settings : EstimatorSettings
        Its settings.
    progress : file, optional
        Progress lines about once a second.
    """
    from algebraic_estimator import AlgebraicEstimator

    estimator = AlgebraicEstimator(settings)
    names = ('A', 'B', 'mu', 'c', 'velocity', 'acceleration', 'A_std', 'B_std', 'noise_std')
    rows: Dict[str, List[float]] = {name: [] for name in names + ('ready',)}
    times: List[float] = []
    final = None
    started = last_report = time.monotonic()
    for k, (t, position, voltage) in enumerate(record.samples()):
        estimate = estimator.update(t, position, voltage)
        if not estimate.accepted:
            continue
        final = estimate
        times.append(t)
        for name in names:
            rows[name].append(float(getattr(estimate, name, 0.0)))
        rows['ready'].append(1.0 if estimate.ready else 0.0)
        if progress is not None and time.monotonic() - last_report >= _PROGRESS_PERIOD:
            last_report = time.monotonic()
            print(f'identify: {k + 1}/{len(record)} samples, t = {t:.3f} s, '
                  f'{estimate.status}', file=progress, flush=True)
    if progress is not None:
        print(f'identify: {len(record)} samples in {time.monotonic() - started:.1f} s',
              file=progress, flush=True)
    return EstimatorRun(np.array(times), {name: np.array(column)
                                          for name, column in rows.items()}, final, estimator)


def spread(values: FloatArray) -> Dict[str, Optional[float]]:
    """Median, 5th and 95th percentiles, standard deviation and mean of finite ``values``."""
    finite = values[np.isfinite(values)]
    if not len(finite):
        return dict.fromkeys(('median', 'p5', 'p95', 'std', 'mean'))
    return {'median': float(np.median(finite)), 'p5': float(np.percentile(finite, 5)),
            'p95': float(np.percentile(finite, 95)), 'std': float(np.std(finite)),
            'mean': float(np.mean(finite))}


# Re-simulation --------------------------------------------------------------------------


def measured_velocity(position: FloatArray, k: int, sample_time: float,
                      half_width: int = SLOPE_HALF_WIDTH) -> float:
    """Velocity at sample k [unit/s] from the measured positions around it.

    The derivative at t_k of the least-squares cubic through position[k - w .. k + w]
    (clipped at the ends of the record). Centered, the cubic's slope is exact up to the
    fifth derivative of the motion; at an end of the record, one-sided, up to the fourth (a
    straight-line slope there would carry the whole acceleration: at the start of a record
    from rest, A V w h / 2).
    """
    lo, hi = max(0, k - half_width), min(len(position) - 1, k + half_width)
    offsets = (np.arange(lo, hi + 1, dtype=float) - k) * sample_time
    window = position[lo:hi + 1] - position[k]
    degree = min(3, len(window) - 1)
    coefficients = np.polynomial.polynomial.polyfit(offsets, window, degree)
    return float(coefficients[1])


Resimulation = Tuple[FloatArray, FloatArray, NDArray[np.bool_]]


def resimulate(record: Record, A: float, B: float, mu: float, c: float, horizon_s: float,
               half_width: int = SLOPE_HALF_WIDTH) -> Optional[Resimulation]:
    """Re-simulate the model over segments of ``horizon_s``, each from the measured state.

    Parameters
    ----------
    record : Record
        Measured positions and the voltages over the intervals ending at each sample.
    A, B, mu, c : float
        The model theta'' + B theta' + mu sign(theta') + c = A V (recording units).
    horizon_s : float
        Segment length [s], at least one sample.
    half_width : int
        Samples either side of the segment start for its initial velocity.

    Returns
    -------
    tuple or None
        (simulated position, constant-velocity extrapolation, mask of segment starts), or
        None if the model is not one the simulator accepts (A <= 0, B < 0 or mu < 0).

    Notes
    -----
    Segment j starts at sample s_j = j N (N = round(horizon / h)) with the measured position
    and ``measured_velocity``; sample k > s_j is reached by holding voltage[k] - c / A over
    (t_{k-1}, t_k] in ``DCMotor.step`` (exact ZOH with stiction; A (V - c/A) = A V - c).
    """
    from dc_motor_sim import DCMotor, MotorParameters

    if not (A > 0.0 and B >= 0.0 and mu >= 0.0 and all(
            math.isfinite(value) for value in (A, B, mu, c))):
        return None
    h = record.sample_time
    shift = c / A
    voltages = record.voltage - shift
    limit = 2.0 * float(np.max(np.abs(voltages))) + 1.0  # no saturation
    motor = DCMotor(MotorParameters(A=A, B=B, mu=mu, voltage_limit=limit))
    position = record.position
    n = len(position)
    steps = max(1, int(round(horizon_s / h)))
    simulated = np.empty(n)
    kinematic = np.empty(n)
    starts = np.zeros(n, dtype=bool)
    voltage_list = voltages.tolist()
    for start in range(0, n, steps):
        starts[start] = True
        velocity = measured_velocity(position, start, h, half_width)
        motor.reset(float(position[start]), velocity)
        simulated[start] = position[start]
        kinematic[start] = position[start]
        for k in range(start + 1, min(start + steps, n)):
            motor.step(voltage_list[k], h)
            simulated[k] = motor.position
            kinematic[k] = position[start] + velocity * (k - start) * h
    return simulated, kinematic, starts


def fit_metrics(record: Record, simulated: FloatArray, kinematic: FloatArray,
                starts: NDArray[np.bool_]) -> Dict[str, Any]:
    """Errors of a segment-wise re-simulation (module docstring), starts excluded."""
    mask = ~starts
    error = (record.position - simulated)[mask]
    if not len(error):
        return {'samples': 0}
    rms = float(np.sqrt(np.mean(error ** 2)))
    scale = float(np.std(record.position))
    nrmse = rms / scale if scale > 0.0 else math.inf
    kinematic_error = (record.position - kinematic)[mask]
    kinematic_norm = float(np.linalg.norm(kinematic_error))
    return {
        'segments': int(np.count_nonzero(starts)), 'samples': int(len(error)),
        'rms_error': rms, 'max_abs_error': float(np.max(np.abs(error))),
        'position_std': scale, 'nrmse': nrmse, 'fit_percent': 100.0 * (1.0 - nrmse),
        'constant_velocity_rms_error': float(np.sqrt(np.mean(kinematic_error ** 2))),
        'fit_percent_vs_constant_velocity': (
            100.0 * (1.0 - float(np.linalg.norm(error)) / kinematic_norm)
            if kinematic_norm > 0.0 else None)}


# The report -----------------------------------------------------------------------------


def _plain(value: Any) -> Any:
    """JSON-ready copy: non-finite floats become None, numpy scalars Python numbers."""
    if isinstance(value, dict):
        return {str(key): _plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def _direction_estimates(estimator: Any) -> Optional[Dict[str, Any]]:
    method = getattr(estimator, 'direction_estimates', None)
    if method is None:
        return None
    result = method()
    if result is None:
        return None
    if is_dataclass(result) and not isinstance(result, type):
        return asdict(result)
    return {name: getattr(result, name)
            for name in ('A', 'B_pos', 'B_neg', 'mu_pos', 'mu_neg') if hasattr(result, name)}


def _figures(record: Record, run: EstimatorRun, resims: Dict[float, Any], unit: str,
             out: Path) -> List[str]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    written = []
    title = Path(record.source).name
    ready = run.values['ready'] >= 0.5
    fig, axes = plt.subplots(len(_PARAMETERS), 1, figsize=(7.0, 8.0), sharex=True)
    labels = {'A': f'A [{unit}/(s$^2$ V)]', 'B': 'B [1/s]', 'mu': f'$\\mu$ [{unit}/s$^2$]',
              'c': f'c [{unit}/s$^2$]'}
    for axis, name in zip(axes, _PARAMETERS):
        values = run.values[name]
        axis.plot(run.t, values, linewidth=0.8, label=name)
        if len(values):
            axis.axhline(values[-1], color='k', linestyle=':', linewidth=0.8,
                         label=f'end {values[-1]:.4g}')
            second = run.t >= run.t[0] + 0.5 * (run.t[-1] - run.t[0])
            finite = values[second][np.isfinite(values[second])]
            if len(finite):
                lo, hi = (float(value) for value in np.percentile(finite, [1, 99]))
                if hi > lo:  # else matplotlib's own limits around a constant
                    pad = 0.5 * (hi - lo) + 0.05 * max(abs(lo), abs(hi))
                    axis.set_ylim(lo - pad, hi + pad)
        if np.any(ready):
            axis.fill_between(run.t, 0, 1, where=ready, color='g', alpha=0.08,
                              transform=axis.get_xaxis_transform(), label='ready')
        axis.set(ylabel=labels[name])
        axis.grid(True, alpha=0.3)
        axis.legend(loc='upper right', fontsize='small')
    axes[0].set_title(f'Estimates: {title}')
    axes[-1].set(xlabel='t [s]')
    fig.tight_layout()
    fig.savefig(out / 'estimates.png', dpi=100)
    plt.close(fig)
    written.append('estimates.png')

    usable = {horizon: resim for horizon, resim in resims.items() if resim is not None}
    if usable:
        horizon = min(usable, key=lambda value: abs(value - _FIGURE_HORIZON))
        simulated, _, starts = usable[horizon]
        t = record.t
        fig, axes = plt.subplots(3, 1, figsize=(7.0, 8.0))
        axes[0].plot(t, record.position, 'k', linewidth=0.8, label='measured')
        axes[0].plot(t, simulated, linewidth=0.8, label=f'model, {horizon:g} s segments')
        axes[1].plot(t, record.position - simulated, linewidth=0.8)
        zoom = t <= t[0] + min(4.0 * horizon, t[-1] - t[0])
        axes[2].plot(t[zoom], record.position[zoom], 'k', linewidth=0.8, label='measured')
        axes[2].plot(t[zoom], simulated[zoom], linewidth=0.8, label='model')
        axes[2].plot(t[zoom & starts], record.position[zoom & starts], 'o', markersize=3,
                     label='segment starts')
        axes[0].set(ylabel=f'position [{unit}]',
                    title=f'Re-simulation from the measured state: {title}')
        axes[1].set(ylabel=f'measured - model [{unit}]')
        axes[2].set(xlabel='t [s]', ylabel=f'position [{unit}]')
        for axis in axes:
            axis.grid(True, alpha=0.3)
        axes[0].legend(loc='best', fontsize='small')
        axes[2].legend(loc='best', fontsize='small')
        fig.tight_layout()
        fig.savefig(out / 'resimulation.png', dpi=100)
        plt.close(fig)
        written.append('resimulation.png')
    return written


def identify(record: Record, settings: Any, out: Path,
             horizons: Sequence[float] = DEFAULT_HORIZONS, figures: bool = True,
             position_unit: str = 'u', progress: Optional[IO[str]] = None,
             settings_source: Optional[Dict[str, Any]] = None) -> Dict[str, Any]:
    """Run the estimator over ``record``, re-simulate, write the report into ``out``.

    Returns
    -------
    dict
        What identification.json holds.
    """
    run = run_estimator(record, settings, progress)
    final = run.final
    if final is None:
        raise ValueError(f'{record.source}: the estimator accepted no sample')
    t0, t_end = float(run.t[0]), float(run.t[-1])
    second = run.t >= t0 + 0.5 * (t_end - t0)
    ready = run.values['ready'] >= 0.5
    result: Dict[str, Any] = {
        'recording': record.summary(),
        'samples': len(record), 'sample_time': record.sample_time,
        'duration': record.duration,
        'accepted_samples': int(len(run.t)),
        'final': {name: float(getattr(final, name, 0.0)) for name in _PARAMETERS},
        'final_estimate': asdict(final),
        'ready_at_end': bool(final.ready),
        'first_ready_time': float(run.t[np.argmax(ready)]) if np.any(ready) else None,
        'ready_fraction': float(np.mean(ready)),
        'second_half': {
            'from': float(run.t[second][0]),
            **{name: dict(spread(run.values[name][second]), end=float(run.values[name][-1]))
               for name in _PARAMETERS}},
        'counters': dict(run.estimator.counters),
        'direction_estimates': _direction_estimates(run.estimator),
        'settings': asdict(settings),
        'settings_source': settings_source or {},
    }
    values = result['final']
    resims: Dict[float, Any] = {}
    fits: Dict[str, Any] = {}
    for horizon in horizons:
        resim = resimulate(record, values['A'], values['B'], values['mu'], values['c'],
                           horizon)
        resims[horizon] = resim
        fits[f'{horizon:g}'] = (
            dict(fit_metrics(record, *resim), horizon=horizon) if resim is not None
            else {'horizon': horizon, 'note': 'not simulated: the model needs A > 0, '
                  'B >= 0, mu >= 0'})
    result['resimulation'] = {
        'model': "theta'' + B theta' + mu sign(theta') + c = A V, exact ZOH with "
                 'stiction, c as a voltage shift of -c/A, no saturation',
        'initial_velocity': 'slope of the least-squares cubic through the '
                            f'{2 * SLOPE_HALF_WIDTH + 1} measured positions around the start',
        'horizons': fits}
    unit = position_unit
    result['units'] = {
        'A': f'{unit}/(s^2 V)', 'B': '1/s', 'mu': f'{unit}/s^2', 'c': f'{unit}/s^2',
        'position': unit, 'sample_time': 's', 'duration': 's', 'rms_error': unit,
        'max_abs_error': unit}
    out.mkdir(parents=True, exist_ok=True)
    result['figures'] = _figures(record, run, resims, unit, out) if figures else []
    (out / 'identification.json').write_text(json.dumps(_plain(result), indent=1) + '\n')
    return result


def _number(value: Optional[float]) -> str:
    return '-' if value is None or not math.isfinite(value) else f'{value:.6g}'


def table(result: Dict[str, Any]) -> str:
    """Return the short table printed at the end (markdown)."""
    lines = [f'Identification of {result["recording"]["source"]}: {result["samples"]} samples, '
             f'step {result["sample_time"]:g} s, {result["duration"]:g} s; ready at end: '
             f'{result["ready_at_end"]}, first ready at '
             f'{_number(result["first_ready_time"])} s, ready '
             f'{100.0 * result["ready_fraction"]:.1f} % of the run', '',
             '| quantity | end | median (2nd half) | p5 | p95 | std |',
             '|---|---|---|---|---|---|']
    for name in _PARAMETERS:
        stats = result['second_half'][name]
        lines.append(f'| {name} | ' + ' | '.join(_number(stats[key]) for key in (
            'end', 'median', 'p5', 'p95', 'std')) + ' |')
    directions = result.get('direction_estimates')
    if directions:
        lines += ['', 'Direction estimates: ' + ', '.join(
            f'{key} {_number(value)}' for key, value in directions.items())]
    lines += ['', '| horizon [s] | segments | RMS error | NRMSE | fit % | fit % vs constant '
              'velocity |', '|---|---|---|---|---|---|']
    for fit in result['resimulation']['horizons'].values():
        if 'rms_error' not in fit:
            lines.append(f'| {fit["horizon"]:g} | - | - | - | - | - |')
            continue
        lines.append(f'| {fit["horizon"]:g} | {fit["segments"]} | {_number(fit["rms_error"])} '
                     f'| {_number(fit["nrmse"])} | {fit["fit_percent"]:.2f} | '
                     f'{_number(fit["fit_percent_vs_constant_velocity"])} |')
    counters = result['counters']
    lines += ['', 'Counters: ' + ', '.join(f'{key} {value}' for key, value in counters.items())]
    return '\n'.join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Command line (module docstring); returns the exit code."""
    parser = argparse.ArgumentParser(
        prog='identify', description='Identify A, B, mu, c of a motor from a recording with '
        "the estimator node's core, and check the model by re-simulation.")
    add_source_arguments(parser)
    parser.add_argument('--out', type=Path, required=True, help='output directory')
    parser.add_argument('--params-file', type=Path, action='append', default=[],
                        help="estimator parameters in the node's YAML format (repeatable)")
    parser.add_argument('--node-name', default='/estimator',
                        help='node the params files are matched against (default: '
                        '%(default)s)')
    parser.add_argument('--horizons', type=float, nargs='+', default=list(DEFAULT_HORIZONS),
                        help='re-simulation horizons [s] (default: %(default)s)')
    parser.add_argument('--position-unit', default=None,
                        help='unit of the position, for the labels (default: rad for a bag, '
                        '"u" otherwise)')
    parser.add_argument('--no-figures', action='store_true', help='identification.json only')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    options = parser.parse_args(argv)
    progress = None if options.quiet else sys.stderr
    try:
        if any(not (math.isfinite(value) and value > 0.0) for value in options.horizons):
            raise ValueError(f'--horizons {options.horizons}: each must be finite and > 0 [s]')
        record = load_from_options(options)
        node_fqn = options.node_name if options.node_name.startswith('/') else (
            '/' + options.node_name)
        settings, given, unused = estimator_settings(
            options.params_file, record.sample_time, node_fqn, options.tolerance)
    except (OSError, ValueError) as error:
        print(f'identify: {error}', file=sys.stderr)
        return 2
    if unused and progress is not None:
        print(f'identify: not estimator settings, unused: {", ".join(unused)}', file=progress)
    unit = options.position_unit or (
        'rad' if record.info.get('format') == 'rosbag2' else 'u')
    source = {'params_files': [str(path) for path in options.params_file],
              'node': node_fqn, 'given': given, 'unused': unused}
    try:
        result = identify(record, settings, options.out, options.horizons,
                          not options.no_figures, unit, progress, source)
    except OSError as error:
        print(f'identify: {error}', file=sys.stderr)
        return 1
    print(table(result))
    print(f'\nidentify: {options.out / "identification.json"}'
          + ''.join(f', {options.out / name}' for name in result['figures']))
    return 0


if __name__ == '__main__':
    sys.exit(main())
