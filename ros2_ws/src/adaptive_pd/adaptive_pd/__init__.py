"""Adaptive pole-placement PD position control with Coulomb friction compensation.

The pure control law (no ROS imports): :class:`AdaptivePD`, its parameters and state, and the
reference :class:`BezierReference`. The rclpy node lives in ``adaptive_pd.node``.
"""

from .control import AdaptivePD
from .control_parameters import AdaptivePDParameters
from .fault import Fault
from .law import compensation_sign, pole_placement_gains
from .reference import BezierReference
from .safety import SafetyMonitor
from .safety_settings import SafetySettings
from .signals import ControllerState, EstimateLike, ReferenceLike

__all__ = [
    'AdaptivePD',
    'AdaptivePDParameters',
    'BezierReference',
    'ControllerState',
    'EstimateLike',
    'Fault',
    'ReferenceLike',
    'SafetyMonitor',
    'SafetySettings',
    'compensation_sign',
    'pole_placement_gains',
]
