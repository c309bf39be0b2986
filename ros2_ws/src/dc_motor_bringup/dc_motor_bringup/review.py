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
so. Samples are keyed by their header stamp; a stamp seen twice (a lock-step resend) counts
once. The true acceleration is the model's, A V - B theta' - mu sign(theta') with the true
parameters, the true velocity and the voltage held over the interval that ends at the
sample (0 at standstill), which is what the estimator estimates.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field, fields
import json
import math
from pathlib import Path
import sys
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import NDArray

__all__ = ['PAPER', 'Recording', 'load_recording', 'main', 'metrics', 'offline_estimates',
           'review']

FloatArray = NDArray[np.float64]

#: The paper's values (section 4 and Table 1): switch time noise-free / noisy [s], A
#: [rad/(s^2 V)], B [1/s], mu [rad/s^2].
PAPER = {'t_switch_noise_free': 0.02, 't_switch_noisy': 0.4, 'A': 61.13, 'B': 15.15,
         'mu': 34.74}
_NS_PER_S = 1_000_000_000
# Window at the end of the run over which the tracking error is measured [s].
_TRACKING_WINDOW = 0.5
# A command counts as saturated at this fraction of the limit or more.
_SATURATED_FRACTION = 0.999
_RUN_INFO_KEY = 'dc_motor_sim.run'
_ESTIMATE_CHANNELS = ('A', 'B', 'mu', 'velocity', 'acceleration', 'ready')


@dataclass
class Series:
    """Samples of one topic keyed by stamp: times [s] and named value arrays."""

    t: FloatArray
    values: Dict[str, FloatArray]

    def __len__(self) -> int:
        return len(self.t)

    def at(self, t: FloatArray, name: str) -> FloatArray:
        """Values of ``name`` at the times ``t`` (exact stamps; NaN where missing)."""
        index = {round(time * _NS_PER_S): i for i, time in enumerate(self.t)}
        column = self.values[name]
        return np.array([column[index[round(time * _NS_PER_S)]]
                         if round(time * _NS_PER_S) in index else math.nan for time in t])


def _empty() -> Series:
    return Series(np.zeros(0), {})


@dataclass
class Recording:
    """What review reads from a bag.

    Attributes
    ----------
    encoder, applied_voltage, ground_truth, estimate, command, state : Series
        ``position`` [rad], ``voltage`` [V], ``position`` / ``velocity`` [rad, rad/s], the
        estimator's channels, ``voltage`` [V], the controller's channels. Empty if absent.
    parameters : dict
        The latest ground_truth/parameters (A, B, mu, voltage_limit); empty if absent.
    events : list of (float, str)
        controller/events: (bag time [s], text).
    counts : dict
        Messages per topic in the bag (resends included); only the topics with at least
        one message.
    run_info : dict
        The bring-up's description of the run (empty for another bag).
    """

    encoder: Series = field(default_factory=_empty)
    applied_voltage: Series = field(default_factory=_empty)
    ground_truth: Series = field(default_factory=_empty)
    estimate: Series = field(default_factory=_empty)
    command: Series = field(default_factory=_empty)
    state: Series = field(default_factory=_empty)
    parameters: Dict[str, float] = field(default_factory=dict)
    events: List[Tuple[float, str]] = field(default_factory=list)
    counts: Dict[str, int] = field(default_factory=dict)
    run_info: Dict[str, Any] = field(default_factory=dict)
    namespace: str = '/'


def _stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * _NS_PER_S + int(msg.header.stamp.nanosec)


def _series(rows: Dict[int, Dict[str, float]]) -> Series:
    stamps = sorted(rows)
    names = sorted({name for row in rows.values() for name in row})
    return Series(np.array([stamp / _NS_PER_S for stamp in stamps]),
                  {name: np.array([rows[stamp].get(name, math.nan) for stamp in stamps])
                   for name in names})


def _first(values: Sequence[float]) -> float:
    return float(values[0]) if len(values) else math.nan


def load_recording(bag: Path, namespace: Optional[str] = None) -> Recording:
    """Read the graph's topics from ``bag``.

    Parameters
    ----------
    bag : Path
        rosbag2 directory (with metadata.yaml).
    namespace : str, optional
        Namespace of the graph; by default the bag's run info, else the namespace of the
        first ``.../encoder`` topic.

    Raises
    ------
    FileNotFoundError
        If there is no bag (or no metadata.yaml: a killed recorder's bag must be reindexed).
    ValueError
        If the bag has no encoder topic.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    import yaml

    if not (bag / 'metadata.yaml').is_file():
        raise FileNotFoundError(
            f'{bag} has no metadata.yaml; if its recorder was killed, recover it first with '
            f'python -m dc_motor_bringup.recorder reindex {bag}')
    recording = Recording()
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text()) or {}
    custom = metadata.get('rosbag2_bagfile_information', {}).get('custom_data') or {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        if _RUN_INFO_KEY in custom:
            recording.run_info = json.loads(custom[_RUN_INFO_KEY])
        topics = {connection.topic for connection in reader.connections}
        if namespace is None:
            namespace = recording.run_info.get('namespace')
        if namespace is None:
            encoders = sorted(topic for topic in topics if topic.rsplit('/', 1)[-1] == 'encoder')
            if not encoders:
                raise ValueError(f'{bag} has no encoder topic (topics: {sorted(topics)})')
            namespace = encoders[0].rsplit('/', 1)[0] or '/'
        recording.namespace = namespace
        prefix = namespace.rstrip('/')
        wanted = {f'{prefix}/{name}': name for name in (
            'encoder', 'applied_voltage', 'ground_truth', 'ground_truth/parameters',
            'estimator/estimate', 'voltage_command', 'controller/state', 'controller/events')}
        rows: Dict[str, Dict[int, Dict[str, float]]] = {name: {} for name in wanted.values()}
        for connection in reader.connections:
            # A topic the recorder subscribed to but that carried nothing (often
            # /parameter_events) has a connection with no message: it is not in the bag.
            if connection.msgcount > 0:
                recording.counts[connection.topic] = (
                    recording.counts.get(connection.topic, 0) + connection.msgcount)
        selected = [c for c in reader.connections if c.topic in wanted]
        for connection, timestamp, raw in reader.messages(connections=selected):
            name = wanted[connection.topic]
            msg: Any = reader.deserialize(raw, connection.msgtype)
            if name == 'controller/events':
                recording.events.append((timestamp / _NS_PER_S, str(msg.data)))
                continue
            stamp = _stamp_ns(msg)
            table = rows[name]
            if name == 'ground_truth/parameters':
                recording.parameters = {
                    str(key): float(value) for key, value in zip(msg.name, msg.position)}
                continue
            if stamp in table:
                continue  # a lock-step resend
            if name in ('estimator/estimate', 'controller/state'):
                table[stamp] = {str(key): float(value)
                                for key, value in zip(msg.name, msg.position)}
            elif name == 'encoder':
                table[stamp] = {'position': _first(msg.position)}
                if len(msg.effort):
                    # The one sample message of the driver contract carries the applied
                    # voltage: a bag without applied_voltage has it here.
                    rows['applied_voltage'].setdefault(stamp, {'voltage': _first(msg.effort)})
            elif name == 'ground_truth':
                table[stamp] = {'position': _first(msg.position),
                                'velocity': _first(msg.velocity)}
            else:  # applied_voltage, voltage_command
                table[stamp] = {'voltage': _first(msg.effort)}
    recording.encoder = _series(rows['encoder'])
    recording.applied_voltage = _series(rows['applied_voltage'])
    recording.ground_truth = _series(rows['ground_truth'])
    recording.estimate = _series(rows['estimator/estimate'])
    recording.command = _series(rows['voltage_command'])
    recording.state = _series(rows['controller/state'])
    if not len(recording.encoder):
        raise ValueError(f'{bag} has no encoder samples')
    return recording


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
        return _empty()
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
    return _series(rows)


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


def _true_acceleration(recording: Recording) -> Optional[FloatArray]:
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
        mask = state.t >= end - _TRACKING_WINDOW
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


# Figures ---------------------------------------------------------------------------------


def _figures(recording: Recording, estimate: Series, numerical: Series,
             result: Dict[str, Any], out: Path) -> List[str]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    written: List[str] = []
    truth = recording.ground_truth
    t_switch = result['t_switch']
    title = result.get('scenario') or 'recording'

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        written.append(name)

    def mark_switch(axis: Any) -> None:
        if t_switch is not None:
            axis.axvline(t_switch, color='0.5', linestyle=':', label=f'switch {t_switch:g} s')

    for name, unit, what in (('A', 'rad/(s$^2$ V)', 'Gain A'), ('B', '1/s', 'Viscous B'),
                             ('mu', 'rad/s$^2$', 'Coulomb $\\mu$')):
        if name not in estimate.values:
            continue
        fig, axis = plt.subplots(figsize=(6.4, 3.6))
        axis.plot(estimate.t, estimate.values[name], label=f'estimated {name}')
        if result.get(f'{name}_true') is not None:
            axis.axhline(result[f'{name}_true'], color='k', linestyle='--', label='true')
            span = abs(result[f'{name}_true'])
            axis.set_ylim(-0.2 * span, 1.5 * span)
        mark_switch(axis)
        axis.set(xlabel='t [s]', ylabel=f'{name} [{unit}]', title=f'{what}: {title}')
        axis.legend(loc='lower right')
        axis.grid(True, alpha=0.3)
        save(fig, f'{name}.png')

    accel_true = _true_acceleration(recording)
    for name, unit, true_values in (
            ('velocity', 'rad/s', truth.values.get('velocity') if len(truth) else None),
            ('acceleration', 'rad/s$^2$', accel_true)):
        if name not in estimate.values:
            continue
        fig, axis = plt.subplots(figsize=(6.4, 3.6))
        axis.plot(estimate.t, estimate.values[name], label='algebraic estimate', linewidth=1)
        if true_values is not None:
            axis.plot(truth.t, true_values, 'k--', label='true', linewidth=1, zorder=3)
        mark_switch(axis)
        axis.set(xlabel='t [s]', ylabel=f'{name} [{unit}]',
                 title=f'Estimated {name}: {title}')
        axis.legend(loc='best')
        axis.grid(True, alpha=0.3)
        save(fig, f'{name}.png')

    state = recording.state
    if len(state) and 'reference_position' in state.values:
        position = truth if len(truth) else recording.encoder
        fig, axis = plt.subplots(figsize=(6.4, 3.6))
        axis.plot(state.t, state.values['reference_position'], 'k--', label='reference')
        axis.plot(position.t, position.values['position'],
                  label='position' + (' (true)' if len(truth) else ' (encoder)'))
        mark_switch(axis)
        axis.set(xlabel='t [s]', ylabel='$\\theta$ [rad]', title=f'Tracking: {title}')
        axis.legend(loc='lower right')
        axis.grid(True, alpha=0.3)
        save(fig, 'tracking.png')

        # The whole run, and a zoom on the window of tracking_rms_error (the paper's
        # Fig. 8(b) zooms on the steady state the same way).
        fig, (axis, zoom) = plt.subplots(2, 1, figsize=(6.4, 5.4),
                                         gridspec_kw={'height_ratios': [3, 2]})
        error = state.values['reference_position'] - position.at(state.t, 'position')
        axis.plot(state.t, error * 1e3)
        mark_switch(axis)
        axis.set(xlabel='t [s]', ylabel='reference - position [mrad]',
                 title=f'Tracking error: {title}')
        axis.grid(True, alpha=0.3)
        last = state.t >= state.t[-1] - _TRACKING_WINDOW
        zoom.plot(state.t[last], error[last] * 1e3)
        zoom.axhline(0.0, color='k', linewidth=0.5)
        rms = result['tracking_rms_error']  # metrics(): the same window and position
        zoom.set(xlabel='t [s]', ylabel='[mrad]', title=f'last {_TRACKING_WINDOW:g} s: RMS '
                 + (f'{rms * 1e3:.3g} mrad' if rms is not None else '-'))
        zoom.grid(True, alpha=0.3)
        save(fig, 'tracking_error.png')

    if len(recording.command) or len(recording.applied_voltage):
        fig, axis = plt.subplots(figsize=(6.4, 3.6))
        if len(recording.command):
            axis.plot(recording.command.t, recording.command.values['voltage'],
                      label='command', linewidth=1)
        if len(recording.applied_voltage):
            axis.step(recording.applied_voltage.t, recording.applied_voltage.values['voltage'],
                      where='pre', label='applied', linewidth=1, alpha=0.7)
        limit = result.get('voltage_limit')
        if limit:
            for sign in (1.0, -1.0):
                axis.axhline(sign * limit, color='r', linestyle=':', linewidth=1)
        mark_switch(axis)
        axis.set(xlabel='t [s]', ylabel='V [V]', title=f'Voltage: {title}')
        axis.legend(loc='upper right')
        axis.grid(True, alpha=0.3)
        save(fig, 'voltage.png')

    if len(numerical):
        fig, axes = plt.subplots(3, 1, figsize=(6.4, 8.0), sharex=True)
        for axis, (name, unit, true_values) in zip(axes, (
                ('velocity', 'rad/s', truth.values.get('velocity') if len(truth) else None),
                ('acceleration', 'rad/s$^2$', accel_true),
                ('mu', 'rad/s$^2$', None))):
            axis.plot(numerical.t, numerical.values[name], label='numerical (5th order)',
                      linewidth=0.8, alpha=0.6)
            if name in estimate.values:
                axis.plot(estimate.t, estimate.values[name], label='algebraic', linewidth=1)
            if true_values is not None:
                axis.plot(truth.t, true_values, 'k--', label='true', linewidth=1, zorder=3)
            if name == 'mu' and result.get('mu_true') is not None:
                axis.axhline(result['mu_true'], color='k', linestyle='--', label='true',
                             zorder=3)
            if name != 'velocity' and true_values is not None and len(true_values):
                finite = np.asarray(true_values)[np.isfinite(true_values)]
                if len(finite):
                    span = max(1.0, float(np.max(np.abs(finite))))
                    axis.set_ylim(-1.5 * span, 1.5 * span)
            elif name == 'mu' and result.get('mu_true'):
                axis.set_ylim(-0.5 * result['mu_true'], 2.0 * result['mu_true'])
            mark_switch(axis)
            axis.set(ylabel=f'{name} [{unit}]')
            axis.grid(True, alpha=0.3)
            axis.legend(loc='best', fontsize='small')
        axes[0].set_title(f'Algebraic vs numerical derivatives: {title}')
        axes[-1].set(xlabel='t [s]')
        save(fig, 'algebraic_vs_numerical.png')
    return written


# Summary ---------------------------------------------------------------------------------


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
    written = _figures(recording, estimate, numerical, result, out) if figures else []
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
