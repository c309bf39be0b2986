#!/usr/bin/env python3
"""Cramer-Rao bound of A, B, mu from the paper's noisy closed loop, before the switch.

Runs the pure cores (motor, estimator, controller) in the paper's noisy scenario with the
controller's pre-switch settings given on the command line, records the applied voltages up
to a time T, and computes the Cramer-Rao bound of (A, B, mu, theta(0), theta'(0)) from the
position samples to T under white Gaussian noise, given those voltages: the Fisher information
J'J / sigma^2 with J the sensitivity of the exact simulation (stiction included) to the five
unknowns, by central differences. One set of initial conditions for the whole record: the
state is continuous through stops and reversals, which is the most any estimator can know.
The algebraic estimator's windows each have their own initial conditions and friction, so it
cannot beat this bound; no unbiased estimator can.

Usage (from ``source scripts/_env.sh``)::

    python scripts/closed_loop_bound.py                 # the table of README *Not done yet*
    python scripts/closed_loop_bound.py --times 0.4 --seeds 4

Checked against ESTIMATOR-NOTES section 4 (``tests/test_closed_loop_bound.py``): for the
open-loop input 5 + 2 sin(20 t) V it gives the bound on A of 17 % at 0.1 s, 0.42 % at 0.2 s
and 0.045 % at 0.4 s printed there.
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


def positions(unknowns: np.ndarray, volts: np.ndarray) -> np.ndarray:
    """Return the exact positions at the samples for (A, B, mu, theta0, omega0)."""
    A, B, mu, theta0, omega0 = (float(x) for x in unknowns)
    motor = DCMotor(MotorParameters(A=A, B=B, mu=mu), position=theta0, velocity=omega0)
    out = [motor.position]
    for voltage in volts:
        motor.step(float(voltage), SAMPLE_TIME)
        out.append(motor.position)
    return np.array(out)


def relative_bounds(volts: np.ndarray) -> Tuple[float, float, float]:
    """Return the Cramer-Rao deviations of A, B, mu relative to their values."""
    truth = np.array([TRUE.A, TRUE.B, TRUE.mu, 0.0, 0.0])
    steps = np.array([1e-4 * TRUE.A, 1e-4 * TRUE.B, 1e-4 * TRUE.mu, 1e-7, 1e-5])
    columns = []
    for index, step in enumerate(steps):
        delta = np.zeros(5)
        delta[index] = step
        columns.append((positions(truth + delta, volts) - positions(truth - delta, volts))
                       / (2.0 * step))
    jacobian = np.array(columns).T
    covariance = np.linalg.inv(jacobian.T @ jacobian / NOISE ** 2)
    deviations = np.sqrt(np.diag(covariance))[:3] / truth[:3]
    return float(deviations[0]), float(deviations[1]), float(deviations[2])


def table(times: Sequence[float], seeds: int) -> List[str]:
    """Return the Markdown rows: one per pre-switch setting and time."""
    rows = ['| velocity_noise_budget, V | kp_budget_power | T, s | bound on A, % | bound on B, % '
            '| bound on mu, % | reversals before T, per seed | switched by T (at, s) |',
            '|---|---|---|---|---|---|---|---|']
    for budget, power in SETTINGS:
        for duration in times:
            bounds, reversals, switches = [], [], []
            for seed in range(seeds):
                volts, count, switch = record(seed, duration, budget, power)
                bounds.append(relative_bounds(volts))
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
    args = parser.parse_args(list(argv))
    if args.seeds < 1 or not all(t > 0.01 for t in args.times):
        parser.error('--seeds must be >= 1 and every time > 0.01 s')
    print('\n'.join(table(args.times, args.seeds)))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
