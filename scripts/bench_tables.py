"""The estimator benchmarks' tables: the Markdown of the figures, and the targets met or not.

Every function takes the list of :func:`bench_runs.evaluate` results and returns Markdown lines
(the tables, the targets of issues 6 and 15 with the reason of every miss, the notes under the
tables); ``scripts/bench.py`` puts them in its sections.
"""

import math
from typing import Dict, List, Optional, Sequence, Tuple

from bench_runs import SAVGOL_ORDERS, STATE_WINDOW_SAMPLES, SVF_CUTOFF
import numpy as np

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
        bound = _bound_text(run, 'mu', t_peer)
        return f'its A, B by {fmt_t(t_ab)}, mu only by {fmt_t(t_mu)}{bound}'
    if math.isinf(t_peer):
        return 'neither converges'
    slowest = max(('A', 'B', 'mu'), key=lambda p: _time(by_param[p]))
    return (f'slower on A, B too ({fmt_t(t_ab)}; last: {slowest}'
            f'{_bound_text(run, slowest, t_peer)})')


def _bound_text(run: Dict[str, object], parameter: str, t_peer: float) -> str:
    """Say the Cramer-Rao bound on ``parameter`` at the last fixed time up to the peer's time.

    Where it is beyond the 1 % of the race, no estimator is within 1 % there but by the draw
    of the noise: the race is decided below the information in the record.
    """
    bounds = run.get('bound') or {}
    assert isinstance(bounds, dict)
    times = [tc for tc in bounds if float(tc) <= t_peer]
    if not times:
        return ''
    tc = max(times, key=float)
    return f', bound on {parameter} at {tc} s {_num(bounds[tc][parameter], True)}'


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


def ident_note(seeds_text: str) -> str:
    return (f'Median / worst over the runs ({seeds_text} with noise; one run otherwise). '
            'Errors are the largest of |A/A_true - 1|, |B/B_true - 1|, |mu/mu_true - 1|; '
            '"none" = no estimate yet, "never" = not within the tolerance at the end of the run. '
            'Every method runs on the identical record. The regression peers decide the friction '
            'sign as the estimator does (a centered slope over +-10 samples) and so run 11 '
            'samples behind (the estimator 10); the batch fit is evaluated only at the fixed '
            'times, on [0, t], warm-started from the previous fixed time and from a profile '
            'over B.')


def race_note() -> str:
    return ('Time after which A, B and mu all stay within 1 % (median / worst over the seeds; '
            '"never" = not within 1 % at the end of the run), and in how many runs the algebraic '
            'estimator gets there strictly first. The EKF is given the measurement deviation '
            '(the noise, or a count over sqrt(12)), a diffuse prior and the exact sampled model '
            '(see peers.extended_kalman_filter).')


def bound_note() -> str:
    return ('Median over the seeds. Bound: Cramer-Rao deviations relative to A, B, mu from the '
            "samples on [0, t] with theta(0), A, B, mu unknown and theta'(0) = 0 known (the "
            'motor starts at rest), at the true parameters, given the recorded voltages '
            '(closed_loop_bound.bounds_at). For the 2000-count encoder it is the bound of '
            'Gaussian noise of a count over sqrt(12), only a guide: quantization error is '
            'neither Gaussian nor independent of the motion. Errors: the largest of |A/A_true - '
            '1|, |B/B_true - 1|, |mu/mu_true - 1| at t; "none" = no estimate yet.')


def ratio_note() -> str:
    return ('Ratio = peer / algebraic on the same run: above 1 the algebraic estimator is '
            'faster or more accurate. Median / worst over the seeds, where worst is the seed '
            'least favourable to the algebraic estimator (the smallest ratio). "inf": the peer '
            'never converges (or has no estimate) where the estimator does; "n/a": neither.')


def states_note() -> str:
    return (f'RMS error against the true states from the ready time of the estimator to the end '
            f'(median over the runs that became ready; acceleration from the left, under the '
            f'voltage held over the interval that ends at the sample). (x): ratio to the '
            f'algebraic estimate. Savitzky-Golay: causal, evaluated at the newest sample of a '
            f'{STATE_WINDOW_SAMPLES}-sample window (the 0.05 s state window of the estimator), '
            f'the '
            f'best degree of {", ".join(str(o) for o in SAVGOL_ORDERS)} on each run.')
