"""On-line algebraic identification of a DC motor (Mamani, Becedas, Feliu-Batlle).

The pure core (no ROS): :class:`AlgebraicEstimator` and its settings and estimates, and
:class:`StampedEstimator`, which takes the sample period from the stamps. The ROS
node lives in :mod:`algebraic_estimator.node` and is not imported here.
"""

from .estimator import (
    AlgebraicEstimator, Estimate, EstimatorSettings, INITIAL_STATE_MODELS, STATE_METHODS,
    UNKNOWN_STD)
from .identifier import ParameterIdentifier
from .numerical import NumericalDifferentiator
from .sample_period import SamplePeriod
from .stamped import StampedEstimator
from .states import design_filters, StateObserver
from .window_solution import IdentifierSolution

__all__ = [
    'AlgebraicEstimator',
    'Estimate',
    'EstimatorSettings',
    'IdentifierSolution',
    'INITIAL_STATE_MODELS',
    'NumericalDifferentiator',
    'ParameterIdentifier',
    'SamplePeriod',
    'STATE_METHODS',
    'StampedEstimator',
    'StateObserver',
    'UNKNOWN_STD',
    'design_filters',
]
