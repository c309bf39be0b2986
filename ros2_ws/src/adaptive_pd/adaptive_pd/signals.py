"""What the adaptive PD law reads (the estimate, the reference) and what it reports.

Pure Python, no ROS imports: :class:`EstimateLike` is the estimator output that
:meth:`adaptive_pd.control.AdaptivePD.update` reads, :data:`ReferenceLike` the position
reference it follows, and :class:`ControllerState` the snapshot it leaves after each update
(built by :func:`snapshot`).
"""

from dataclasses import dataclass, fields
import math
from typing import Callable, Protocol, Tuple

__all__ = ['ControllerState', 'EstimateLike', 'ReferenceLike', 'snapshot']

ReferenceLike = Callable[[float], tuple[float, float]]
"""A position reference: ``t`` in s -> ``(theta*, theta*')`` in rad and rad/s."""


class EstimateLike(Protocol):
    """What :meth:`AdaptivePD.update` reads from the estimator's latest output.

    Any object with these attributes fits (a frozen dataclass, a message wrapper, ...).
    Only ``acceleration`` is not used by the law; it is part of the estimator's output. The
    law also reads, when the object has them, ``noise_std`` and ``velocity_std`` (the bands,
    the noise budget), ``position`` and ``position_std`` (``position_source``) and ``c``
    (the friction offset).
    """

    @property
    def A(self) -> float:
        """Estimated input gain A, rad/(V s^2)."""
        ...

    @property
    def B(self) -> float:
        """Estimated viscous coefficient B, 1/s."""
        ...

    @property
    def mu(self) -> float:
        """Estimated scaled Coulomb friction mu, rad/s^2."""
        ...

    @property
    def velocity(self) -> float:
        """Estimated velocity theta', rad/s."""
        ...

    @property
    def acceleration(self) -> float:
        """Estimated acceleration theta'', rad/s^2 (not used by the law)."""
        ...

    @property
    def ready(self) -> bool:
        """True once the estimator declares A, B and mu identified."""
        ...


@dataclass(frozen=True)
class ControllerState:
    """Snapshot of :class:`AdaptivePD` after the last :meth:`AdaptivePD.update`.

    Before the first update the signal fields are NaN and the voltages 0.

    Attributes
    ----------
    t : float
        Time of the last update, s.
    reference_position : float
        theta*(t), rad.
    reference_velocity : float
        theta*'(t), rad/s.
    position : float
        Position theta used in the error, rad (the measurement, or the estimate's position,
        see ``position_source``).
    velocity : float
        Velocity estimate used, rad/s (0 when none was usable, see :class:`AdaptivePD`).
    error : float
        theta* - theta, rad.
    kp : float
        Active proportional gain, V/rad (negative for a plant with A < 0).
    kv : float
        Active derivative gain, V s/rad (negative for a plant with A < 0).
    model_A : float
        A from which kp, kv were designed (sign(A) A0, or the latched identified A),
        rad/(V s^2).
    model_B : float
        B from which kp, kv were designed, 1/s.
    model_mu : float
        Latched mu used by the compensation, rad/s^2 (0 before identification).
    pd_voltage : float
        kp e + kv (theta*' - theta'), V.
    compensation_voltage : float
        Coulomb compensation added, V (0 when off).
    compensation_on : bool
        Compensation active (identified gains active and compensation enabled).
    switched : bool
        Identified gains active.
    switch_count : int
        Number of switches to identified gains since construction or reset.
    reason : str
        Why the last mode change (or refusal of a ready estimate) happened.
    voltage_unsaturated : float
        pd_voltage + compensation_voltage before the clamp, V.
    voltage : float
        Command returned, V, always finite and within +-voltage_limit.
    saturated : bool
        The clamp was active.
    held : bool
        The last update held the previous voltage instead of computing the law.
    hold_reason : str
        Why it was held ('' when not held).
    measured_position : float
        The measured position passed to the update, rad.
    plant_sign : float
        Sign of A the law is designed for: +1, or -1 once a motor that turns opposite to
        the command was seen under ``sign_policy`` 'adapt'.
    fault : str
        Reason of the latched safety fault ('' when none); the command is then 0 V.
    breakaway_voltage : float
        Breakaway boost inside ``compensation_voltage``, V (0 unless the motor is stuck
        away from the target, see :mod:`adaptive_pd.breakaway`).
    """

    t: float
    reference_position: float
    reference_velocity: float
    position: float
    velocity: float
    error: float
    kp: float
    kv: float
    model_A: float
    model_B: float
    model_mu: float
    pd_voltage: float
    compensation_voltage: float
    compensation_on: bool
    switched: bool
    switch_count: int
    reason: str
    voltage_unsaturated: float
    voltage: float
    saturated: bool
    held: bool
    hold_reason: str
    measured_position: float = math.nan
    plant_sign: float = 1.0
    fault: str = ''
    breakaway_voltage: float = 0.0


def snapshot(values: Tuple[object, ...]) -> ControllerState:
    """Return ``ControllerState(*values)``.

    The same object, built without the frozen dataclass's __init__, which sets each of its
    fields through object.__setattr__ and costs more than the whole control law.
    """
    state = object.__new__(ControllerState)
    state.__dict__.update(zip(_STATE_FIELDS, values, strict=True))
    return state


_STATE_FIELDS = tuple(field.name for field in fields(ControllerState))
