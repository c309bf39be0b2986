#!/usr/bin/env python3
"""Cramer-Rao bound of A, B, mu from the paper's noisy closed loop, before the switch.

Runs the pure cores (motor, estimator, controller) in the paper's noisy scenario with the
controller's pre-switch settings given on the command line, records the applied voltages up
to a time T, and computes the Cramer-Rao bound of the unknowns from the position samples to T
under white Gaussian noise, given those voltages: the Fisher information J'J / sigma^2 with J
the sensitivity of the exact simulation (stiction included) to the unknowns, by central
differences. The motor starts at rest, so by default theta'(0) = 0 is known and the unknowns
are (A, B, mu, theta(0)); ``--unknown-velocity`` adds theta'(0), which only a motor already
moving at the first sample needs (its bound is never lower: the information matrix of the
four unknowns is a principal block of that of the five). One set of initial conditions for
the whole record: the state is continuous through stops and reversals, which is the most any
estimator can know. The algebraic estimator's windows each have their own initial conditions
and friction, so it cannot beat this bound; no unbiased estimator can.

Usage (from ``source scripts/_env.sh``)::

    python scripts/closed_loop_bound.py                 # theta'(0) = 0 known, T = 0.4, 0.6 s
    python scripts/closed_loop_bound.py --times 0.2 0.3 0.4 --seeds 4
    python scripts/closed_loop_bound.py --unknown-velocity   # theta'(0) unknown too

Checked against docs/background.md section 4 (``tests/test_closed_loop_bound.py``): with
theta'(0) unknown and the open-loop input 5 + 2 sin(20 t) V it gives the bound on A of 17 %
at 0.1 s, 0.42 % at 0.2 s and 0.045 % at 0.4 s printed there.
"""

import argparse
import math
import sys
from typing import List, Sequence, Tuple

from adaptive_pd import AdaptivePD
from algebraic_estimator import AlgebraicEstimator
from dc_motor_sim import DCMotor, Encoder, EncoderParameters, MotorParameters
import numpy as np

SAMPLE_TIME = 1e-3
NOISE = 1e-3
TRUE = MotorParameters()
# (velocity_noise_budget V, kp_budget_power): the defaults first, then the alternatives.
SETTINGS = ((0.5, 0.5), (0.5, 0.25), (0.5, 0.0), (0.1, 0.5), (1.0, 0.5), (2.0, 0.5),
            (0.0, 0.0))


def record(seed: int, duration: float, budget: float, power: float
           ) -> Tuple[np.ndarray, int, float]:
    """Return the applied voltages to ``duration``, the reversals and the switch time."""
    motor = DCMotor(TRUE)
    encoder = Encoder(EncoderParameters(noise_std=NOISE, seed=seed))
    estimator = AlgebraicEstimator(sample_time=SAMPLE_TIME)
    controller = AdaptivePD(velocity_noise_budget=budget, kp_budget_power=power)
    applied, volts, directions, switch = 0.0, [], [], math.nan
    for k in range(int(round(duration / SAMPLE_TIME))):
        t = k * SAMPLE_TIME
        measured = encoder.measure(motor.position)
        voltage = controller.update(t, measured, estimator.update(t, measured, applied))
        if controller.state.switched and math.isnan(switch):
            switch = t
        applied = motor.step(voltage, SAMPLE_TIME)
        volts.append(applied)
        if motor.velocity != 0.0:
            directions.append(math.copysign(1.0, motor.velocity))
    reversals = int(np.count_nonzero(np.diff(directions)))
    return np.array(volts), reversals, switch


def positions(unknowns: np.ndarray, volts: np.ndarray, velocity: float = 0.0,
              truth: MotorParameters = TRUE, sample_time: float = SAMPLE_TIME) -> np.ndarray:
    """Return the exact positions at the samples, rad.

    Parameters
    ----------
    unknowns : ndarray
        (A, B, mu, theta0) or (A, B, mu, theta0, omega0) in rad/(s^2 V), 1/s, rad/s^2, rad,
        rad/s.
    volts : ndarray
        Voltage applied over each interval, V.
    velocity : float
        theta'(0), rad/s, when ``unknowns`` has four entries.
    truth : MotorParameters
        Its voltage limit is kept (the voltages are already applied ones).
    sample_time : float
        h, s.

    Returns
    -------
    ndarray
        theta at t = 0, h, ..., len(volts) h.
    """
    A, B, mu, theta0 = (float(x) for x in unknowns[:4])
    omega0 = float(unknowns[4]) if len(unknowns) > 4 else velocity
    motor = DCMotor(MotorParameters(A=A, B=B, mu=mu, voltage_limit=truth.voltage_limit),
                    position=theta0, velocity=omega0)
    out = [motor.position]
    for voltage in volts:
        motor.step(float(voltage), sample_time)
        out.append(motor.position)
    return np.array(out)


