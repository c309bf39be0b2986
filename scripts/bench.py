"""Benchmarks of the estimator against its targets and its peers, printed as Markdown tables.

Run with ``./scripts/bench`` (``--quick`` for a smoke run of a few seconds). A run that is not
``--quick`` rewrites the block of each suite it ran in ``docs/benchmarks.md``
(:mod:`benchmark_docs`; ``--no-docs``: it does not). Writes ``--out`` (default ``out/bench``):
``bench.md`` with the tables and ``bench.json`` with every raw figure. No benchmark is a test;
the test suite only checks that ``--quick`` runs and writes both files. ``--sections`` chooses
the suites: ``estimator`` (below), ``graph`` (the node graph's loop rate, real-time latency and
scale: :mod:`graph_bench`) and ``emps`` (the real EMPS drive against its published parameters:
:mod:`emps_bench`); the full run has all three, ``--quick`` only the estimator unless
``--sections`` says otherwise.

Data sets, at 1 kHz, on the paper's motor (A = 61.13, B = 15.15, mu = 34.74) and two others
('slow' A = 12, B = 3, mu = 4; 'fast' A = 250, B = 40, mu = 80), each noise-free, with 1e-3 rad
Gaussian noise (several seeds) and with an encoder of 2000 counts per motor revolution behind
the paper's gear of 50:

- open loop, V = 5 + 2 sin(20 t) V from rest;
- closed loop, the paper's scheme with the pure cores in a plain loop (as
  ``tests/test_closed_loop_core.py``): ``DCMotor`` + ``AlgebraicEstimator`` + ``AdaptivePD``
  with a = 10, A0 = B0 = 1 and the default Bezier reference. The loop records (t, measured
  position, applied voltage), and every method gets that same record.

What is measured (issue 3's targets, then issue 6's peers):

1. The estimator against its targets (open loop): when A and B stay within 1 % (5 %), the
   errors at 0.02, 0.1, 0.4 and 1 s, when it says ready and its largest error from then on.
2. Identification against peers (:mod:`peers`): the time after which A, B and mu all stay
   within 1 % (5 %) and the error at the fixed times, for the algebraic estimator, fifth-order
   numerical derivatives with least squares, a state-variable filter with recursive least
   squares, an extended Kalman filter on (theta, theta', A, B, mu), and (at the fixed times
   only) the batch output-error fit with theta'(0) = 0 known; each peer as a ratio to the
   algebraic estimator on the same data, median and worst over the noise seeds. The race to
   1 % against each on-line peer, and the Cramer-Rao bound (:mod:`closed_loop_bound`, the
   motor starting at rest) beside every method's errors at the fixed times (issue 15).
3. State estimation: velocity and acceleration RMS errors from the estimator's ready time to
   the end, against fifth-order backward differences and a causal Savitzky-Golay
   differentiator with the estimator's state window.
4. The targets of issue 6 and issue 15's target 3, met or not and why.
5. The cost per sample at t = 1 s and, in the full run, at t = 600 s.

Further benchmarks (graph, latency, scale) plug in as functions of the :data:`BENCHMARKS`
tuple: each takes the :class:`BenchConfig` and returns :class:`Section` objects.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
import importlib
import json
import math
import os
from pathlib import Path
import platform
import sys
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from adaptive_pd import AdaptivePD
from algebraic_estimator import AlgebraicEstimator
from dc_motor_sim import DCMotor, Encoder, EncoderParameters, MotorParameters
import numpy as np

SCRIPTS = Path(__file__).resolve().parent
if str(SCRIPTS) not in sys.path:
    sys.path.insert(0, str(SCRIPTS))
peers = importlib.import_module('peers')
benchmark_docs = importlib.import_module('benchmark_docs')
closed_loop_bound = importlib.import_module('closed_loop_bound')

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
PEERS = ('numerical', 'svf', 'ekf', 'batch')
#: The peers that run on line and so race the estimator to 1 %.
RACING_PEERS = ('numerical', 'svf', 'ekf')
PEER_NAMES = {
    'algebraic': 'algebraic estimator',
    'numerical': 'fifth-order differences + LS',
    'svf': f'SVF + RLS (lambda = {SVF_CUTOFF:g} rad/s)',
    'ekf': "EKF on (theta, theta', A, B, mu)",
    'batch': "batch output error (theta'(0) = 0 known)",
}
#: Issue 6's bound on the algebraic estimator's error over the batch optimum's.
BATCH_FACTOR = 3.0
#: Issue 15's: within 2x of the batch optimum wherever the batch is within 5 %
#: (:data:`BATCH_IDENTIFIED`), and first to 1 % against each peer in at least 90 % of the
#: noisy runs.
BATCH_FACTOR_15 = 2.0
BATCH_IDENTIFIED = 0.05
RACE_SHARE = 0.9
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


@dataclass(frozen=True)
class BenchConfig:
    """What a benchmark run covers."""

    quick: bool
    seeds: int
    duration: float
    motors: Tuple[str, ...]
    cost_seconds: float
    jobs: int
    sections: Tuple[str, ...] = ('estimator',)
    out: str = 'out/bench'


@dataclass
class Section:
    """One topic of the report: its Markdown lines and its raw figures."""

    title: str
    markdown: List[str]
    raw: Dict[str, object] = field(default_factory=dict)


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


def _evaluate_job(job: Tuple[Case, float]) -> Dict[str, object]:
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


# -- formatting ---------------------------------------------------------------------------


def fmt(value: object, percent: bool = False) -> str:
    """Format a figure: None is 'never', inf is 'inf', floats to three digits."""
    if value is None:
        return 'never'
    if isinstance(value, float) and math.isnan(value):
        return 'n/a'
    if isinstance(value, float) and math.isinf(value):
        return 'inf'
    if isinstance(value, float):
        return f'{100 * value:.3g} %' if percent else f'{value:.3g}'
    return str(value)


def _time(value: Optional[float]) -> float:
    """Return a convergence time for ordering: never is infinitely late."""
    return math.inf if value is None else float(value)


def _error(value: Optional[float]) -> float:
    """Return an error for ordering: no estimate is an infinite error."""
    return math.inf if value is None else float(value)


def _ratio(peer: float, alg: float) -> float:
    """Return peer / algebraic; inf / inf and 0 / 0 are undecided (NaN)."""
    if math.isinf(peer) and math.isinf(alg):
        return math.nan
    if alg == 0.0:
        return math.nan if peer == 0.0 else math.inf
    return peer / alg


def _median(values: Sequence[float]) -> float:
    """Return the median; with infinite entries, the median of the ordered values."""
    clean = [v for v in values if not math.isnan(v)]
    if not clean:
        return math.nan
    ordered = sorted(clean)
    mid = len(ordered) // 2
    if len(ordered) % 2:
        return ordered[mid]
    low, high = ordered[mid - 1], ordered[mid]
    if math.isinf(low) or math.isinf(high):
        return high if math.isinf(low) == math.isinf(high) else math.inf
    return 0.5 * (low + high)


def _worst_low(values: Sequence[float]) -> float:
    clean = [v for v in values if not math.isnan(v)]
    return min(clean) if clean else math.nan


def _worst_high(values: Sequence[float]) -> float:
    clean = [v for v in values if not math.isnan(v)]
    return max(clean) if clean else math.nan


def _pair(values: Sequence[float], percent: bool = False, worst: str = 'high') -> str:
    """Format 'median / worst' (one value if there is one run)."""
    med = _median(values)
    bad = _worst_high(values) if worst == 'high' else _worst_low(values)
    if len(values) == 1:
        return _num(med, percent)
    return f'{_num(med, percent)} / {_num(bad, percent)}'


def _num(value: float, percent: bool = False) -> str:
    if math.isnan(value):
        return 'n/a'
    if math.isinf(value):
        return 'never' if not percent else 'none'
    return f'{100 * value:.3g} %' if percent else f'{value:.3g}'


def _ratio_text(value: float) -> str:
    if math.isnan(value):
        return 'n/a'
    if math.isinf(value):
        return 'inf'
    return f'{value:.3g}'


def _ratio_pair(values: Sequence[float]) -> str:
    med, low = _median(values), _worst_low(values)
    if len(values) == 1:
        return _ratio_text(med)
    return f'{_ratio_text(med)} / {_ratio_text(low)}'


def group_results(results: List[Dict[str, object]]) -> Dict[Tuple[str, str, str],
                                                            List[Dict[str, object]]]:
    """Return the runs grouped by (loop, motor, data), in the order they were run."""
    groups: Dict[Tuple[str, str, str], List[Dict[str, object]]] = {}
    for r in results:
        groups.setdefault((str(r['loop']), str(r['motor']), str(r['data'])), []).append(r)
    return groups


def _settled(figures: Dict[str, object], key: str) -> float:
    """Return a convergence time of one method, s (inf if never); 't_1pct_AB': A, B only."""
    if key == 't_1pct_AB':
        by_param = figures['t_1pct_by_parameter']
        assert isinstance(by_param, dict)
        return max(_time(by_param['A']), _time(by_param['B']))
    return _time(figures[key])  # type: ignore[arg-type]


def _method(run: Dict[str, object], name: str) -> Dict[str, object]:
    ident = run['identification']
    assert isinstance(ident, dict)
    entry = ident[name]
    assert isinstance(entry, dict)
    return entry


# -- sections -----------------------------------------------------------------------------


def targets_table(results: List[Dict[str, object]], times: Sequence[str]) -> List[str]:
    """Return issue 3's table (open loop, A and B): median and worst over seeds."""
    rows = [
        '| motor | data | runs | t to 1 % (median / worst), s | t to 5 % (worst), s | '
        + ' | '.join(f'err at {tc} s' for tc in times)
        + ' | ready at (worst), s | max err once ready | velocity RMS after ready, algebraic / '
        'fifth-order differences, rad/s |',
        '|' + '---|' * (8 + len(times)),
    ]
    for (loop, motor, data), items in group_results(results).items():
        if loop != 'open':
            continue

        def worst(key: str) -> object:
            vals = [it[key] for it in items]
            return None if any(v is None for v in vals) else max(vals)  # type: ignore

        def med(key: str) -> object:
            vals = [it[key] for it in items]
            return None if any(v is None for v in vals) else float(np.median(vals))

        err = {tc: max(_error(it['errors_at'].get(tc)) for it in items)  # type: ignore
               for tc in times}
        states = [it['states'] for it in items]
        vel = [s['velocity']['algebraic'] for s in states if s['from'] is not None]
        veln = [s['velocity']['numerical'] for s in states if s['from'] is not None]
        vel_txt = (f'{np.median(vel):.2g} / {np.median(veln):.2g}'
                   if len(vel) == len(items) else 'n/a')
        rows.append(
            f'| {motor} | {data} | {len(items)} | {fmt(med("t_1pct"))} / {fmt(worst("t_1pct"))}'
            f' | {fmt(worst("t_5pct"))} | ' + ' | '.join(fmt(err[tc], True) for tc in err)
            + f' | {fmt(worst("t_ready"))} | {fmt(worst("max_error_when_ready"), True)}'
            f' | {vel_txt} |')
    return rows


