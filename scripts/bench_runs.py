"""The estimator benchmarks' runs: the data sets and the figures measured on each.

:func:`evaluate` simulates one :class:`Case` (open loop, or the closed loop of the pure cores),
runs the algebraic estimator and every peer (:mod:`peers`) on the same record, and returns its
figures: settle times, errors at the check times, the Cramer-Rao bound, state errors.
``scripts/bench.py`` says what is measured and why.
"""

from dataclasses import dataclass
import math
import time
from typing import Callable, Dict, List, Optional, Tuple

from adaptive_pd import AdaptivePD
from algebraic_estimator import AlgebraicEstimator
import closed_loop_bound
from dc_motor_sim import DCMotor, Encoder, EncoderParameters, MotorParameters
import numpy as np
import peers

H = 1e-3
MOTORS = {
    'paper': MotorParameters(),
    'slow': MotorParameters(A=12.0, B=3.0, mu=4.0),
    'fast': MotorParameters(A=250.0, B=40.0, mu=80.0),
}
CHECK_TIMES = (0.02, 0.1, 0.2, 0.4, 1.0)
LOOPS = ('open', 'closed')
#: The peers' settings, the same on every motor and in both loops (see peers.py for why).
SVF_CUTOFF = peers.SVF_CUTOFF
SVF_FORGETTING = peers.SVF_FORGETTING
#: The estimator's state window once identified, samples (0.05 s at 1 kHz, 50 intervals).
STATE_WINDOW_SAMPLES = 51
#: Savitzky-Golay polynomial degrees tried; the best one on each run is reported (an oracle
#: choice that favours the peer).
SAVGOL_ORDERS = (2, 3, 4, 5)
#: Measurement deviation the EKF is given for an ideal sensor, rad: far below the
#: 2000-count encoder's 1.8e-5 rad (a count over sqrt(12)) and far above the float spacing
#: of positions of a few rad (1e-15), so the filter takes noise-free data as nearly exact
#: without its covariance update losing accuracy to rounding.
IDEAL_SENSOR_STD = 1e-9


def exciting(t: float) -> float:
    """Return the open-loop input, V."""
    return 5.0 + 2.0 * math.sin(20.0 * t)


@dataclass(frozen=True)
class Case:
    """One data set."""

    motor: str
    noise: float
    counts: int
    seed: int
    loop: str = 'open'

    @property
    def data(self) -> str:
        """Return the kind of measurement as the tables name it."""
        if self.noise:
            return f'noise {self.noise:g} rad'
        if self.counts:
            return f'{self.counts} counts/rev'
        return 'noise-free'


Record = Dict[str, np.ndarray]


# -- data ---------------------------------------------------------------------------------


def _encoder(case: Case) -> Encoder:
    return Encoder(EncoderParameters(counts_per_revolution=case.counts, noise_std=case.noise,
                                     seed=case.seed))


def simulate(case: Case, duration: float,
             law: Callable[[float], float] = exciting) -> Record:
    """Return one open-loop run: t, measured position, applied voltage, true states."""
    motor = DCMotor(MOTORS[case.motor])
    encoder = _encoder(case)
    n = int(round(duration / H))
    out = {key: np.zeros(n + 1)
           for key in ('t', 'position', 'voltage', 'velocity', 'acceleration')}
    out['position'][0] = encoder.measure(0.0)
    for k in range(1, n + 1):
        applied = motor.step(law((k - 1) * H), H)
        out['voltage'][k] = applied
        out['t'][k] = k * H
        out['position'][k] = encoder.measure(motor.position)
        out['velocity'][k] = motor.velocity
        # From the left: under the voltage held over the interval that ends at t_k.
        out['acceleration'][k] = motor.acceleration(applied)
    return out