def bounds_at(volts: np.ndarray, ends: Sequence[int], truth: MotorParameters = TRUE,
              noise: float = NOISE, unknown_velocity: bool = False,
              sample_time: float = SAMPLE_TIME) -> np.ndarray:
    """Return the Cramer-Rao deviations of A, B, mu relative to their values, per record end.

    Parameters
    ----------
    volts : ndarray
        Voltage applied over each interval from rest, V.
    ends : sequence of int
        Record ends: the bound from samples 0 .. end (end <= len(volts)).
    truth : MotorParameters
        The motor, at whose parameters the sensitivities are taken.
    noise : float
        Deviation of the white Gaussian position noise, rad.
    unknown_velocity : bool
        False: theta'(0) = 0 is known (the motor starts at rest); True: it is an unknown.
    sample_time : float
        h, s.

    Returns
    -------
    ndarray
        len(ends) x 3: deviations of A, B, mu over A, B, mu (dimensionless).

    Notes
    -----
    Central differences with steps of 1e-4 of A, B, mu, 1e-7 rad on theta(0) (the positions
    are linear in it) and 1e-5 rad/s on theta'(0): the truncation error is of the order of
    the relative step squared, 1e-8, and the rounding error of the float spacing over the
    relative step, 1e-12.
    """
    count = 5 if unknown_velocity else 4
    truth_vector = np.array([truth.A, truth.B, truth.mu, 0.0, 0.0])[:count]
    steps = np.array([1e-4 * truth.A, 1e-4 * truth.B, 1e-4 * truth.mu, 1e-7, 1e-5])[:count]
    columns = []
    for index, step in enumerate(steps):
        delta = np.zeros(count)
        delta[index] = step
        high = positions(truth_vector + delta, volts, truth=truth, sample_time=sample_time)
        low = positions(truth_vector - delta, volts, truth=truth, sample_time=sample_time)
        columns.append((high - low) / (2.0 * step))
    jacobian = np.array(columns).T
    out = np.empty((len(ends), 3))
    for row, end in enumerate(ends):
        rows = jacobian[:int(end) + 1]
        covariance = np.linalg.inv(rows.T @ rows / noise ** 2)
        out[row] = np.sqrt(np.diag(covariance))[:3] / truth_vector[:3]
    return out


def relative_bounds(volts: np.ndarray, unknown_velocity: bool = False
                    ) -> Tuple[float, float, float]:
    """Return the Cramer-Rao deviations of A, B, mu relative to their values (paper motor).

    The whole record (``len(volts)`` intervals from rest) at 1e-3 rad noise; theta'(0) = 0
    known unless ``unknown_velocity``.
    """
    a, b, mu = bounds_at(volts, [len(volts)], unknown_velocity=unknown_velocity)[0]
    return float(a), float(b), float(mu)


def table(times: Sequence[float], seeds: int, unknown_velocity: bool = False) -> List[str]:
    """Return the Markdown rows: one per pre-switch setting and time."""
    rows = ['| velocity_noise_budget, V | kp_budget_power | T, s | bound on A, % | bound on B, % '
            '| bound on mu, % | reversals before T, per seed | switched by T (at, s) |',
            '|---|---|---|---|---|---|---|---|']
    for budget, power in SETTINGS:
        for duration in times:
            bounds, reversals, switches = [], [], []
            for seed in range(seeds):
                volts, count, switch = record(seed, duration, budget, power)
                bounds.append(relative_bounds(volts, unknown_velocity))
                reversals.append(count)
                switches.append(switch)
            b = 100.0 * np.array(bounds)

            def span(values: np.ndarray) -> str:
                return f'{values.min():.2f}-{values.max():.2f}'

            switched = [f'{s:.3f}' for s in switches if not math.isnan(s)]
            rows.append(
                f'| {budget:g} | {power:g} | {duration:g} | {span(b[:, 0])} | {span(b[:, 1])} '
                f'| {span(b[:, 2])} | {", ".join(str(r) for r in reversals)} '
                f'| {len(switched)} of {seeds}' + (f' ({", ".join(switched)})' if switched
                                                   else '') + ' |')
            print(rows[-1], file=sys.stderr, flush=True)
    return rows


def main(argv: Sequence[str] = ()) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--times', type=float, nargs='+', default=[0.4, 0.6],
                        help='record lengths T, s (default 0.4 0.6)')
    parser.add_argument('--seeds', type=int, default=4, help='noise seeds 0..N-1 (default 4)')
    parser.add_argument('--unknown-velocity', action='store_true',
                        help="treat theta'(0) as unknown too (default: known, the motor "
                        'starts at rest)')
    args = parser.parse_args(list(argv))
    if args.seeds < 1 or not all(t > 0.01 for t in args.times):
        parser.error('--seeds must be >= 1 and every time > 0.01 s')
    unknowns = ("A, B, mu, theta(0), theta'(0)" if args.unknown_velocity
                else "A, B, mu, theta(0) (theta'(0) = 0 known)")
    print(f'Cramer-Rao bound at 1e-3 rad noise; unknowns {unknowns}:')
    print('\n'.join(table(args.times, args.seeds, args.unknown_velocity)))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