def identification_table(results: List[Dict[str, object]], loop: str,
                         times: Sequence[str]) -> List[str]:
    """Return the absolute identification figures of every method in one loop."""
    head = ('| motor | data | runs | method | t to 1 %, s | t to 5 %, s | '
            + ' | '.join(f'err at {tc} s' for tc in times) + ' |')
    rows = [head, '|' + '---|' * (6 + len(times))]
    for (lp, motor, data), items in group_results(results).items():
        if lp != loop:
            continue
        for name in ('algebraic',) + PEERS:
            figs = [_method(it, name) for it in items]
            if name == 'batch':
                t1 = t5 = '(fixed times only)'
            else:
                t1 = _pair([_time(f['t_1pct']) for f in figs])  # type: ignore[arg-type]
                t5 = _pair([_time(f['t_5pct']) for f in figs])  # type: ignore[arg-type]
            errs = [_pair([_error(f['errors_at'].get(tc)) for f in figs], True)  # type: ignore
                    for tc in times]
            rows.append(f'| {motor} | {data} | {len(items)} | {PEER_NAMES[name]} | {t1} | {t5} | '
                        + ' | '.join(errs) + ' |')
    return rows


def ratio_table(results: List[Dict[str, object]], times: Sequence[str]) -> List[str]:
    """Return every peer's figures over the algebraic estimator's on the same runs."""
    head = ('| loop | motor | data | peer | t to 1 % ratio | t to 1 % ratio, A and B only '
            '| t to 5 % ratio | ' + ' | '.join(f'err ratio at {tc} s' for tc in times) + ' |')
    rows = [head, '|' + '---|' * (7 + len(times))]
    for (loop, motor, data), items in group_results(results).items():
        for name in PEERS:
            cells = []
            for key in ('t_1pct', 't_1pct_AB', 't_5pct'):
                if name == 'batch':
                    cells.append('-')
                    continue
                cells.append(_ratio_pair([
                    _ratio(_settled(_method(it, name), key),
                           _settled(_method(it, 'algebraic'), key))
                    for it in items]))
            for tc in times:
                cells.append(_ratio_pair([
                    _ratio(_error(_method(it, name)['errors_at'].get(tc)),  # type: ignore
                           _error(_method(it, 'algebraic')['errors_at'].get(tc)))  # type: ignore
                    for it in items]))
            rows.append(f'| {loop} | {motor} | {data} | {PEER_NAMES[name]} | '
                        + ' | '.join(cells) + ' |')
    return rows


