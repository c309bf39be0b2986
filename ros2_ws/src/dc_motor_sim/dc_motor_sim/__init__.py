"""Simulated DC motor of Mamani, Becedas and Feliu-Batlle, with amplifier and encoder.

The package root exports the pure core only (numpy and the standard library); importing it
never imports rclpy. The ROS node lives in ``dc_motor_sim.node``.
"""

from dc_motor_sim.encoder import Encoder
from dc_motor_sim.motor import DCMotor
from dc_motor_sim.plant_parameters import EncoderParameters, MotorParameters, PlantOptions

__all__ = ['DCMotor', 'Encoder', 'EncoderParameters', 'MotorParameters', 'PlantOptions']
