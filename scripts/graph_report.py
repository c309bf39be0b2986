"""The graph benchmarks' report: the tables, the targets met or not, the notes under them.

Every function takes the raw figures of :mod:`graph_runs` (as ``scripts/graph_bench.py``
gathers them) and returns Markdown lines.
"""

from __future__ import annotations

import math
import os
import platform
from typing import Any, Dict, List, Optional, Sequence, Tuple

#: Issue 6's targets.
TARGET_RATIO = 0.8
TARGET_P99_MS = 1.0
TARGET_MISSED = 0.01
#: Issue 17's scale target: N motors at 500 Hz hold their deadlines when at most 0.1 % of the
#: samples of all loops miss them (the deployment's own 1 kHz target).
SCALE_RATE_HZ = 500.0
SCALE_MISSED = 0.001


def _f(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return 'n/a'
    return f'{value:.{digits}g}'


def _pct(value: Any) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return 'n/a'
    return f'{100.0 * value:.3g} %'


def _met(ok: Optional[bool]) -> str:
    return 'n/a' if ok is None else ('yes' if ok else '**no**')


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)


def measurement_key(kind: str, processes: int, rate_hz: Optional[float] = None) -> str:
    """Key of a measurement in the raw figures: '<executor>_<n>p[_<rate>hz]'."""
    return f'{kind}_{processes}p' + ('' if rate_hz is None else f'_{rate_hz:g}hz')


EXECUTOR_NAMES = {'single': 'SingleThreadedExecutor',
                  'events': "EventsExecutor (the executables' default)"}


def lockstep_table(ceilings: Dict[str, Dict[str, Any]], graphs: Dict[str, Dict[str, Any]],
                   kinds: Sequence[str]) -> Tuple[List[str], Dict[str, Any]]:
    """Return the loop-rate table: the ceilings, the real graph and their ratio."""
    rows = ['| loop | executor | processes | samples | rate, Hz | x real time at 1 kHz | '
            'per loop, ms (median / p99) | CPU per sample, ms | ratio to the ceiling | >= 80 % '
            'of the ceiling | load avg |', '|---|---|---|---|---|---|---|---|---|---|---|']
    raw: Dict[str, Any] = {}
    for kind in kinds:
        for processes in (3, 1):
            c = ceilings.get(measurement_key(kind, processes), {})
            head = (f'| raw rclpy ceiling (3-hop JointState ping) | {EXECUTOR_NAMES[kind]} | '
                    f'{processes}')
            if c.get('status') == 'done':
                rows.append(f'{head} | {c["loops"]} | {_f(c["rate_hz"], 4)} | '
                            f'{_f(c["rate_hz"] / 1000.0)} | {_f(c["loop"]["median_ms"])} / '
                            f'{_f(c["loop"]["p99_ms"])} | - | 1 | - | {c["load_average"]:.2f} |')
            else:
                rows.append(f'{head} | failed: {c.get("reason", "")} | | | | | | | |')
        for processes in (3, 1):
            g = graphs.get(measurement_key(kind, processes), {})
            c = ceilings.get(measurement_key(kind, processes), {})
            head = f'| motor_sim + estimator + controller | {EXECUTOR_NAMES[kind]} | {processes}'
            if g.get('status') != 'done' or not g.get('complete'):
                rows.append(f'{head} | failed: {g.get("reason", "")} | | | | | | | |')
                continue
            rate = g['rate_hz']
            ratio = rate / c['rate_hz'] if c.get('status') == 'done' else math.nan
            met = ratio >= TARGET_RATIO if _finite(ratio) else None
            raw[measurement_key(kind, processes)] = {'ratio': ratio, 'met': met}
            loop = g['loops'][0]
            rows.append(f'{head} | {int(loop["samples"])} | {_f(rate, 4)} | {_f(rate / 1000.0)}'
                        f' | {_f(1e3 / rate)} / - | {_f(g["cpu_ms_per_sample"])} | {_f(ratio)} | '
                        f'{_met(met)} | {g["load_average"]:.2f} |')
    return rows, raw