def states_table(results: List[Dict[str, object]]) -> List[str]:
    """Return the state-estimation RMS errors, median over the runs that became ready."""
    rows = [
        '| loop | motor | data | runs ready | from (median), s | velocity RMS, rad/s: algebraic'
        ' / fifth-order (x) / Savitzky-Golay (x, degree) | acceleration RMS, rad/s^2: '
        'algebraic / fifth-order (x) / Savitzky-Golay (x, degree) |',
        '|---|---|---|---|---|---|---|',
    ]
    for (loop, motor, data), items in group_results(results).items():
        states = [it['states'] for it in items if it['states']['from'] is not None]
        if not states:
            rows.append(f'| {loop} | {motor} | {data} | 0 of {len(items)} | never | n/a | n/a |')
            continue
        cells = []
        for name in ('velocity', 'acceleration'):
            alg = [s[name]['algebraic'] for s in states]
            num = [s[name]['numerical'] for s in states]
            sg = [s[name]['savgol'] for s in states]
            orders = sorted({s[name]['savgol_order'] for s in states})
            ratio_num = _median([n / a for n, a in zip(num, alg)])
            ratio_sg = _median([g / a for g, a in zip(sg, alg)])
            cells.append(f'{_median(alg):.2g} / {_median(num):.2g} ({ratio_num:.3g}) / '
                         f'{_median(sg):.2g} ({ratio_sg:.3g}, '
                         f'{",".join(str(o) for o in orders)})')
        start = _median([s['from'] for s in states])
        rows.append(f'| {loop} | {motor} | {data} | {len(states)} of {len(items)} | '
                    f'{start:.3g} | ' + ' | '.join(cells) + ' |')
    return rows


def _noisy(run: Dict[str, object]) -> bool:
    return bool(run['noise']) or bool(run['counts'])


