"""A recording of a motor as arrays: the validated :class:`Record` and its checks.

A recording is a uniformly sampled sequence of (time, position, voltage), held as a
:class:`Record`: integer stamps [ns], positions and voltages. Units are the recording's own
(rad for our bags, m for EMPS): nothing here assumes radians. ``dc_motor_bringup.recording``
reads it from a bag, ``dc_motor_bringup.recording_files`` from a MAT or CSV file.

The voltage convention
----------------------
``Record.voltage[k]`` is the voltage held over the interval (t_{k-1}, t_k] that ends at the
sample's time t_k. It is what motor_sim publishes on ``applied_voltage`` with stamp t_k
(0 V for its first sample), and what the estimator pairs with the ``encoder`` sample of the
same stamp (``AlgebraicEstimator.update(t_k, position_k, voltage_k)``).

A MAT or CSV file of a real drive records at sample k the command the controller issued at
t_k, which the drive then holds until t_{k+1} (zero-order hold). With the default
``voltage_timing='command'`` the voltage over the interval that ends at t_k is therefore the
command recorded at sample k - 1: ``voltage[k] = command[k - 1]``. Nothing is known about the
interval before the first sample; ``voltage[0]`` is 0 V, as motor_sim's first sample (the
estimator never uses the voltage of the first sample of a record: it only starts its
integrals there). The last command, held after the last sample, is not used.
``voltage_timing='applied'`` takes the column as it is, for a file whose value at t_k is
already the voltage over the interval that ends at t_k (an export of ``applied_voltage``).
A bag's ``applied_voltage`` is always taken as it is.

Validation
----------
Every sample must be finite, time must increase strictly, and the sampling must be uniform:
each step within ``tolerance`` (relative, default 1e-3) of the median step, and each time
within ``tolerance`` steps of the uniform grid t_0 + k h (so that a record whose rate drifts
is refused too). A gap (missing samples), a repeated or reversed time, a NaN: a
:class:`RecordError` that names the sample. The stamps are the recording's times rounded to
the nanosecond (sim time: a recording may not start before t = 0); ``sample_time`` is the
mean step rounded to the nanosecond. The EMPS files pass: their times deviate from the 1 ms
grid by at most 3.2e-5 of a step (the rounding of the stored times).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Any, Dict, Iterator, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import NDArray

__all__ = [
    'DEFAULT_TOLERANCE', 'FloatArray', 'IntArray', 'VOLTAGE_TIMINGS', 'Record', 'RecordError',
    'check_finite', 'check_uniform', 'validated_record']

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Largest relative deviation of a step from the median step, and of a time from the uniform
#: grid (in steps), that still counts as uniform sampling.
DEFAULT_TOLERANCE = 1e-3
#: Meanings of a file's voltage column (module docstring): ``command`` is held from t_k to
#: t_{k+1}; ``applied`` is the voltage over (t_{k-1}, t_k].
VOLTAGE_TIMINGS = ('command', 'applied')
_NS_PER_S = 1_000_000_000


class RecordError(ValueError):
    """A recording that cannot be used as it is (the message says which sample and why)."""


@dataclass(frozen=True, eq=False)
class Record:
    """A validated, uniformly sampled recording (see the module docstring).

    Attributes
    ----------
    stamps_ns : numpy.ndarray of int64
        Sample times t_k [ns], >= 0, strictly increasing, uniform within the tolerance.
    position : numpy.ndarray of float64
        Measured position at t_k, in the recording's unit (rad, m, ...).
    voltage : numpy.ndarray of float64
        Voltage held over the interval (t_{k-1}, t_k] that ends at t_k [V]; voltage[0] is
        what the source says (0 V for a file read with ``voltage_timing='command'``).
    sample_time : float
        Step h [s]: the mean step rounded to the nanosecond.
    source : str
        Where it was read from.
    info : dict
        How it was read (format, variable names, voltage timing, tolerance); JSON-ready.
    """

    stamps_ns: IntArray
    position: FloatArray
    voltage: FloatArray
    sample_time: float
    source: str = ''
    info: Dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        """Check that the arrays are one-dimensional and of the same length (>= 2)."""
        lengths = {len(self.stamps_ns), len(self.position), len(self.voltage)}
        if len(lengths) != 1 or len(self.stamps_ns) < 2:
            raise RecordError(f'a record needs >= 2 samples with a time, a position and a '
                              f'voltage each, got lengths {sorted(lengths)}')

    def __len__(self) -> int:
        return len(self.stamps_ns)

    @property
    def t(self) -> FloatArray:
        """Sample times [s] (stamp / 1e9, as the estimator node computes them)."""
        return np.array([int(stamp) / _NS_PER_S for stamp in self.stamps_ns])

    @property
    def duration(self) -> float:
        """Time from the first to the last sample [s]."""
        return int(self.stamps_ns[-1] - self.stamps_ns[0]) / _NS_PER_S

    def samples(self) -> Iterator[Tuple[float, float, float]]:
        """(t [s], position, voltage over the interval ending at t [V]) of each sample.

        Exactly what the estimator node passes to ``AlgebraicEstimator.update`` for the
        encoder and applied_voltage messages of a bag written by ``write_bag``.
        """
        for stamp, position, voltage in zip(self.stamps_ns.tolist(), self.position.tolist(),
                                            self.voltage.tolist()):
            yield stamp / _NS_PER_S, position, voltage

    def piece(self, start_s: Optional[float] = None,
              duration_s: Optional[float] = None) -> 'Record':
        """Return the samples with start <= t <= start + duration [s] (the record's clock).

        Raises
        ------
        RecordError
            If fewer than two samples remain.
        """
        t = self.stamps_ns / _NS_PER_S
        start = float(t[0]) if start_s is None else float(start_s)
        keep = t >= start - 0.5 * self.sample_time
        if duration_s is not None:
            keep &= t <= start + float(duration_s) + 0.5 * self.sample_time
        if int(np.count_nonzero(keep)) < 2:
            raise RecordError(f'{self.source}: fewer than two samples between t = {start:g} s '
                              f'and {duration_s} s later (record: {t[0]:g} to {t[-1]:g} s)')
        info = dict(self.info, start=start, duration=duration_s)
        return replace(self, stamps_ns=self.stamps_ns[keep], position=self.position[keep],
                       voltage=self.voltage[keep], info=info)

    def summary(self) -> Dict[str, Any]:
        """Return the samples, step, time span and ranges, JSON-ready."""
        return {
            'source': self.source, 'samples': len(self), 'sample_time': self.sample_time,
            'start': int(self.stamps_ns[0]) / _NS_PER_S,
            'end': int(self.stamps_ns[-1]) / _NS_PER_S, 'duration': self.duration,
            'position_range': [float(np.min(self.position)), float(np.max(self.position))],
            'voltage_range': [float(np.min(self.voltage)), float(np.max(self.voltage))],
            **{key: value for key, value in self.info.items() if key != 'source'}}


# Validation -----------------------------------------------------------------------------


def check_finite(source: str, names: Sequence[str], arrays: Sequence[FloatArray],
                 t: FloatArray) -> None:
    """Raise a :class:`RecordError` naming the first non-finite sample of ``arrays``.

    ``names`` name the arrays in the message, ``t`` [s] gives the sample's time.
    """
    for name, values in zip(names, arrays):
        bad = np.flatnonzero(~np.isfinite(values))
        if len(bad):
            k = int(bad[0])
            when = f' (t = {float(t[k])!r} s)' if math.isfinite(t[k]) else ''
            raise RecordError(f'{source}: sample {k}{when}: {name} = {float(values[k])!r} is not '
                              f'finite ({len(bad)} such sample(s)); a record must be finite')


def check_uniform(t: FloatArray, tolerance: float = DEFAULT_TOLERANCE,
                  source: str = 'record') -> float:
    """Check that the times ``t`` [s] increase uniformly; return the mean step [s].

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s], finite, at least two.
    tolerance : float
        Largest relative deviation of a step from the median step, and of a time from the
        grid t_0 + k h, in steps (dimensionless, in (0, 0.5)).
    source : str
        Named in the messages.

    Returns
    -------
    float
        The mean step (t[-1] - t[0]) / (n - 1) [s].

    Raises
    ------
    RecordError
        Naming the first sample whose time does not increase, whose step differs from the
        median step (a gap, a repeated sample, jitter), or that is off the grid.
    """
    if not 0.0 < tolerance < 0.5:
        raise ValueError(f'tolerance = {tolerance!r} is out of range: must be in (0, 0.5)')
    steps = np.diff(t)
    not_increasing = np.flatnonzero(steps <= 0.0)
    if len(not_increasing):
        k = int(not_increasing[0]) + 1
        raise RecordError(f'{source}: sample {k}: time {float(t[k])!r} s is not after the '
                          f"previous sample's {float(t[k - 1])!r} s; time must increase "
                          'strictly (sort the '
                          'record and drop repeated samples)')
    median = float(np.median(steps))
    off = np.flatnonzero(np.abs(steps - median) > tolerance * median)
    if len(off):
        k = int(off[0]) + 1
        step = float(steps[k - 1])
        ratio = step / median
        what = (f'about {round(ratio) - 1} sample(s) missing (a gap)'
                if ratio > 1.5 else 'non-uniform sampling')
        raise RecordError(
            f'{source}: sample {k} (t = {float(t[k])!r} s): the step from the previous sample is '
            f'{step!r} s, {ratio:.6g} times the median step {median!r} s: {what}. Only '
            f'uniformly sampled records are accepted (tolerance {tolerance:g} of a step); cut '
            'the record at the gap or resample it')
    mean = float(t[-1] - t[0]) / (len(t) - 1)
    grid = t[0] + mean * np.arange(len(t))
    drift = np.abs(t - grid)
    worst = int(np.argmax(drift))
    if drift[worst] > tolerance * mean:
        raise RecordError(
            f'{source}: sample {worst} (t = {float(t[worst])!r} s) is '
            f'{drift[worst] / mean:.3g} steps '
            f'off the uniform grid t_0 + k h (h = {mean!r} s): the sampling rate drifts; '
            f'tolerance {tolerance:g} of a step')
    return mean


def validated_record(source: str, t: FloatArray, position: FloatArray, voltage: FloatArray,
                     tolerance: float, info: Dict[str, Any],
                     stamps_ns: Optional[IntArray] = None) -> Record:
    """Build a Record from times [s], positions and voltages after every check."""
    t = np.asarray(t, dtype=np.float64)
    if len(t) < 2:
        raise RecordError(f'{source}: {len(t)} sample(s); a record needs at least two')
    check_finite(source, ('time', 'position', 'voltage'), (t, position, voltage), t)
    step = check_uniform(t, tolerance, source)
    if t[0] < 0.0:
        raise RecordError(f'{source}: starts at t = {float(t[0])!r} s; stamps in sim time '
                          'cannot be '
                          "negative (shift the record's time to start at t >= 0)")
    if stamps_ns is None:
        stamps_ns = np.array([round(float(value) * _NS_PER_S) for value in t], dtype=np.int64)
    sample_time = round(step * _NS_PER_S) / _NS_PER_S
    if sample_time <= 0.0:
        raise RecordError(f'{source}: the step {step!r} s is below a nanosecond')
    info = dict(info, tolerance=tolerance)
    return Record(stamps_ns=np.asarray(stamps_ns, dtype=np.int64),
                  position=np.asarray(position, dtype=np.float64),
                  voltage=np.asarray(voltage, dtype=np.float64), sample_time=sample_time,
                  source=source, info=info)