def closed_loop(case: Case, duration: float) -> Tuple[Record, Record]:
    """Run the paper's closed loop; return the record and the in-loop estimator's outputs.

    The estimator in the loop is the one benchmarked: it gets exactly the record (the
    voltage applied over the interval that ends at each sample), so running a fresh
    estimator on the record afterwards would give the same outputs.
    """
    motor = DCMotor(MOTORS[case.motor])
    encoder = _encoder(case)
    estimator = AlgebraicEstimator(sample_time=H)
    controller = AdaptivePD(a=10.0, A0=1.0, B0=1.0)
    n = int(round(duration / H))
    data = {key: np.zeros(n + 1)
            for key in ('t', 'position', 'voltage', 'velocity', 'acceleration')}
    est = _estimator_arrays(n + 1)
    applied = 0.0
    clock = time.perf_counter
    for k in range(n + 1):
        t = k * H
        measured = encoder.measure(motor.position)
        start = clock()
        estimate = estimator.update(t, measured, applied)
        est['cost'][k] = clock() - start
        _store(est, k, estimate)
        command = controller.update(t, measured, estimate)
        # The sample's identification, after its command as on line: its cost is the sample's.
        start = clock()
        estimator.finish()
        est['cost'][k] += clock() - start
        data['t'][k], data['position'][k], data['voltage'][k] = t, measured, applied
        data['velocity'][k] = motor.velocity
        data['acceleration'][k] = motor.acceleration(applied)
        applied = motor.step(command, H)
    return data, est


def _estimator_arrays(n: int) -> Record:
    return {key: np.zeros(n) for key in ('A', 'B', 'mu', 'velocity', 'acceleration', 'ready',
                                         'cost')}


def _store(out: Record, k: int, e: object) -> None:
    for key in ('A', 'B', 'mu', 'velocity', 'acceleration'):
        out[key][k] = getattr(e, key)
    out['ready'][k] = float(getattr(e, 'ready'))


def run_estimator(data: Record, **settings: object) -> Record:
    """Feed the samples to an estimator; return its outputs and the cost per sample."""
    est = AlgebraicEstimator(sample_time=H, **settings)  # type: ignore[arg-type]
    n = data['t'].size
    out = _estimator_arrays(n)
    clock = time.perf_counter
    for k in range(n):
        start = clock()
        e = est.update(float(data['t'][k]), float(data['position'][k]),
                       float(data['voltage'][k]))
        est.finish()  # the sample's identification: its cost is the sample's
        out['cost'][k] = clock() - start
        _store(out, k, e)
    return out


# -- figures ------------------------------------------------------------------------------


def settle_time(t: np.ndarray, rel_error: np.ndarray, tolerance: float) -> Optional[float]:
    """Return the first time after which the error stays within tolerance to the end, s.

    NaN (no estimate) counts as outside. None if the error is outside at the last sample.
    """
    outside = np.nonzero(~(rel_error <= tolerance))[0]
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == t.size - 1:
        return None
    return float(t[outside[-1] + 1])


def relative_errors(A: np.ndarray, B: np.ndarray, mu: np.ndarray,
                    params: MotorParameters) -> Dict[str, np.ndarray]:
    """Return |x / x_true - 1| for A, B, mu, their maxima, NaN mapped to inf."""
    out = {'A': np.abs(A / params.A - 1.0), 'B': np.abs(B / params.B - 1.0),
           'mu': np.abs(mu / params.mu - 1.0)}
    out = {key: np.where(np.isfinite(val), val, np.inf) for key, val in out.items()}
    out['AB'] = np.maximum(out['A'], out['B'])
    out['ABmu'] = np.maximum(out['AB'], out['mu'])
    return out


def sensor_std(case: Case) -> float:
    """Return the deviation of the position measurement of a case, rad.

    The encoder's Gaussian noise; for a quantizing encoder without noise a count over
    sqrt(12) (the deviation of a rounding error uniform over one count); for an ideal
    sensor :data:`IDEAL_SENSOR_STD`.
    """
    if case.noise:
        return float(case.noise)
    if case.counts:
        return _encoder(case).params.resolution / math.sqrt(12.0)
    return IDEAL_SENSOR_STD


def _check_indices(duration: float) -> Dict[str, int]:
    return {f'{tc:g}': int(round(tc / H)) for tc in CHECK_TIMES if tc <= duration + 1e-12}


def _finite_or_none(value: float) -> Optional[float]:
    return float(value) if math.isfinite(value) else None