def _time_miss_reason(run: Dict[str, object], peer: str) -> str:
    """Say why the estimator was not first to 1 %: which of its parameters settled last."""
    alg = _method(run, 'algebraic')
    by_param = alg['t_1pct_by_parameter']
    assert isinstance(by_param, dict)
    t_peer = _time(_method(run, peer)['t_1pct'])  # type: ignore[arg-type]
    t_ab = max(_time(by_param['A']), _time(by_param['B']))
    t_mu = _time(by_param['mu'])
    if t_ab < t_peer <= t_mu:
        return f'its A, B by {fmt_t(t_ab)}, mu only by {fmt_t(t_mu)}'
    if math.isinf(t_peer):
        return 'neither converges'
    slowest = max(('A', 'B', 'mu'), key=lambda p: _time(by_param[p]))
    return f'slower on A, B too ({fmt_t(t_ab)}; last: {slowest})'


def _batch_miss_reason(items: List[Dict[str, object]], tc: str) -> str:
    """Say which parameter dominates the estimator's error at a fixed time (median run)."""
    worst = {p: _median([_error(_method(it, 'algebraic')['errors_at_by_parameter']  # type: ignore
                                .get(tc, {}).get(p)) for it in items]) for p in ('A', 'B', 'mu')}
    name = max(worst, key=lambda p: worst[p])
    return f'its {name} is off by {_num(worst[name], True)}'


def issue6_targets(results: List[Dict[str, object]],
                   times: Sequence[str]) -> Tuple[List[str], Dict[str, object]]:
    """Return whether each of issue 6's targets is met, with the cases that miss it."""
    return race_targets(results, times, ('numerical', 'svf'), 1.0, BATCH_FACTOR,
                        every_time=True)


def issue15_targets(results: List[Dict[str, object]],
                    times: Sequence[str]) -> Tuple[List[str], Dict[str, object]]:
    """Return issue 15's target 3: first to 1 % against each on-line peer, near the batch."""
    return race_targets(results, times, RACING_PEERS, RACE_SHARE, BATCH_FACTOR_15,
                        every_time=False)


def race_targets(results: List[Dict[str, object]], times: Sequence[str],
                 rivals: Sequence[str], share: float, factor: float,
                 every_time: bool) -> Tuple[List[str], Dict[str, object]]:
    """Return the race to 1 % and the distance to the batch optimum as target rows.

    Parameters
    ----------
    results : list of dict
        Every run's figures (only the noisy ones are raced).
    times : sequence of str
        The fixed times of the batch comparison, s.
    rivals : sequence of str
        The peers raced on the time after which A, B, mu all stay within 1 %.
    share : float
        Fraction of the noisy runs in which the estimator must be first (a run in which
        neither converges counts as not first).
    factor : float
        Bound on the estimator's error over the batch optimum's (median over seeds).
    every_time : bool
        Also check the factor at every fixed time, not only where the batch is within
        :data:`BATCH_IDENTIFIED`.

    Returns
    -------
    rows, raw
        Markdown rows and their figures.
    """
    rows = ['| target | met | figures | where not, and why |', '|---|---|---|---|']
    raw: Dict[str, object] = {}
    noisy = [r for r in results if _noisy(r)]
    runs_text = 'every noisy run' if share >= 1.0 else f'at least {100 * share:g} % of noisy runs'
    for peer in rivals:
        lost, ties = [], []
        for r in noisy:
            t_alg = _time(_method(r, 'algebraic')['t_1pct'])  # type: ignore[arg-type]
            t_peer = _time(_method(r, peer)['t_1pct'])  # type: ignore[arg-type]
            if math.isinf(t_alg) and math.isinf(t_peer):
                ties.append(r)
            elif not t_alg < t_peer:
                lost.append((r, t_alg, t_peer))
        why = _miss_text([
            f'{r["loop"]} {r["motor"]} {r["data"]} seed {r["seed"]}: {fmt_t(ta)} vs {fmt_t(tp)},'
            f' {_time_miss_reason(r, peer)}' for r, ta, tp in lost])
        if ties:
            why += (f' ({len(ties)} runs in which neither is within 1 % at the end: '
                    + ', '.join(sorted({f'{r["loop"]} {r["motor"]} {r["data"]}' for r in ties}))
                    + ')')
        first = len(noisy) - len(lost) - len(ties)
        met = bool(noisy) and first >= share * len(noisy) - 1e-9
        raw[f'beats_{peer}_on_1pct_time'] = {
            'met': met, 'runs': len(noisy), 'first': first, 'lost': len(lost),
            'neither': len(ties), 'required_share': share,
            'where_lost': [[r['loop'], r['motor'], r['data'], r['seed'], _json_time(ta),
                            _json_time(tp)] for r, ta, tp in lost],
            'where_neither': [[r['loop'], r['motor'], r['data'], r['seed']] for r in ties]}
        rows.append(f'| algebraic reaches 1 % (A, B, mu) before {PEER_NAMES[peer]}, {runs_text} '
                    f'| {"yes" if met else "no"} | first in {first} of {len(noisy)} runs, second '
                    f'in {len(lost)}, neither in {len(ties)} | {why} |')
    # Within the factor of the batch optimum: median over seeds of err_alg / err_batch, at
    # every fixed time, and at those where the optimum itself has identified the motor.
    pairs = []
    for (loop, motor, data), items in group_results(noisy).items():
        for tc in times:
            ratios = [_ratio(_error(_method(it, 'algebraic')['errors_at'].get(tc)),  # type: ignore
                             _error(_method(it, 'batch')['errors_at'].get(tc)))  # type: ignore
                      for it in items]
            batch_med = _median([_error(_method(it, 'batch')['errors_at'].get(tc))  # type: ignore
                                 for it in items])
            pairs.append((loop, motor, data, tc, _median(ratios), batch_med, items))
    identified = f'where the batch optimum is within {100 * BATCH_IDENTIFIED:g} %'
    scopes = [(identified, [p for p in pairs if p[5] <= BATCH_IDENTIFIED])]
    if every_time:
        scopes.insert(0, ('every noisy case and fixed time', pairs))
    for scope, selected in scopes:
        misses_b = [p for p in selected if not p[4] <= factor]
        why = _miss_text([
            f'{lp} {mo} {da} at {tc} s: {_ratio_text(med)}x (batch {_num(bm, True)}; '
            + (_batch_miss_reason(items, tc) if bm <= BATCH_IDENTIFIED
               else 'nothing identified yet')
            + ')' for lp, mo, da, tc, med, bm, items in misses_b])
        met = not misses_b
        raw[f'within_{factor:g}x_of_batch, {scope}'] = {
            'met': met, 'checked': len(selected), 'misses': len(misses_b),
            'where': [[lp, mo, da, tc, _json_float(med), _json_float(bm)]
                      for lp, mo, da, tc, med, bm, _ in misses_b]}
        rows.append(f'| algebraic error within {factor:g}x the batch optimum error (median '
                    f'over seeds), {scope} | {"yes" if met else "no"} | '
                    f'{len(selected) - len(misses_b)} of {len(selected)} (case, time) pairs | '
                    f'{why} |')
    return rows, raw