REALTIME_HEAD = ['| executor | processes | rate, Hz | seconds | latency median, ms | p99, ms | '
                 'max, ms | missed deadlines | simulator ticks missed | CPU per sample, ms | '
                 'p99 < 1 ms / missed < 1 % | load avg |',
                 '|---|---|---|---|---|---|---|---|---|---|---|---|']


def realtime_row(g: Dict[str, Any]) -> Tuple[str, Dict[str, Any]]:
    """Return one row of the real-time table and whether it meets the targets."""
    rate = f'{1.0 / g["sample_time_s"]:g}' if g.get('sample_time_s') else '?'
    head = f'| {EXECUTOR_NAMES.get(g.get("executor", ""), "?")} | {g.get("processes")} | {rate}'
    if g.get('status') != 'done' or not g.get('complete'):
        return f'{head} | failed: {g.get("reason", "")} | | | | | | | | |', {}
    lat = g['latency']
    p99_met = lat['p99_ms'] < TARGET_P99_MS if _finite(lat['p99_ms']) else None
    missed_met = (g['missed_fraction'] < TARGET_MISSED if _finite(g['missed_fraction'])
                  else None)
    row = (f'{head} | {_f(g["duration_s"])} | {_f(lat["median_ms"])} | {_f(lat["p99_ms"])}'
           f' | {_f(lat["max_ms"])} | {_pct(g["missed_fraction"])} | '
           f'{_pct(g["sim_missed_tick_fraction"])} | {_f(g["cpu_ms_per_sample"])} | '
           f'{_met(p99_met)} / {_met(missed_met)} | {g["load_average"]:.2f} |')
    return row, {'p99_met': p99_met, 'missed_met': missed_met}


def scale_table(lockstep: Dict[str, Dict[str, Any]], realtime: Dict[str, Dict[str, Any]]
                ) -> Tuple[List[str], Dict[str, Any]]:
    """Return the scale table: N motors, lock-step rate, real-time latency and misses."""
    rows = ['| motors | processes | lock-step rate per loop, Hz | all loops, samples/s | '
            f'CPU per sample and motor, ms | real time at {SCALE_RATE_HZ:g} Hz: latency median '
            '/ p99 / max, ms | missed deadlines | load avg | holds the deadlines |',
            '|---|---|---|---|---|---|---|---|---|']
    raw: Dict[str, Any] = {'holds_up_to': 0}
    previous = 0
    for motors in sorted({int(key) for key in set(lockstep) | set(realtime)}):
        ls, rt = lockstep.get(str(motors), {}), realtime.get(str(motors), {})
        if ls.get('complete'):
            ls_text = (f'{_f(ls["rate_hz"], 4)} | {_f(ls["aggregate_rate_hz"], 4)} | '
                       f'{_f(ls["cpu_ms_per_sample"])}')
        else:
            ls_text = f'failed: {ls.get("reason", "")} | |'
        holds: Optional[bool] = None
        if rt.get('complete'):
            lat = rt['latency']
            rt_text = (f'{_f(lat["median_ms"])} / {_f(lat["p99_ms"])} / {_f(lat["max_ms"])} | '
                       f'{_pct(rt["missed_fraction"])} | {_f(rt.get("load_average"))}')
            if _finite(rt['missed_fraction']):
                holds = rt['missed_fraction'] <= SCALE_MISSED
        else:
            rt_text = f'failed: {rt.get("reason", "")} | |'
        raw[str(motors)] = {'holds': holds}
        # The largest N below which every N measured held too.
        if holds and raw['holds_up_to'] == previous:
            raw['holds_up_to'] = motors
        previous = motors
        rows.append(f'| {motors} | {2 * motors} | {ls_text} | {rt_text} | {_met(holds)} |')
    return rows, raw


NOTES = [
    'Rates are samples (loops) per wall second after the warm-up; "x real time" is the rate '
    "over 1 kHz. The ratio divides the real loop rate by the ping loop's with the same executor "
    "and process layout, measured in the same run. Both executors run the nodes' "
    'executables (--executor single / events; events is their default); in one process, '
    'workers of this script with the same node classes and parameters.',
]


