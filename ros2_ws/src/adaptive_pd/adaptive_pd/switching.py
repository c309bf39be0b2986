"""The switch rules of the adaptive PD law (s1 in Fig. 2 of the paper), as pure functions.

Pure Python (``math`` and :mod:`adaptive_pd.law`), no ROS imports.
:class:`adaptive_pd.control.AdaptivePD` holds the latched model and calls these:
:func:`identified_model` gives the gains and the compensation that an identified A, B, mu
give (or why they give none), :func:`refines` whether a later ready estimate refines the
latched model within ``refine_tolerance``.
"""

import math
from typing import Tuple, Union

from .law import pole_placement_gains

__all__ = ['identified_model', 'refines']


def identified_model(a: float, sign: float, A: float, B: float,
                     mu: float) -> Union[Tuple[float, float, float, float], str]:
    """Return the gains and the compensation scale of an identified model, or a refusal.

    Parameters
    ----------
    a : float
        Closed-loop double pole at -a, 1/s.
    sign : float
        Sign of A the law is designed for, +1 or -1.
    A : float
        Identified input gain, rad/(V s^2).
    B : float
        Identified viscous coefficient, 1/s.
    mu : float
        Identified Coulomb friction, rad/s^2.

    Returns
    -------
    tuple of float, or str
        ``(kp, kv, model_mu, scale)``: kp in V/rad, kv in V s/rad, mu clipped to >= 0 in
        rad/s^2 and the compensation scale mu/|A| in V; or, when the model gives no
        valid law, why (for the controller's ``reason``).
    """
    if A * sign < 0.0:
        return f'A = {A!r} rad/(V s^2) has the other sign than the plant'
    try:
        kp, kv = pole_placement_gains(a, abs(A), B)
    except ValueError as error:
        return str(error)
    model_mu = max(mu, 0.0)
    scale = model_mu / abs(A)
    if not math.isfinite(scale):
        return f'compensation mu/A = {scale!r} V is non-finite (mu = {mu!r}, A = {A!r})'
    return kp, kv, model_mu, scale


def refines(tolerance: float, latched: Tuple[float, float, float, float], A: float,
            B: float, mu: float, offset: float) -> bool:
    """Whether a ready estimate is a refinement of the latched model.

    Parameters
    ----------
    tolerance : float
        ``refine_tolerance``, relative; 0 or less: never.
    latched : tuple of float
        The latched (A, B, mu, c): rad/(V s^2), 1/s, rad/s^2, rad/s^2.
    A, B, mu, offset : float
        The estimate's A, B, mu and c, in the same units.

    Returns
    -------
    bool
        True if the estimate differs from the latched model and each of A, B, mu is within
        ``tolerance`` of its latched value, c within ``tolerance`` times the larger of
        |c| and mu latched.
    """
    if tolerance <= 0.0:
        return False
    old_A, old_B, old_mu, old_c = latched
    model_mu = 0.0 if 0.0 > mu else mu  # max(mu, 0.0), as a comparison (see clip)
    if A == old_A and B == old_B and model_mu == old_mu and offset == old_c:
        return False
    return (abs(A - old_A) <= tolerance * abs(old_A)
            and abs(B - old_B) <= tolerance * abs(old_B)
            and abs(model_mu - old_mu) <= tolerance * abs(old_mu)
            and abs(offset - old_c) <= tolerance * max(abs(old_c), old_mu))