def race_table(results: List[Dict[str, object]]) -> List[str]:
    """Return the race to 1 % on A, B and mu: per case, who is first against each peer.

    For every noisy case (seeds together): the estimator's and each on-line peer's time after
    which A, B and mu all stay within 1 % (median / worst over the seeds), and in how many
    runs the estimator is first.
    """
    head = ('| loop | motor | data | runs | algebraic, s | '
            + ' | '.join(f'{PEER_NAMES[p]}, s (algebraic first in)' for p in RACING_PEERS) + ' |')
    rows = [head, '|' + '---|' * (5 + len(RACING_PEERS))]
    for (loop, motor, data), items in group_results(results).items():
        if not _noisy(items[0]):
            continue
        t_alg = [_time(_method(it, 'algebraic')['t_1pct']) for it in items]  # type: ignore
        cells = [_pair(t_alg)]
        for peer in RACING_PEERS:
            t_peer = [_time(_method(it, peer)['t_1pct']) for it in items]  # type: ignore
            first = sum(1 for a, b in zip(t_alg, t_peer) if a < b)
            cells.append(f'{_pair(t_peer)} ({first} of {len(items)})')
        rows.append(f'| {loop} | {motor} | {data} | {len(items)} | ' + ' | '.join(cells) + ' |')
    return rows


def bound_table(results: List[Dict[str, object]], times: Sequence[str]) -> List[str]:
    """Return the Cramer-Rao bound beside every method's errors at the fixed times.

    Median over the seeds of each noisy case: the bound on A, B, mu (theta'(0) = 0 known,
    the whole record to t) and the largest relative error on A, B, mu of each method at t.
    """
    names = ('algebraic', 'batch') + RACING_PEERS
    head = ('| loop | motor | data | t, s | bound on A / B / mu | '
            + ' | '.join(f'{PEER_NAMES[n]} error' for n in names) + ' |')
    rows = [head, '|' + '---|' * (5 + len(names))]
    for (loop, motor, data), items in group_results(results).items():
        if not _noisy(items[0]):
            continue
        for tc in times:
            bounds = [it['bound'].get(tc) for it in items]  # type: ignore[attr-defined]
            if any(b is None for b in bounds):
                continue
            crb = ' / '.join(_num(_median([b[p] for b in bounds]), True)
                             for p in ('A', 'B', 'mu'))
            errs = [_num(_median([_error(_method(it, n)['errors_at'].get(tc))  # type: ignore
                                  for it in items]), True) for n in names]
            rows.append(f'| {loop} | {motor} | {data} | {tc} | {crb} | ' + ' | '.join(errs)
                        + ' |')
    return rows


def fmt_t(value: float) -> str:
    """Format a convergence time in s, never as 'never'."""
    return 'never' if math.isinf(value) else f'{value:.3g} s'


def _json_time(value: float) -> Optional[float]:
    return None if math.isinf(value) else value


def _json_float(value: float) -> Optional[float]:
    return value if math.isfinite(value) else None


def _miss_text(items: List[str], limit: int = 12) -> str:
    if not items:
        return '-'
    text = '; '.join(items[:limit])
    if len(items) > limit:
        text += f'; and {len(items) - limit} more'
    return text


