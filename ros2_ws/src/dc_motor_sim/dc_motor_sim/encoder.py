"""The position sensor of the simulator: quantization to the encoder's counts, then noise.

Pure Python (the standard library and numpy's generator), no ROS imports. The noise sequence
is numpy's ``Generator(PCG64(seed))``, reproducible bit for bit.
"""

import math
from typing import Optional

from numpy.random import Generator, PCG64

from .plant_parameters import EncoderParameters

__all__ = ['Encoder']

# Beyond this many counts [dimensionless] the quantization step is below the float spacing of
# the position, so rounding to a count would only add error.
_MAX_EXACT_COUNTS = 2.0 ** 52


class Encoder:
    """Position sensor: quantization to the encoder resolution, then Gaussian noise.

    Parameters
    ----------
    params : EncoderParameters
        Resolution, gear ratio, noise level and seed.

    Raises
    ------
    TypeError
        If ``params`` is not an EncoderParameters.

    Notes
    -----
    Section 4 of the paper corrupts the measured position with zero-mean noise of standard
    deviation 1e-3 and does not model quantization; quantization is an addition here
    (counts_per_revolution = 0 turns it off). ``frozen_from`` injects a dead encoder.
    """

    def __init__(self, params: EncoderParameters = EncoderParameters()) -> None:
        if not isinstance(params, EncoderParameters):
            raise TypeError(
                f'params must be an EncoderParameters, got {type(params).__name__}')
        self._params = params
        self._resolution = params.resolution
        self._noise_std = params.noise_std
        self._rng = Generator(PCG64(params.seed))
        self._frozen_from = params.frozen_from
        self._last_reading: Optional[float] = None
        self._frozen = False

    @property
    def params(self) -> EncoderParameters:
        """Parameters in use (read only)."""
        return self._params

    def measure(self, position: float, time: Optional[float] = None) -> float:
        """Return the reading of the encoder for a true position.

        Parameters
        ----------
        position : float
            True position of the output [rad], finite.
        time : float, optional
            Time of the reading [s]; needed only when ``frozen_from`` is finite. From the
            first reading at ``time >= frozen_from`` on, every reading repeats the last one
            before it (the first reading itself if there was none before), whatever the
            position: a dead encoder. No noise is drawn while frozen.

        Returns
        -------
        float
            ``round(position / r) * r + noise_std * z`` [rad], with ``r`` the resolution
            (no quantization if ideal), ``round`` rounding half to even like ``numpy.round``,
            and ``z`` the next ``standard_normal()`` draw of ``Generator(PCG64(seed))``. No
            number is drawn when ``noise_std`` is 0. The sequence is reproducible bit for bit.

        Raises
        ------
        ValueError
            If ``position`` is NaN or infinite, or ``frozen_from`` is finite and ``time`` is
            not given or is NaN.
        """
        if not math.isfinite(position):
            raise ValueError(f'position must be finite [rad], got {position!r}')
        if self._frozen_from < math.inf:
            if time is None or math.isnan(time):
                raise ValueError(
                    f'time must be given [s] for an encoder frozen from '
                    f'{self._frozen_from:g} s, got {time!r}')
            if self._frozen or time >= self._frozen_from:
                self._frozen = True
                if self._last_reading is not None:
                    return self._last_reading
        resolution = self._resolution
        reading = float(position)
        if resolution > 0.0:
            counts = reading / resolution
            if abs(counts) < _MAX_EXACT_COUNTS:
                reading = round(counts) * resolution
        if self._noise_std > 0.0:
            reading += self._noise_std * float(self._rng.standard_normal())
        self._last_reading = reading
        return reading

    def reset(self) -> None:
        """Re-seed the noise generator and thaw a frozen encoder: the sequence starts again."""
        self._rng = Generator(PCG64(self._params.seed))
        self._last_reading = None
        self._frozen = False