def track_figures(t: np.ndarray, errors: Dict[str, np.ndarray],
                  duration: float) -> Dict[str, object]:
    """Return convergence times and fixed-time errors of one method's estimates."""
    rel = errors['ABmu']
    return {
        't_1pct': settle_time(t, rel, 0.01), 't_5pct': settle_time(t, rel, 0.05),
        't_1pct_by_parameter': {p: settle_time(t, errors[p], 0.01) for p in ('A', 'B', 'mu')},
        'errors_at': {key: _finite_or_none(rel[k]) for key, k in _check_indices(duration).items()},
        'errors_at_by_parameter': {
            key: {p: _finite_or_none(errors[p][k]) for p in ('A', 'B', 'mu')}
            for key, k in _check_indices(duration).items()},
    }


def batch_figures(data: Record, params: MotorParameters,
                  duration: float) -> Dict[str, object]:
    """Fit the output-error model on [0, t] at the fixed times, warm-started in turn.

    Every run starts at rest, so theta'(0) = 0 is known: the unknowns are A, B, mu and
    theta(0), the record is simulated exactly (ZOH, stiction), and with Gaussian noise the
    fit is the maximum-likelihood estimate whose bound :func:`bound_figures` computes.
    """
    starts: List[np.ndarray] = []
    errors: Dict[str, Optional[float]] = {}
    by_param: Dict[str, Dict[str, Optional[float]]] = {}
    seconds = 0.0
    evaluations = 0
    for key, k in _check_indices(duration).items():
        begin = time.perf_counter()
        fit = peers.output_error_fit(data['position'][:k + 1], data['voltage'][:k + 1], H,
                                     starts=starts, velocity0=0.0)
        seconds += time.perf_counter() - begin
        evaluations += fit.evaluations
        starts = [fit.vector]
        err = relative_errors(np.array([fit.A]), np.array([fit.B]), np.array([fit.mu]), params)
        errors[key] = _finite_or_none(float(err['ABmu'][0]))
        by_param[key] = {p: _finite_or_none(float(err[p][0])) for p in ('A', 'B', 'mu')}
    return {'t_1pct': None, 't_5pct': None, 'errors_at': errors,
            'errors_at_by_parameter': by_param, 'fit_seconds': seconds,
            'simulations': evaluations}


def bound_figures(data: Record, case: Case, duration: float) -> Dict[str, object]:
    """Return the Cramer-Rao bound on A, B, mu at the fixed times (theta'(0) = 0 known).

    ``closed_loop_bound.bounds_at`` on the record's applied voltages, at the true parameters
    and the case's :func:`sensor_std`: exact for Gaussian noise; for the quantizing encoder
    only the bound of Gaussian noise of the quantization's deviation (the rounding error is
    neither Gaussian nor independent of the motion). None for an ideal sensor.
    """
    if not (case.noise or case.counts):
        return {}
    checks = _check_indices(duration)
    values = closed_loop_bound.bounds_at(data['voltage'][1:], list(checks.values()),
                                         truth=MOTORS[case.motor], noise=sensor_std(case),
                                         sample_time=H)
    return {key: {p: float(values[row, col]) for col, p in enumerate(('A', 'B', 'mu'))}
            for row, key in enumerate(checks)}


def _rms(x: np.ndarray) -> Optional[float]:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x ** 2))) if x.size else None


def state_figures(data: Record, alg: Record) -> Dict[str, object]:
    """Return velocity and acceleration RMS errors from the ready time to the end."""
    ready = np.nonzero(alg['ready'] > 0)[0]
    if ready.size == 0:
        return {'from': None}
    sl = slice(int(ready[0]), None)
    true_v, true_a = data['velocity'][sl], data['acceleration'][sl]
    num_v, num_a = peers.backward_differences(data['position'], H)
    out: Dict[str, object] = {
        'from': float(data['t'][ready[0]]),
        'velocity': {'algebraic': _rms(alg['velocity'][sl] - true_v),
                     'numerical': _rms(num_v[sl] - true_v)},
        'acceleration': {'algebraic': _rms(alg['acceleration'][sl] - true_a),
                         'numerical': _rms(num_a[sl] - true_a)},
    }
    best: Dict[str, Tuple[float, int]] = {}
    for order in SAVGOL_ORDERS:
        sg_v, sg_a = peers.savitzky_golay(data['position'], H, STATE_WINDOW_SAMPLES, order)
        for name, est, truth in (('velocity', sg_v, true_v), ('acceleration', sg_a, true_a)):
            value = _rms(est[sl] - truth)
            if value is not None and (name not in best or value < best[name][0]):
                best[name] = (value, order)
    for name in ('velocity', 'acceleration'):
        entry = out[name]
        assert isinstance(entry, dict)
        entry['savgol'] = best[name][0] if name in best else None
        entry['savgol_order'] = best[name][1] if name in best else None
    return out


