"""The estimator's batched arithmetic against its plain formulation, on the same samples.

``AlgebraicEstimator(reference=True)`` computes the identifier and the slopes the plain way
(each small product on its own, the eigenvalue decomposition of the rows' noise correlation,
``lstsq``); the default batches them and solves the small systems in plain floats. Both run
here on the same recorded samples in the same process, so the comparison does not depend on
the CPU or the BLAS kernel (a stored golden file would).

The records are those of the demo's scenarios, made by the pure cores in closed loop
(motor, encoder, estimator, controller as the lock-step graph runs them), and an open-loop
record whose identification window grows for the whole run; each is replayed open loop.

Tolerances. Every decision (status, readiness, acceptance, model mismatch) must be the same
at every sample. The numbers cannot agree to the last bit: the rows combine the window's
moments with a cancellation of about 1e7 (the two formulations' normal equations differ by
up to 1e-8 relative on these records, as they do between two BLAS kernels with the plain
formulation alone), so A, B and mu agree to about 1e-9 relative, and ``ESTIMATE_RTOL``
leaves a factor of about 50 above that. The predicted deviations of the output-error stage
carry its start's rounding through a recursive filter whose innovations inflate them (1.3e-7
relative on the quantized record); they decide readiness against tolerances of a few 1e-3
relative, and ``DEVIATION_RTOL`` compares them to 1e-5 relative. On exact data the stage's
innovations are the rounding of the model itself and its deviations are that rounding's own
(40 % apart between the two paths on the noise-free record under another BLAS kernel): they
are not compared where the noise is at most ``EXACT_NOISE``. While identifying, an
estimate whose predicted deviation exceeds its value says nothing about the motor (the first
windows of a few samples are singular to rounding) and its rounding is unbounded: there the
difference is compared with the predicted deviation instead (``DEVIATION_SHARE`` of it), and
where the deviation of A or of B exceeds its value not at all. The state estimates are exact
finite impulse responses, sums of about 50 products: they agree to rounding of their inputs'
range, a few 1e-12 of the largest velocity and acceleration on the record; ``STATE_RTOL``
allows 1e-10.
"""

import math
from typing import Dict, List, Tuple

from adaptive_pd import AdaptivePD
from algebraic_estimator import AlgebraicEstimator, Estimate
from algebraic_estimator.noise import MISFIT_FLOOR
from dc_motor_sim import DCMotor, Encoder, EncoderParameters, MotorParameters
import numpy as np
import pytest

H = 1e-3
ESTIMATE_RTOL = 1e-7
DEVIATION_RTOL = 1e-5
#: Position noise (rad) at or below which a record is exact data (100 times MISFIT_FLOOR).
EXACT_NOISE = 100.0 * MISFIT_FLOOR
DEVIATION_SHARE = 1e-4
STATE_RTOL = 1e-10

Record = List[Tuple[float, float, float]]


def closed_loop_record(duration: float, noise: float = 0.0, counts: int = 0,
                       seed: int = 1) -> Record:
    """Return (t, measured position, applied voltage) of the paper's closed loop, pure cores."""
    motor = DCMotor(MotorParameters())
    encoder = Encoder(EncoderParameters(noise_std=noise, counts_per_revolution=counts,
                                        seed=seed))
    estimator = AlgebraicEstimator(sample_time=H)
    controller = AdaptivePD(a=10.0, A0=1.0, B0=1.0)
    applied = 0.0
    record = []
    for k in range(int(round(duration / H)) + 1):
        t = k * H
        measured = encoder.measure(motor.position, t)
        record.append((t, measured, applied))
        command = controller.update(t, measured, estimator.update(t, measured, applied))
        applied = motor.step(command, H)
    return record


def open_loop_record(duration: float, noise: float) -> Record:
    """Return the record of V = 5 + 2 sin(20 t) V from rest: one direction, growing windows."""
    motor = DCMotor(MotorParameters())
    encoder = Encoder(EncoderParameters(noise_std=noise, seed=0))
    record = [(0.0, encoder.measure(motor.position, 0.0), 0.0)]
    for k in range(1, int(round(duration / H)) + 1):
        applied = motor.step(5.0 + 2.0 * math.sin(20.0 * (k - 1) * H), H)
        record.append((k * H, encoder.measure(motor.position, k * H), applied))
    return record


RECORDS = {
    'paper_noise_free': lambda: closed_loop_record(1.0),
    'paper_noisy': lambda: closed_loop_record(1.5, noise=1e-3),
    'quantized': lambda: closed_loop_record(1.5, counts=2000),
    'open_loop_noisy': lambda: open_loop_record(1.0, noise=1e-3),
}
SETTINGS: Dict[str, Dict[str, object]] = {
    'default': {},
    'scale': {'misfit_policy': 'scale'},
    'output_error': {'output_error': True},
}


def replay(record: Record, reference: bool, settings: Dict[str, object]) -> List[Estimate]:
    estimator = AlgebraicEstimator(sample_time=H, reference=reference,
                                   **settings)  # type: ignore[arg-type]
    return [estimator.update(t, position, voltage) for t, position, voltage in record]


@pytest.mark.parametrize('record_name', sorted(RECORDS))
@pytest.mark.parametrize('settings_name', sorted(SETTINGS))
def test_batched_estimator_gives_the_plain_formulations_estimates(
        record_name: str, settings_name: str) -> None:
    record = RECORDS[record_name]()
    fast = replay(record, False, SETTINGS[settings_name])
    plain = replay(record, True, SETTINGS[settings_name])
    for new, old in zip(fast, plain):
        assert (new.status, new.ready, new.accepted, new.model_mismatch) == (
            old.status, old.ready, old.accepted, old.model_mismatch), f't = {old.t}'
    assert any(e.ready for e in plain), 'the record never identifies: nothing compared'
    for name in ('velocity', 'acceleration', 'position'):
        new_values = np.array([getattr(e, name) for e in fast])
        old_values = np.array([getattr(e, name) for e in plain])
        scale = float(np.max(np.abs(old_values)))
        np.testing.assert_allclose(new_values, old_values, rtol=0.0, atol=STATE_RTOL * scale,
                                   err_msg=name)
    for new, old in zip(fast, plain):
        if old.ready:
            for name in ('A', 'B', 'mu', 'c'):
                assert getattr(new, name) == pytest.approx(
                    getattr(old, name), rel=ESTIMATE_RTOL, abs=1e-300), f'{name} at t = {old.t}'
            if old.noise_std <= EXACT_NOISE:
                continue  # exact data: the deviations are the rounding's own
            for name in ('A_std', 'B_std'):
                assert getattr(new, name) == pytest.approx(
                    getattr(old, name), rel=DEVIATION_RTOL), f'{name} at t = {old.t}'
        elif old.A_std <= abs(old.A) and old.B_std <= abs(old.B):
            # Identifying, from a window that determines both A and B.
            assert abs(new.A - old.A) <= DEVIATION_SHARE * old.A_std, f'A at t = {old.t}'
            assert abs(new.B - old.B) <= DEVIATION_SHARE * old.B_std, f'B at t = {old.t}'
