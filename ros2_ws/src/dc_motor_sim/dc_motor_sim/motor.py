"""DC motor with a saturating servo-amplifier and Coulomb friction with stiction.

This is the pure core of the simulator: it imports the standard library and the pure modules
of this package and of ``dc_motor_common``, never ROS. The node in ``dc_motor_sim.node`` adapts
it to topics and parameters. The parameters are in :mod:`dc_motor_sim.plant_parameters`, the
encoder in :mod:`dc_motor_sim.encoder`.

Model
-----
The motor of Mamani, Becedas and Feliu-Batlle, "On-Line Fast Algebraic Parameter and State
Estimation for a DC Motor", eq. (4) with the Coulomb term of section 2.3::

    theta'' = A V - B theta' - mu sign(theta')

with ``theta`` the position of the output of the gear [rad], ``V`` the voltage that the
servo-amplifier applies [V], ``A = k / (n J)`` [rad/(s^2 V)], ``B = nu / J`` [1/s] and
``mu = Gamma_c / (n J)`` [rad/s^2] (eqs. (1)-(4)). The values of Table 1 of the paper are the
defaults: A = 61.13, B = 15.15, mu = 34.74, k = 0.21 N m/V, n = 50. The amplifier accepts
commands in [-10, 10] V (section 4) and clamps anything outside that range.

Integration
-----------
The command is held constant over a step (zero-order hold) and the step is integrated exactly
by :func:`dc_motor_common.hybrid_motion.held_step` (its module docstring derives it): the motion
between events is the closed-form solution of ``v' = a - B v``, a stop inside a step is
located exactly and the step is split there.

Stiction
--------
At rest (velocity exactly zero) the motor stays at rest, with its position unchanged, as long
as the drive does not exceed the friction, ``|A V| <= mu``; otherwise it breaks away in the
direction of ``A V``. A held step contains at most one zero crossing: either the motor stops
and sticks, or it stops and reverses once. Several crossings need several steps (a changing
command or a changed load).

Off the paper's model
---------------------
``PlantOptions`` turns on departures from eq. (4) that every real drive has; all are off by
default, and then the motor runs the code above unchanged. With ``d`` the drive acceleration
(``A V`` or its lagged value, plus the offset ``c``)::

    theta'' = d - B theta' - mu_s(theta') sign(theta')
    mu_+ = mu (1 + alpha),  mu_- = mu (1 - alpha)      Coulomb friction, moving + / -
    at rest: stays while -r mu_- <= d <= r mu_+, else breaks away   (r >= 1: breakaway)

- **Offset** ``c`` [rad/s^2]: a constant load torque over n J (a weight, a spring preload).
- **Asymmetric Coulomb friction** ``alpha``: ``mu`` stays the mean of the two directions.
- **Breakaway (static) friction** ``r mu_+-``: at rest the motor stays until the drive
  exceeds it; once moving, Coulomb friction applies. With ``r = 1`` this is the stiction
  rule above.
- **Command delay** of ``n`` steps: the amplifier applies each command ``n`` steps late (0 V
  before the first), while ``step`` still reports the command it was given, as a real drive
  reports its set point.
- **Electrical lag** ``tau_e = L / R`` [s]: the torque follows the voltage through a first
  order lag, ``tau_e u' = A V - u`` and ``d = u + c``.

The lag is integrated exactly too, events included (:mod:`dc_motor_sim.lag`).
"""

from __future__ import annotations

import collections
import math
from typing import Deque, Optional

from dc_motor_common.hybrid_motion import held_step

from .lag import lagged_step
from .plant_parameters import MotorParameters, PlantOptions

__all__ = ['DCMotor']


