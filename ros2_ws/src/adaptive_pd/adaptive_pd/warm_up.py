r"""A throwaway closed loop run before a real-time loop, so that its first samples cost no more.

Pure Python and numpy, no ROS imports. The first samples of a fresh process cost tens of
milliseconds of CPU that later ones do not: numpy's submodules imported on their first use,
the estimator's Lagrange interval weights (cached per process), the first window's solves.
At 1 kHz, with the initial gains of A0 = 1 driving the paper's motor at the voltage limit,
a loop that stalls there for 50 ms leaves the driver holding 10 V: the motor travels
0.76 rad and reaches 30 rad/s before the next command (A = 61.13 rad/(V s^2)).
:func:`warm_up` runs a copy of the estimator and of the controller, with the settings of the
real ones, on a simulated motor for ``WARM_UP_DURATION`` before the loop starts: the paper's
motor (``WARM_UP_MOTOR``), which the estimator identifies within the warm-up, so that the
copy of the controller also runs its switch and its identified law (with the default
settings ready at 0.32 s at 1 kHz, 0.37 s at 500 Hz; on its initial model A0 = B0 = 1
under the voltage limit the estimator never becomes ready in that time). The real cores are
not touched, and every cache it fills is a pure function of its key, so the loop's outputs
stay the same to the bit.
"""

import math
from typing import Any, Tuple, TypeVar

from algebraic_estimator.estimator_settings import EstimatorSettings
from algebraic_estimator.warm_up import (
    warm_up_closed_loop, WARM_UP_DURATION, WARM_UP_MOTOR, WARM_UP_NOISE)

from .settings import ControllerSettings

__all__ = ['WARM_UP_DURATION', 'WARM_UP_MOTOR', 'WARM_UP_NOISE', 'warm_up',
           'warm_up_controller', 'warm_up_loop']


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
    The motor is ``WARM_UP_MOTOR``, :math:`\ddot\theta = A V - B \dot\theta` without
    friction, with the sign of the controller's ``A0`` (the wiring it assumes), and
    ``WARM_UP_NOISE`` of encoder noise (``algebraic_estimator.warm_up.warm_up_closed_loop``).
    """
    controller = controller_settings.make_controller()
    A, B = WARM_UP_MOTOR
    return warm_up_closed_loop(estimator_settings, controller.update,
                               math.copysign(A, controller_settings.law.A0), B, sample_time)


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


_Node = TypeVar('_Node')


def warm_up_controller(controller: _Node) -> _Node:
    """Warm up (:func:`warm_up`) with the settings of a ``ControllerNode``; return it.

    For the ``controller`` executable: its estimates come from another process, so the
    copy of the estimator runs with the default settings (the controller's caches are what
    this process fills); the node is not touched.
    """
    controller_node: Any = controller
    warm_up(EstimatorSettings(), controller_node.settings)
    return controller