def evaluate(case: Case, duration: float) -> Dict[str, object]:
    """Return all figures of one data set (every method on the same record)."""
    params = MOTORS[case.motor]
    if case.loop == 'closed':
        data, alg = closed_loop(case, duration)
    else:
        data = simulate(case, duration)
        alg = run_estimator(data)
    t = data['t']
    ab = relative_errors(alg['A'], alg['B'], alg['mu'], params)
    rel = ab['AB']
    ready_idx = np.nonzero(alg['ready'] > 0)[0]
    result: Dict[str, object] = {
        'motor': case.motor, 'noise': case.noise, 'counts': case.counts, 'seed': case.seed,
        'loop': case.loop, 'data': case.data,
        # Issue 3's figures (A and B only), as before.
        't_1pct': settle_time(t, rel, 0.01), 't_5pct': settle_time(t, rel, 0.05),
        'errors_at': {key: _finite_or_none(rel[k]) for key, k in _check_indices(duration).items()},
        't_ready': float(t[ready_idx[0]]) if ready_idx.size else None,
        'max_error_when_ready': float(rel[ready_idx].max()) if ready_idx.size else None,
        'mu_error_end': float(abs(alg['mu'][-1] / params.mu - 1.0)),
        'cost_us_median': float(np.median(alg['cost']) * 1e6),
        'reversals': int(np.count_nonzero(np.diff(np.sign(data['velocity'][
            data['velocity'] != 0.0])))),
    }
    methods: Dict[str, object] = {'algebraic': track_figures(t, ab, duration)}
    direction = peers.motion_direction(data['position'], H)
    begin = time.perf_counter()
    track = peers.numerical_least_squares(data['position'], data['voltage'], H,
                                          direction=direction)
    methods['numerical'] = track_figures(t, relative_errors(track.A, track.B, track.mu, params),
                                         duration)
    methods['numerical']['seconds'] = time.perf_counter() - begin  # type: ignore[index]
    begin = time.perf_counter()
    track = peers.svf_rls(data['position'], data['voltage'], H, SVF_CUTOFF, SVF_FORGETTING,
                          direction=direction)
    methods['svf'] = track_figures(t, relative_errors(track.A, track.B, track.mu, params),
                                   duration)
    methods['svf']['seconds'] = time.perf_counter() - begin  # type: ignore[index]
    begin = time.perf_counter()
    kalman = peers.extended_kalman_filter(data['position'], data['voltage'], H,
                                          sensor_std(case))
    methods['ekf'] = track_figures(t, relative_errors(kalman.A, kalman.B, kalman.mu, params),
                                   duration)
    methods['ekf']['seconds'] = time.perf_counter() - begin  # type: ignore[index]
    methods['batch'] = batch_figures(data, params, duration)
    result['identification'] = methods
    result['bound'] = bound_figures(data, case, duration)
    result['states'] = state_figures(data, alg)
    return result


def evaluate_job(job: Tuple[Case, float]) -> Dict[str, object]:
    return evaluate(*job)


def cost_profile(seconds: float) -> Dict[str, float]:
    """Return the cost per sample around t = 1 s and at the end of a long noisy run, us."""
    data = simulate(Case('paper', 1e-3, 0, 0), seconds)
    out = run_estimator(data)
    k1 = int(round(1.0 / H))
    end = out['cost'].size
    return {'t_1s_us': float(np.median(out['cost'][k1 - 500:k1 + 500]) * 1e6),
            'end_s': seconds,
            'end_us': float(np.median(out['cost'][end - 1000:end]) * 1e6)}