REALTIME_NOTES = [
    "Latency: from the simulator's monotonic clock just before it publishes sample k to its "
    'callback receiving the command stamped t_k, every sample from the first command on '
    '(10 us bins). Missed deadline: the command of sample k did not reach the simulator before '
    'sample k + 1 was due (start + (k + 1) h), late or never. Simulator ticks missed: samples '
    'the simulator itself stepped more than one period late. CPU per sample: user + system '
    "time of the graph's processes between the same two reports; 2 cores give 2 ms of CPU per "
    'ms. The 200 Hz row is the rate of ./scripts/soak.',
]


SCALE_NOTES = [
    'Two processes per motor, the recommended deployment (motor_sim and adaptive_loop, the '
    'EventsExecutor), motor i in namespace /m<i>, paper_noise_free. Per loop: the median over '
    "the motors of rate and latency median, the worst motor's p99 and max, the missed "
    f'deadlines over all motors; CPU per sample and motor. N holds the deadlines when at most '
    f'{100 * SCALE_MISSED:g} % of all samples miss them.',
]


def deployment_table(rows: Dict[str, Any]) -> List[str]:
    """Markdown rows of ``deployment_benchmarks``."""
    lines = ['| loop | processes | rate, Hz | missed deadlines | latency median / p99 / max, '
             'ms | stale commands | CPU per sample, ms | load avg |',
             '|---|---|---|---|---|---|---|---|']
    for key, row in rows.items():
        kind, processes, rate = key.split('_')
        name = ('raw rclpy ping (baseline)' if kind == 'ping' else
                'paper_noisy: motor_sim + adaptive_loop' if processes == '2p' else
                'paper_noisy: the three executables')
        head = f'| {name} | {processes[0]} | {rate[:-2]}'
        complete = row.get('status') == 'done' and (kind == 'ping' or row.get('complete'))
        if not complete:
            lines.append(f'{head} | failed: {row.get("reason", "")} | | | | |')
            continue
        lat = row['latency']
        stale = cpu = '-'
        if kind == 'graph':
            stale = _f(sum(loop.get('stale_commands', 0) for loop in row['loops']), 6)
            cpu = _f(row['cpu_ms_per_sample'])
        lines.append(f'{head} | {_pct(row["missed_fraction"])} | {_f(lat["median_ms"])} / '
                     f'{_f(lat["p99_ms"])} / {_f(lat["max_ms"])} | {stale} | {cpu} | '
                     f'{row["load_average"]:.2f} |')
    return lines


def sections_from_raw(raw: Dict[str, Any]) -> List[Tuple[str, List[str], Dict[str, Any]]]:
    """Return (title, Markdown lines, target figures) of each graph section."""
    kinds = raw['config']['executors']
    ls_rows, ls_targets = lockstep_table(raw['ceiling'], raw['lockstep'], kinds)
    rt_rows = list(REALTIME_HEAD)
    rt_targets: Dict[str, Any] = {}
    for key, run in raw['realtime'].items():
        row, met = realtime_row(run)
        rt_rows.append(row)
        rt_targets[key] = met
    scale_rows, scale_targets = scale_table(raw['scale_lockstep'], raw['scale_realtime'])
    scale_rows += ['', f'Holds the deadlines at {SCALE_RATE_HZ:g} Hz up to '
                   f'{scale_targets["holds_up_to"]} motor(s) on this machine.']
    return [
        ('The graph in lock-step against the raw rclpy ceiling', ls_rows + [''] + NOTES,
         {'lockstep': ls_targets}),
        ('The graph in real time', rt_rows + [''] + REALTIME_NOTES, {'realtime': rt_targets}),
        ('Scale: 1 to 8 motors, each with its own driver and control process',
         scale_rows + [''] + SCALE_NOTES, {'scale': scale_targets}),
    ]


def render(raw: Dict[str, Any]) -> str:
    """Return the Markdown report of the graph benchmarks alone."""
    config = raw['config']
    lines = [f'# Graph benchmark ({"quick" if config["quick"] else "full"})', '',
             f'Machine: {platform.machine()}, {os.cpu_count()} cores, '
             f'{platform.python_implementation()} {platform.python_version()}; '
             f'{raw["seconds"]:.0f} s.']
    for title, markdown, _ in sections_from_raw(raw):
        lines += ['', f'## {title}', ''] + markdown
    return '\n'.join(lines)
