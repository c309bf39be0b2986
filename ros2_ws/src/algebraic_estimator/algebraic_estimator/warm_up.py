r"""A throwaway run of a copy of the estimator before a real-time loop starts.

Pure Python and numpy, no ROS imports. The first samples of a fresh process cost tens of
milliseconds of CPU that later ones do not: numpy's submodules imported on their first use,
the estimator's Lagrange interval weights (cached per process), the first window's solves.
At 1 kHz a node that stalls there answers late, and the driver drops the late answers as
stale. :func:`warm_up_closed_loop` runs a copy of the estimator, with the real one's settings, in a
closed loop on a simulated motor for ``WARM_UP_DURATION``; the real core is not touched, and
every cache it fills is a pure function of its key, so the node's outputs stay the same to
the bit.
"""

import math
from typing import Callable

import numpy as np

from .estimates import Estimate
from .estimator_settings import EstimatorSettings
from .hybrid import hybrid_step
from .stamped import StampedEstimator

__all__ = ['Law', 'WARM_UP_DURATION', 'WARM_UP_MOTOR', 'WARM_UP_NOISE', 'WARM_UP_POLE',
           'WARM_UP_STEP', 'WARM_UP_VOLTAGE', 'warm_up', 'warm_up_closed_loop']

#: Simulated time of the warm-up [s]: past the estimator's first windows and its readiness
#: on ``WARM_UP_MOTOR`` (0.16 s under warm_up's PD, 0.32 s under the default controller), so
#: that the certification and the output-error stage have run once. It costs about 0.2 s
#: of CPU at start-up at 1 kHz.
WARM_UP_DURATION = 0.4
#: Encoder noise of the simulated motor [rad], the paper's: the estimator's noise level and
#: its certification take the paths of a real encoder.
WARM_UP_NOISE = 1e-3
#: The simulated motor of :func:`warm_up`, the paper's: gain [rad/(V s^2)] and damping [1/s].
#: A motor the estimator identifies within the warm-up (its initial model A0, B0 of 1 under
#: the voltage limit is not excited enough to certify an estimate in 0.4 s).
WARM_UP_MOTOR = (61.13, 15.15)
#: Double pole [rad/s] of the PD law of :func:`warm_up` on ``WARM_UP_MOTOR``: fast enough
#: that the step's transient excites the motor until the estimator is ready (at 0.16 s at
#: 1 kHz with the default settings; at 20 rad/s it is not ready within the warm-up).
WARM_UP_POLE = 40.0
#: Position step [rad] :func:`warm_up` drives the simulated motor to.
WARM_UP_STEP = 1.0
#: Voltage limit [V] of :func:`warm_up`'s law, the paper's amplifier.
WARM_UP_VOLTAGE = 10.0
#: Sample time [s] when the estimator takes it from the stamps: the paper's 1 kHz.
_DEFAULT_SAMPLE_TIME = 1e-3

#: A control law: (t [s], measured position [rad], estimate, held voltage [V]) -> voltage [V].
Law = Callable[[float, float, Estimate, float], float]


def warm_up_closed_loop(settings: EstimatorSettings, law: Law, A: float, B: float,
                        sample_time: float = 0.0) -> int:
    r"""Run a copy of the estimator in a closed loop with ``law``; return the samples taken.

    Parameters
    ----------
    settings : EstimatorSettings
        The real estimator's settings.
    law : Law
        The command of each sample, after the estimator's ``update`` and before its
        ``finish`` (as the nodes run them).
    A : float
        Gain of the simulated motor [rad/(V s^2)].
    B : float
        Damping of the simulated motor [1/s].
    sample_time : float
        Sample time [s]; 0: the estimator's ``sample_time``, or 1 ms if that is 0 (from the
        stamps).

    Returns
    -------
    int
        Samples of the warm-up.

    Notes
    -----
    The motor is :math:`\ddot\theta = A V - B \dot\theta` without friction, stepped exactly
    over each held interval (:func:`~algebraic_estimator.hybrid.hybrid_step`), with
    ``WARM_UP_NOISE`` of Gaussian encoder noise from a fixed seed.
    """
    h = sample_time or settings.sample_time or _DEFAULT_SAMPLE_TIME
    estimator = StampedEstimator(settings)
    noise = np.random.default_rng(0).normal(0.0, WARM_UP_NOISE, int(WARM_UP_DURATION / h) + 1)
    position, velocity, voltage = 0.0, 0.0, 0.0
    for k, measured_noise in enumerate(noise):
        t = k * h
        measured = position + float(measured_noise)
        estimate = estimator.update(t, measured, voltage)
        voltage = law(t, measured, estimate, voltage)
        estimator.finish()  # after the command, as the nodes do
        velocity, displacement = hybrid_step(velocity, A * voltage, 0.0, B, h)
        position += displacement
    return len(noise)


def warm_up(settings: EstimatorSettings, sample_time: float = 0.0) -> int:
    """Warm up the estimator alone (the ``estimator`` executable); return the samples taken.

    The loop's law is a PD on ``WARM_UP_MOTOR`` with a double pole at ``-WARM_UP_POLE``, to
    ``WARM_UP_STEP``, limited to ``WARM_UP_VOLTAGE``; its velocity is the estimate's (as the
    paper's controller takes it).
    """
    A, B = WARM_UP_MOTOR
    kp = WARM_UP_POLE * WARM_UP_POLE / A
    kv = max(2.0 * WARM_UP_POLE - B, 0.0) / A

    def law(t: float, measured: float, estimate: Estimate, held: float) -> float:
        velocity = estimate.velocity if math.isfinite(estimate.velocity) else 0.0
        voltage = kp * (WARM_UP_STEP - measured) - kv * velocity
        return min(max(voltage, -WARM_UP_VOLTAGE), WARM_UP_VOLTAGE)

    return warm_up_closed_loop(settings, law, A, B, sample_time)
