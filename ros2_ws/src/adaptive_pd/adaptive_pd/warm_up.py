r"""A throwaway closed loop run before a real-time loop, so that its first samples cost no more.

Pure Python and numpy, no ROS imports. The first samples of a fresh process cost tens of
milliseconds of CPU that later ones do not: numpy's submodules imported on their first use,
the estimator's Lagrange interval weights (cached per process), the first window's solves.
At 1 kHz, with the initial gains of A0 = 1 driving the paper's motor at the voltage limit,
a loop that stalls there for 50 ms leaves the driver holding 10 V: the motor travels
0.76 rad and reaches 30 rad/s before the next command (A = 61.13 rad/(V s^2)).
:func:`warm_up` runs a copy of the estimator and of the controller, with the settings of the
real ones, on a simulated motor for ``WARM_UP_DURATION`` before the loop starts; the real
cores are not touched, and every cache it fills is a pure function of its key, so the loop's
outputs stay the same to the bit.
"""

import math
from typing import Any, Tuple, TypeVar

from algebraic_estimator.estimator_settings import EstimatorSettings
from algebraic_estimator.stamped import StampedEstimator
import numpy as np

from .settings import ControllerSettings

__all__ = ['WARM_UP_DURATION', 'WARM_UP_NOISE', 'warm_up', 'warm_up_loop']

#: Simulated time of the warm-up [s]: past the estimator's first windows and the switch of
#: the paper's noisy scenario (0.27 s), so that the certification and the output-error
#: stage have run once. It costs about 0.2 s of CPU at start-up at 1 kHz.
WARM_UP_DURATION = 0.4
#: Encoder noise of the simulated motor [rad], the paper's: the estimator's noise level and
#: its certification take the paths of a real encoder.
WARM_UP_NOISE = 1e-3
#: Sample time [s] when the estimator takes it from the stamps: the paper's 1 kHz.
_DEFAULT_SAMPLE_TIME = 1e-3


def warm_up(estimator_settings: EstimatorSettings, controller_settings: ControllerSettings,
            sample_time: float = 0.0) -> int:
    r"""Run a copy of the loop's cores on a simulated motor; return the samples it took.

    Parameters
    ----------
    estimator_settings : EstimatorSettings
        The real estimator's settings.
    controller_settings : ControllerSettings
        The real controller's settings.
    sample_time : float
        Sample time of the warm-up [s]; 0: the estimator's ``sample_time``, or 1 ms if
        that is 0 (from the stamps).

    Returns
    -------
    int
        Samples of the warm-up.

    Notes
    -----
    The motor is the controller's initial model, :math:`\ddot\theta = A_0 V - B_0
    \dot\theta` without friction, stepped exactly over each held interval, with
    ``WARM_UP_NOISE`` of Gaussian encoder noise from a fixed seed.
    """
    h = sample_time or estimator_settings.sample_time or _DEFAULT_SAMPLE_TIME
    estimator = StampedEstimator(estimator_settings)
    controller = controller_settings.make_controller()
    A, B = controller_settings.law.A0, controller_settings.law.B0
    decay = math.exp(-B * h) if B > 0.0 else 1.0
    noise = np.random.default_rng(0).normal(0.0, WARM_UP_NOISE, int(WARM_UP_DURATION / h) + 1)
    position, velocity, voltage = 0.0, 0.0, 0.0
    for k, measured_noise in enumerate(noise):
        t = k * h
        measured = position + float(measured_noise)
        estimate = estimator.update(t, measured, voltage)
        voltage = controller.update(t, measured, estimate, voltage)
        estimator.finish()  # after the command, as the node does
        # The exact response over the held interval of the linear model.
        if B > 0.0:
            terminal = A * voltage / B
            position += terminal * h + (velocity - terminal) * (1.0 - decay) / B
            velocity = terminal + (velocity - terminal) * decay
        else:
            position += velocity * h + 0.5 * A * voltage * h * h
            velocity += A * voltage * h
    return len(noise)


_Estimator = TypeVar('_Estimator')
_Controller = TypeVar('_Controller')


def warm_up_loop(estimator: _Estimator, controller: _Controller
                 ) -> Tuple[_Estimator, _Controller]:
    """Warm up (:func:`warm_up`) with the settings of the two nodes; return them.

    For ``adaptive_pd.adaptive_loop``: ``estimator`` an ``EstimatorNode``, ``controller`` a
    ``ControllerNode`` (their cores' settings are read, the nodes are not touched).
    """
    estimator_node: Any = estimator
    controller_node: Any = controller
    warm_up(estimator_node.estimator.settings, controller_node.settings)
    return estimator, controller