def estimator_benchmarks(config: BenchConfig) -> List[Section]:
    """Run the estimator's benchmarks: targets, peers, states and cost per sample."""
    cases: List[Case] = []
    for loop in LOOPS:
        for motor in config.motors:
            cases.append(Case(motor, 0.0, 0, 0, loop))
            cases.extend(Case(motor, 1e-3, 0, s, loop) for s in range(config.seeds))
            cases.append(Case(motor, 0.0, 2000, 0, loop))
    begin = time.perf_counter()
    results: List[Dict[str, object]] = []
    jobs = [(case, config.duration) for case in cases]

    def progress(i: int, case: Case) -> None:
        print(f'[bench] {i + 1}/{len(cases)} {case.loop} loop {case.motor} {case.data} '
              f'seed={case.seed} ({time.perf_counter() - begin:.0f} s)', file=sys.stderr,
              flush=True)

    if config.jobs > 1:
        with ProcessPoolExecutor(max_workers=config.jobs) as pool:
            for i, result in enumerate(pool.map(_evaluate_job, jobs)):
                progress(i, cases[i])
                results.append(result)
    else:
        for i, job in enumerate(jobs):
            results.append(_evaluate_job(job))
            progress(i, cases[i])
    print(f'[bench] cost per sample over {config.cost_seconds:g} s of samples',
          file=sys.stderr, flush=True)
    cost = cost_profile(config.cost_seconds)
    times = [f'{tc:g}' for tc in CHECK_TIMES if tc <= config.duration + 1e-12]
    target_rows, target_raw = issue6_targets(results, times)
    race_rows, race_raw = issue15_targets(results, times)
    seeds_text = f'{config.seeds} noise seeds'
    sections = [
        Section('The estimator against its targets (open loop; A and B)',
                targets_table(results, times)
                + ['', 'Errors are the larger of |A/A_true - 1| and |B/B_true - 1| (worst over '
                   'the runs). Paper: A, B in 0.02 s noise-free, 0.4 s with 1e-3 rad noise.']),
        Section('Identification, open loop: every method on the same record',
                identification_table(results, 'open', times) + ['', _ident_note(seeds_text)]),
        Section('Identification, closed loop (a = 10, A0 = B0 = 1, Bezier reference): every '
                'method on the recorded loop', identification_table(results, 'closed', times)
                + ['', _ident_note(seeds_text)]),
        Section('Identification: peers over the algebraic estimator, same data',
                ratio_table(results, times) + ['', _ratio_note()]),
        Section('State estimation after identification', states_table(results)
                + ['', _states_note()]),
        Section('Issue 6 targets', target_rows + ['', 'Noisy runs: 1e-3 rad noise and the '
                                                  '2000-count encoder.'],
                {'targets': target_raw}),
        Section('The race to 1 % on A, B and mu against every on-line peer', race_table(results)
                + ['', _race_note()]),
        Section("The Cramer-Rao bound beside the results (theta'(0) = 0 known)",
                bound_table(results, times) + ['', _bound_note()]),
        Section('Issue 15 target 3', race_rows + ['', 'Noisy runs: 1e-3 rad noise and the '
                                                  '2000-count encoder.'],
                {'issue15_targets': race_raw}),
        Section('Cost per sample',
                [f'{cost["t_1s_us"]:.0f} us at t = 1 s, {cost["end_us"]:.0f} us at '
                 f't = {cost["end_s"]:g} s (median; Python, one core).'], {'cost': cost}),
    ]
    sections[0].raw = {'results': results, 'cost': cost,
                       'settings': {'svf_cutoff': SVF_CUTOFF, 'svf_forgetting': SVF_FORGETTING,
                                    'direction_half_width': peers.DIRECTION_HALF_WIDTH,
                                    'state_window_samples': STATE_WINDOW_SAMPLES,
                                    'savgol_orders': list(SAVGOL_ORDERS),
                                    'ekf_prior_mean': list(peers.EKF_PRIOR_MEAN),
                                    'ekf_prior_std': list(peers.EKF_PRIOR_STD),
                                    'ideal_sensor_std': IDEAL_SENSOR_STD}}
    return sections


def _ident_note(seeds_text: str) -> str:
    return (f'Median / worst over the runs ({seeds_text} with noise; one run otherwise). '
            'Errors are the largest of |A/A_true - 1|, |B/B_true - 1|, |mu/mu_true - 1|; '
            '"none" = no estimate yet, "never" = not within the tolerance at the end of the run. '
            'Every method runs on the identical record. The regression peers decide the friction '
            'sign as the estimator does (a centered slope over +-10 samples) and so run 11 '
            'samples behind (the estimator 10); the batch fit is evaluated only at the fixed '
            'times, on [0, t], warm-started from the previous fixed time and from a profile '
            'over B.')


def _race_note() -> str:
    return ('Time after which A, B and mu all stay within 1 % (median / worst over the seeds; '
            '"never" = not within 1 % at the end of the run), and in how many runs the algebraic '
            'estimator gets there strictly first. The EKF is given the measurement deviation '
            '(the noise, or a count over sqrt(12)), a diffuse prior and the exact sampled model '
            '(see peers.extended_kalman_filter).')


def _bound_note() -> str:
    return ('Median over the seeds. Bound: Cramer-Rao deviations relative to A, B, mu from the '
            "samples on [0, t] with theta(0), A, B, mu unknown and theta'(0) = 0 known (the "
            'motor starts at rest), at the true parameters, given the recorded voltages '
            '(closed_loop_bound.bounds_at). For the 2000-count encoder it is the bound of '
            'Gaussian noise of a count over sqrt(12), only a guide: quantization error is '
            'neither Gaussian nor independent of the motion. Errors: the largest of |A/A_true - '
            '1|, |B/B_true - 1|, |mu/mu_true - 1| at t; "none" = no estimate yet.')


