"""The metrics of a closed-loop run, from a recording of its bag.

``metrics`` computes the switch time, the final A, B, mu and their errors against
``ground_truth/parameters``, the velocity RMS error after the switch, the tracking RMS error
over the last ``TRACKING_WINDOW`` and the fraction of saturated commands after the switch.
``offline_estimates`` runs the pure ``StampedEstimator`` over the bag's encoder and
applied_voltage samples (the estimates of a bag without the estimator's, and the fifth-order
numerical derivatives that the paper compares with).

The true acceleration is the model's, A V - B theta' - mu sign(theta') with the true
parameters, the true velocity and the voltage held over the interval that ends at the sample
(0 at standstill), which is what the estimator estimates.
"""

from __future__ import annotations

from dataclasses import fields
import math
from typing import Any, Dict, Optional, Tuple

from dc_motor_bringup.bag_reader import (
    empty_series, FloatArray, Recording, Series, series_from_rows)
import numpy as np

__all__ = ['TRACKING_WINDOW', 'metrics', 'offline_estimates', 'true_acceleration']

_NS_PER_S = 1_000_000_000
#: Window at the end of the run over which the tracking error is measured [s].
TRACKING_WINDOW = 0.5
# A command counts as saturated at this fraction of the limit or more.
_SATURATED_FRACTION = 0.999


def _estimator_settings(recording: Recording, state_method: str) -> Any:
    """Build the EstimatorSettings of the run's estimator (or defaults), ``state_method``."""
    from algebraic_estimator import EstimatorSettings

    names = {item.name for item in fields(EstimatorSettings)}
    given = recording.run_info.get('parameters', {}).get('estimator', {})
    values = {key: value for key, value in given.items() if key in names}
    values['state_method'] = state_method
    return EstimatorSettings(**values)


def offline_estimates(recording: Recording, state_method: str) -> Series:
    """Run the pure StampedEstimator over the bag's encoder and applied_voltage samples.

    Parameters
    ----------
    recording : Recording
        Needs encoder and applied_voltage (paired by stamp; a sample without its voltage is
        skipped, as the estimator node's pairing does).
    state_method : str
        ``'algebraic'`` or ``'numerical'``.

    Returns
    -------
    Series
        Channels A, B, mu, velocity, acceleration, ready at the accepted samples.
    """
    from algebraic_estimator import StampedEstimator

    estimator = StampedEstimator(_estimator_settings(recording, state_method))
    voltages = recording.applied_voltage
    voltage = voltages.at(recording.encoder.t, 'voltage') if len(voltages) else None
    if voltage is None:
        return empty_series()
    rows: Dict[int, Dict[str, float]] = {}
    for t, position, volts in zip(recording.encoder.t, recording.encoder.values['position'],
                                  voltage):
        if not math.isfinite(volts):
            continue
        estimate = estimator.update(float(t), float(position), float(volts))
        if estimate.accepted:
            rows[round(t * _NS_PER_S)] = {
                'A': estimate.A, 'B': estimate.B, 'mu': estimate.mu,
                'velocity': estimate.velocity, 'acceleration': estimate.acceleration,
                'ready': 1.0 if estimate.ready else 0.0}
    return series_from_rows(rows)


def _switch_time(recording: Recording) -> Tuple[Optional[float], str]:
    """First switch to the identified gains [s] and where it was read."""
    for _, text in recording.events:
        if 'mode=identified' in text and text.startswith('stamp='):
            stamp = text.split()[0].split('=', 1)[1]
            try:
                return float(stamp), 'controller/events'
            except ValueError:
                pass
    state = recording.state
    if len(state) and 'switched' in state.values:
        switched = np.flatnonzero(state.values['switched'] >= 0.5)
        if len(switched):
            return float(state.t[switched[0]]), 'controller/state switched'
    return None, 'no switch recorded'


def true_acceleration(recording: Recording) -> Optional[FloatArray]:
    """Model acceleration at the ground-truth samples [rad/s^2] (see the module docstring)."""
    truth, params = recording.ground_truth, recording.parameters
    if not len(truth) or not {'A', 'B', 'mu'} <= set(params) or not len(
            recording.applied_voltage):
        return None
    voltage = recording.applied_voltage.at(truth.t, 'voltage')
    velocity = truth.values['velocity']
    drive = params['A'] * voltage - params['B'] * velocity
    moving = velocity != 0.0
    friction = np.where(moving, params['mu'] * np.sign(velocity), 0.0)
    stuck = ~moving & (np.abs(params['A'] * voltage) <= params['mu'])
    starting = ~moving & ~stuck
    friction = np.where(starting, params['mu'] * np.sign(voltage), friction)
    return np.where(stuck, 0.0, drive - friction)