class DCMotor:
    """The DC motor of the paper driven through its servo-amplifier, integrated exactly.

    Parameters
    ----------
    params : MotorParameters
        Motor and amplifier parameters.
    position : float
        Initial position of the output [rad], finite.
    velocity : float
        Initial velocity of the output [rad/s], finite.
    options : PlantOptions
        Departures from the paper's model (electrical lag, command delay, breakaway and
        asymmetric friction, offset); none by default.

    Raises
    ------
    TypeError
        If ``params`` is not a MotorParameters or ``options`` not a PlantOptions.
    ValueError
        If ``position`` or ``velocity`` is not finite.

    Notes
    -----
    Implements eq. (4) of the paper, theta'' + B theta' + mu sign(theta') = A V, with V the
    saturated command, and integrates each step exactly (:mod:`dc_motor_common.hybrid_motion`,
    with an electrical lag :mod:`dc_motor_sim.lag`).

    Departures from the paper:

    - The paper defines sign() only for nonzero velocity and gives no model of friction at
      rest (it only notes chattering near zero velocity, eq. (40)). Here the motor sticks:
      at zero velocity it stays exactly at rest while |A V| <= mu, and breaks away in the
      direction of A V otherwise. So a motor decelerating to rest stops exactly, without
      chattering or creeping.
    - The amplifier saturation of section 4 is part of the model: commands are clamped to
      [-voltage_limit, voltage_limit].
    - ``options`` adds what eq. (4) leaves out of a real drive (module docstring).
    """

    def __init__(self, params: MotorParameters = MotorParameters(), position: float = 0.0,
                 velocity: float = 0.0, options: PlantOptions = PlantOptions()) -> None:
        if not isinstance(options, PlantOptions):
            raise TypeError(f'options must be a PlantOptions, got {type(options).__name__}')
        self._options = options
        self._offset = options.offset
        self._lag_rate = (1.0 / options.electrical_lag if options.electrical_lag > 0.0
                          else 0.0)
        self._position = 0.0
        self._velocity = 0.0
        self._drive = 0.0
        self._acting_voltage = 0.0
        self._queue: Optional[Deque[float]] = None
        self.set_parameters(params)
        self.reset(position, velocity)

    @property
    def params(self) -> MotorParameters:
        """Parameters in use (read only; change them with ``set_parameters``)."""
        return self._params

    @property
    def options(self) -> PlantOptions:
        """Departures from the paper's model in use (read only)."""
        return self._options

    @property
    def position(self) -> float:
        """Position of the output of the gear [rad]."""
        return self._position

    @property
    def velocity(self) -> float:
        """Velocity of the output of the gear [rad/s]; exactly 0.0 when the motor is stuck."""
        return self._velocity

    @property
    def drive(self) -> float:
        """Drive acceleration u of the torque now, without the offset [rad/s^2].

        A times the voltage that acted over the last step; with an electrical lag, its
        lagged value (the state u of the module docstring, 0 at a reset).
        """
        if self._lag_rate > 0.0:
            return self._drive
        return self._gain * self._acting_voltage

    @property
    def acting_voltage(self) -> float:
        """Voltage that acted on the motor over the last step [V] (the delayed command)."""
        return self._acting_voltage

    def set_parameters(self, params: MotorParameters) -> None:
        """Replace the parameters, e.g. for a change of load; the state is kept.

        Parameters
        ----------
        params : MotorParameters
            New parameters; they take effect at the next call of ``step``.

        Raises
        ------
        TypeError
            If ``params`` is not a MotorParameters.
        """
        if not isinstance(params, MotorParameters):
            raise TypeError(f'params must be a MotorParameters, got {type(params).__name__}')
        self._params = params
        options = self._options
        # Cached as plain attributes: step() runs at 1 kHz in a Python loop.
        self._gain = params.A
        self._viscous_rate = params.B
        self._voltage_limit = params.voltage_limit
        self._friction_forward = params.mu * (1.0 + options.friction_asymmetry)
        self._friction_backward = params.mu * (1.0 - options.friction_asymmetry)
        self._breakaway_forward = options.breakaway_ratio * self._friction_forward
        self._breakaway_backward = options.breakaway_ratio * self._friction_backward

    def reset(self, position: float = 0.0, velocity: float = 0.0) -> None:
        """Set the state; the lagged torque and the delayed commands start from 0.

        Parameters
        ----------
        position : float
            Position of the output [rad], finite.
        velocity : float
            Velocity of the output [rad/s], finite. Exactly 0.0 puts the motor at rest, where
            the stiction rule applies.

        Raises
        ------
        ValueError
            If ``position`` or ``velocity`` is not finite.
        """
        if not math.isfinite(position):
            raise ValueError(f'position must be finite [rad], got {position!r}')
        if not math.isfinite(velocity):
            raise ValueError(f'velocity must be finite [rad/s], got {velocity!r}')
        # Adding 0.0 turns -0.0 into 0.0.
        self._position = float(position) + 0.0
        self._velocity = float(velocity) + 0.0
        self._drive = 0.0
        self._acting_voltage = 0.0
        delay = self._options.command_delay
        self._queue = collections.deque([0.0] * delay) if delay else None

    def saturate(self, voltage: float) -> float:
        """Voltage that the amplifier applies for a command.

        Parameters
        ----------
        voltage : float
            Commanded voltage [V].

        Returns
        -------
        float
            ``voltage`` clamped to [-voltage_limit, voltage_limit] [V].

        Raises
        ------
        ValueError
            If ``voltage`` is NaN or infinite.
        """
        if not math.isfinite(voltage):
            raise ValueError(f'voltage must be finite [V], got {voltage!r}')
        limit = self._voltage_limit
        if voltage > limit:
            return limit
        if voltage < -limit:
            return -limit
        return float(voltage)

    def acceleration(self, voltage: float) -> float:
        """Acceleration of the output now, with ``voltage`` acting on the motor.

        Parameters
        ----------
        voltage : float
            Voltage acting on the motor now [V]; it is saturated first. With an electrical
            lag the torque is the state ``drive`` and the voltage only enters through it, so
            the value does not depend on ``voltage``.

        Returns
        -------
        float
            theta'' [rad/s^2] with ``d = A V + c`` (or ``u + c`` with a lag): d - B theta' -
            mu_s sign(theta') when moving; at rest, 0.0 while -r mu_- <= d <= r mu_+ (stuck)
            and d - mu_s sign(d) otherwise (breaking away).

        Raises
        ------
        ValueError
            If ``voltage`` is NaN or infinite.
        """
        applied = self.saturate(voltage)
        drive = self._drive if self._lag_rate > 0.0 else self._gain * applied
        if self._offset:
            drive += self._offset
        velocity = self._velocity
        if velocity == 0.0:
            if -self._breakaway_backward <= drive <= self._breakaway_forward:
                return 0.0
            direction = math.copysign(1.0, drive)
        else:
            direction = math.copysign(1.0, velocity)
        friction = self._friction_forward if direction > 0.0 else self._friction_backward
        return drive - self._viscous_rate * velocity - friction * direction

    def step(self, voltage: float, dt: float) -> float:
        """Hold a command for ``dt`` seconds and advance the state exactly.

        Parameters
        ----------
        voltage : float
            Commanded voltage [V], held constant over the step; it is saturated first. With a
            command delay of n steps, the command of n steps before acts instead.
        dt : float
            Duration of the step [s], finite and > 0.

        Returns
        -------
        float
            Voltage the amplifier reports, ``saturate(voltage)`` [V]: the one applied,
            unless a command delay makes ``acting_voltage`` another one.

        Raises
        ------
        ValueError
            If ``voltage`` is not finite, or ``dt`` is not finite and > 0. The state is left
            unchanged.

        Notes
        -----
        The result does not depend on how a held command is split into steps, up to rounding
        (with a command delay, splitting a step shifts the delayed commands). A zero crossing
        of the velocity, and with an electrical lag a breakaway, inside the step is located
        exactly (:mod:`dc_motor_common.hybrid_motion`, :mod:`dc_motor_sim.lag`).
        """
        applied = self.saturate(voltage)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be finite and > 0 [s], got {dt!r}')
        acting = applied
        queue = self._queue
        if queue is not None:
            queue.append(applied)
            acting = queue.popleft()
        self._acting_voltage = acting
        if self._lag_rate > 0.0:
            self._position, self._velocity, self._drive = lagged_step(
                self._position, self._velocity, self._drive, self._gain * acting, dt,
                self._lag_rate, self._viscous_rate, self._offset, self._friction_forward,
                self._friction_backward, self._breakaway_forward, self._breakaway_backward)
            return applied
        drive = self._gain * acting
        if self._offset:
            drive += self._offset
        self._position, self._velocity = held_step(
            self._position, self._velocity, drive, self._viscous_rate, dt,
            self._friction_forward, self._friction_backward, self._breakaway_forward,
            self._breakaway_backward)
        return applied