def _ratio_note() -> str:
    return ('Ratio = peer / algebraic on the same run: above 1 the algebraic estimator is '
            'faster or more accurate. Median / worst over the seeds, where worst is the seed '
            'least favourable to the algebraic estimator (the smallest ratio). "inf": the peer '
            'never converges (or has no estimate) where the estimator does; "n/a": neither.')


def _states_note() -> str:
    return (f'RMS error against the true states from the ready time of the estimator to the end '
            f'(median over the runs that became ready; acceleration from the left, under the '
            f'voltage held over the interval that ends at the sample). (x): ratio to the '
            f'algebraic estimate. Savitzky-Golay: causal, evaluated at the newest sample of a '
            f'{STATE_WINDOW_SAMPLES}-sample window (the 0.05 s state window of the estimator), '
            f'the '
            f'best degree of {", ".join(str(o) for o in SAVGOL_ORDERS)} on each run.')


def graph_benchmarks(config: BenchConfig) -> List[Section]:
    """Run the graph's benchmarks (:mod:`graph_bench`): loop rate, real time, scale."""
    graph_bench = importlib.import_module('graph_bench')
    result = graph_bench.run_benchmarks(config.quick, Path(config.out))
    sections = [Section(title, markdown, {}) for title, markdown, _ in result.sections]
    targets: Dict[str, object] = {}
    for _, _, figures in result.sections:
        targets.update(figures)
    sections[0].raw = {'graph': result.raw, 'graph_targets': targets}
    return sections


def emps_benchmarks(config: BenchConfig) -> List[Section]:
    """Run the estimator on the real EMPS drive (:mod:`emps_bench`) beside the published data."""
    emps_bench = importlib.import_module('emps_bench')
    markdown, raw = emps_bench.run(emps_bench.DEFAULT_DATA, Path(config.out) / 'emps',
                                   config.quick)
    return [Section('A real drive: EMPS, against the published parameters', markdown,
                    {'emps': raw})]


#: Replays per path in the cost suite, alternated so that a change of the machine's load
#: falls on both paths alike.
COST_REPEATS = 3


def _replay_costs(record: Record, reference: bool) -> np.ndarray:
    """Return the cost of each estimator update (s) replaying ``record`` open loop."""
    estimator = AlgebraicEstimator(sample_time=H, reference=reference)
    samples = list(zip(record['t'].tolist(), record['position'].tolist(),
                       record['voltage'].tolist()))
    costs = np.zeros(len(samples))
    clock = time.perf_counter
    for k, (t, position, voltage) in enumerate(samples):
        start = clock()
        estimator.update(t, position, voltage)
        costs[k] = clock() - start
    return costs


def _controller_costs(record: Record) -> Tuple[np.ndarray, np.ndarray]:
    """Per-update cost (s) of the controller and of a bare PD law on the same samples.

    The estimates are the estimator's on the record; the PD law (two products and a
    clamp, in plain floats) is the baseline the controller's figure is a ratio to.
    """
    estimator = AlgebraicEstimator(sample_time=H)
    samples = list(zip(record['t'].tolist(), record['position'].tolist(),
                       record['voltage'].tolist()))
    estimates = [estimator.update(t, position, voltage) for t, position, voltage in samples]
    controller = AdaptivePD(a=10.0, A0=1.0, B0=1.0)
    law = np.zeros(len(samples))
    costs = np.zeros(len(samples))
    clock = time.perf_counter
    kp, kv, limit = 100.0, 20.0, 10.0
    for k, ((t, position, _), estimate) in enumerate(zip(samples, estimates)):
        start = clock()
        controller.update(t, position, estimate)
        costs[k] = clock() - start
        start = clock()
        command = kp * (1.0 - position) + kv * (0.0 - estimate.velocity)
        min(max(command, -limit), limit)
        law[k] = clock() - start
    return costs, law


