"""The review's figures: what figures 3-10 of Mamani, Becedas and Feliu-Batlle show.

``write_figures`` writes PNG figures (matplotlib, Agg) of the estimates of A, B and mu against
the truth, the estimated velocity and acceleration against the true ones, the tracking of the
reference, the tracking error and the voltage, and the comparison of the algebraic state
estimates with the fifth-order numerical derivatives (the paper's comparison).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List

from dc_motor_bringup.bag_reader import Recording, Series
from dc_motor_bringup.review_metrics import TRACKING_WINDOW, true_acceleration
import numpy as np

__all__ = ['write_figures']


def write_figures(recording: Recording, estimate: Series, numerical: Series,
                  result: Dict[str, Any], out: Path) -> List[str]:
    """Write the figures of a run into ``out``; returns the names of the files written.

    ``estimate`` is what the figures show as the algebraic estimates, ``numerical`` the
    offline run with numerical derivatives (empty: no comparison figure), ``result`` the
    run's ``metrics`` (switch time, truth, tracking error and voltage limit drawn).
    """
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

    accel_true = true_acceleration(recording)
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
        last = state.t >= state.t[-1] - TRACKING_WINDOW
        zoom.plot(state.t[last], error[last] * 1e3)
        zoom.axhline(0.0, color='k', linewidth=0.5)
        rms = result['tracking_rms_error']  # metrics(): the same window and position
        zoom.set(xlabel='t [s]', ylabel='[mrad]', title=f'last {TRACKING_WINDOW:g} s: RMS '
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