def _rms(values: FloatArray) -> Optional[float]:
    values = values[np.isfinite(values)]
    return float(np.sqrt(np.mean(values ** 2))) if len(values) else None


def _rel_error(value: float, truth: Optional[float]) -> Optional[float]:
    if truth is None or truth == 0.0 or not math.isfinite(value):
        return None
    return abs(value - truth) / abs(truth)


def metrics(recording: Recording, estimate: Series, estimate_source: str,
            numerical: Series) -> Dict[str, Any]:
    """Compute the metrics of a run (see the module docstring); units in ``units``."""
    truth = recording.ground_truth
    has_truth = bool(len(truth)) and bool(recording.parameters)
    t_switch, switch_source = _switch_time(recording)
    ready = np.flatnonzero(estimate.values.get('ready', np.zeros(0)) >= 0.5)
    t_ready = float(estimate.t[ready[0]]) if len(ready) else None
    after = t_switch if t_switch is not None else t_ready
    result: Dict[str, Any] = {
        'scenario': recording.run_info.get('scenario'),
        'ground_truth': has_truth,
        'estimate_source': estimate_source,
        'samples': len(recording.encoder),
        'duration': float(recording.encoder.t[-1]),
        't_switch': t_switch,
        't_switch_source': switch_source,
        't_ready': t_ready,
    }
    for name in ('A', 'B', 'mu'):
        column = estimate.values.get(name)
        result[name] = float(column[-1]) if column is not None and len(column) else None
    params = recording.parameters
    for name in ('A', 'B', 'mu'):
        true_value = params.get(name) if has_truth else None
        result[f'{name}_true'] = true_value
        value = result[name]
        result[f'{name}_rel_error'] = (
            None if value is None else _rel_error(value, true_value))

    def velocity_error(series: Series) -> Optional[float]:
        if not has_truth or after is None or not len(series):
            return None
        mask = series.t >= after
        return _rms(series.values['velocity'][mask]
                    - truth.at(series.t[mask], 'velocity'))

    result['velocity_rms_error'] = velocity_error(estimate)
    result['velocity_rms_error_numerical'] = velocity_error(numerical)
    state = recording.state
    if len(state) and 'reference_position' in state.values:
        end = float(state.t[-1])
        mask = state.t >= end - TRACKING_WINDOW
        source = truth if len(truth) else recording.encoder
        result['tracking_rms_error'] = _rms(
            state.values['reference_position'][mask] - source.at(state.t[mask], 'position'))
        result['tracking_position_source'] = 'ground_truth' if len(truth) else 'encoder'
    else:
        result['tracking_rms_error'] = None
        result['tracking_position_source'] = None
    limit = params.get('voltage_limit') or recording.run_info.get('parameters', {}).get(
        'controller', {}).get('voltage_limit')
    command = recording.command
    if len(command) and limit and after is not None:
        voltages = command.values['voltage'][command.t >= after]
        result['saturated_fraction_after_switch'] = (
            float(np.mean(np.abs(voltages) >= _SATURATED_FRACTION * limit))
            if len(voltages) else None)
    else:
        result['saturated_fraction_after_switch'] = None
    result['voltage_limit'] = limit
    result['message_counts'] = dict(sorted(recording.counts.items()))
    notes = []
    if not has_truth:
        notes.append('no ground truth in the bag: the truth values and the errors against '
                     'them are absent (null)')
    if t_switch is None:
        notes.append('no controller switch recorded: "after the switch" means after the '
                     'estimator was first ready' if t_ready is not None
                     else 'no controller switch and the estimator never ready')
    result['notes'] = notes
    result['units'] = {
        't_switch': 's', 't_ready': 's', 'duration': 's', 'A': 'rad/(s^2 V)', 'B': '1/s',
        'mu': 'rad/s^2', 'velocity_rms_error': 'rad/s', 'tracking_rms_error': 'rad',
        'voltage_limit': 'V', 'saturated_fraction_after_switch': 'fraction of commands'}
    return result