def cost_benchmarks(config: BenchConfig) -> List[Section]:
    """Per-sample cost of the estimator core and the controller core (issue 17).

    The estimator's default (batched) path against its plain formulation
    (``reference=True``), each replaying the same record open loop, alternated
    :data:`COST_REPEATS` times; the medians are of every update of every replay, and the
    ratio is the load-independent figure. Records: the paper's noisy closed loop (the
    paper_noisy scenario's motor, noise, seed and controller, from the pure cores) and the
    open loop V = 5 + 2 sin(20 t) V, whose identification window grows for the whole run.
    """
    duration_closed, duration_open = (1.0, 0.5) if config.quick else (8.0, 3.0)
    load_before = os.getloadavg()
    records = {
        f'closed loop, paper_noisy, {duration_closed:g} s':
            closed_loop(Case('paper', 1e-3, 0, 1, 'closed'), duration_closed)[0],
        f'open loop, 1e-3 rad noise, {duration_open:g} s':
            simulate(Case('paper', 1e-3, 0, 0), duration_open),
    }
    rows = ['| record | path | median, us | p90, us | samples | ratio to the plain path |',
            '|---|---|---|---|---|---|']
    raw: Dict[str, object] = {}
    for name, record in records.items():
        costs: Dict[bool, List[np.ndarray]] = {False: [], True: []}
        for _ in range(1 if config.quick else COST_REPEATS):
            for reference in (True, False):
                costs[reference].append(_replay_costs(record, reference))
        fast, plain = np.concatenate(costs[False]), np.concatenate(costs[True])
        ratio = float(np.median(fast) / np.median(plain))
        for label, values, shown in (('plain (reference=True)', plain, '1'),
                                     ('default', fast, f'{ratio:.2f}')):
            rows.append(f'| {name} | {label} | {np.median(values) * 1e6:.0f} | '
                        f'{np.percentile(values, 90) * 1e6:.0f} | {values.size} | {shown} |')
        raw[name] = {'default_us': float(np.median(fast) * 1e6),
                     'reference_us': float(np.median(plain) * 1e6), 'ratio': ratio}
    closed = records[next(iter(records))]
    controller, law = _controller_costs(closed)
    ctl_ratio = float(np.median(controller) / np.median(law))
    rows += ['', '| core | median, us | p90, us | ratio to a bare PD law in floats |',
             '|---|---|---|---|',
             f'| controller (AdaptivePD.update, closed-loop record) | '
             f'{np.median(controller) * 1e6:.1f} | {np.percentile(controller, 90) * 1e6:.1f} | '
             f'{ctl_ratio:.0f} |',
             f'| bare PD law (baseline) | {np.median(law) * 1e6:.2f} | '
             f'{np.percentile(law, 90) * 1e6:.2f} | 1 |']
    raw['controller'] = {'median_us': float(np.median(controller) * 1e6),
                         'law_us': float(np.median(law) * 1e6), 'ratio': ctl_ratio}
    load_after = os.getloadavg()
    rows += ['', f'Load average {load_before[0]:.2f} before, {load_after[0]:.2f} after (1 min); '
             'one Python thread, time.perf_counter around each call. The two estimator paths '
             'give the same estimates to rounding (tests/test_estimator_fast_path.py).']
    return [Section('Cost per sample of the cores', rows, {'cost_per_sample': raw})]


#: The benchmark suites by name, in report order. Each takes the configuration and returns
#: its sections.
BENCHMARKS: Tuple[Tuple[str, Callable[[BenchConfig], List[Section]]], ...] = (
    ('estimator', estimator_benchmarks), ('graph', graph_benchmarks), ('emps', emps_benchmarks),
    ('cost', cost_benchmarks))


def render(config: BenchConfig, sections: List[Section], elapsed: float) -> str:
    """Return the Markdown report."""
    machine = (f'Machine: {platform.machine()}, {platform.python_implementation()} '
               f'{platform.python_version()}, numpy {np.__version__}; {elapsed:.0f} s with '
               f'{config.jobs} job(s).')
    if 'estimator' not in config.sections:
        lines = [f'# Benchmark: {", ".join(config.sections)} '
                 f'({"quick" if config.quick else "full"})', '', machine]
    else:
        lines = [
            f'# Estimator benchmark ({"quick" if config.quick else "full"})',
            '',
            f'1 kHz, {config.duration:g} s per run, motors {", ".join(config.motors)}, open '
            f'loop V = 5 + 2 sin(20 t) V and the closed loop; {config.seeds} noise seeds. '
            + machine,
        ]
    for section in sections:
        lines += ['', f'## {section.title}', ''] + section.markdown
    return '\n'.join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or '').split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='a smoke run (seconds)')
    parser.add_argument('--out', default='out/bench', help='output folder')
    parser.add_argument('--jobs', type=int, default=None,
                        help='worker processes for the data sets (default 1 quick, 2 full)')
    parser.add_argument('--sections', default=None,
                        help='comma-separated suites: estimator, graph, emps, cost (default '
                        'all; estimator only with --quick)')
    parser.add_argument('--no-docs', dest='docs', action='store_false',
                        help='leave docs/benchmarks.md as it is (a run rewrites the blocks of '
                        'the suites it ran; --quick never does)')
    args = parser.parse_args(argv)
    args.docs = args.docs and not args.quick
    names = [name for name, _ in BENCHMARKS]
    sections = (tuple(args.sections.split(',')) if args.sections
                else ('estimator',) if args.quick else tuple(names))
    unknown = [name for name in sections if name not in names]
    if unknown:
        parser.error(f'unknown section(s) {", ".join(unknown)}: choose from {", ".join(names)}')
    config = BenchConfig(
        quick=args.quick, seeds=2 if args.quick else 10, duration=0.5 if args.quick else 1.2,
        motors=('paper',) if args.quick else tuple(MOTORS),
        cost_seconds=5.0 if args.quick else 600.0,
        jobs=args.jobs if args.jobs is not None else (1 if args.quick else 2),
        sections=sections, out=args.out)
    begin = time.perf_counter()
    results: List[Section] = []
    for name, bench in BENCHMARKS:
        if name in config.sections:
            start = time.perf_counter()
            suite = bench(config)
            results += suite
            if args.docs:
                benchmark_docs.update_block(name, render(
                    replace(config, sections=(name,)), suite, time.perf_counter() - start),
                    ['./scripts/bench', '--sections', name])
    report = render(config, results, time.perf_counter() - begin)
    print(report)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'bench.md').write_text(report + '\n')
    raw: Dict[str, object] = {'config': asdict(config)}
    for section in results:
        raw.update(section.raw)
    (out / 'bench.json').write_text(json.dumps(raw, indent=1, allow_nan=False))
    print(f'[bench] wrote {out / "bench.md"} and {out / "bench.json"}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
