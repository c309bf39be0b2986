"""A long real-time run of the closed loop: memory of every process and latency over time.

Run with ``./scripts/soak`` (``--minutes M``, default 10, ``--rate HZ``, default 1000,
``--out DIR``). It starts the bring-up in real time in the recommended deployment (motor_sim,
adaptive_loop and the recorder), samples the resident memory of each process once a second
from ``/proc``, and after the run reads the simulator's ``/diagnostics`` from the bag:
sample-to-command latency (median, p99, max of each 1 s window) and the late and missed
deadlines. It prints a Markdown table, writes ``soak.md`` and ``soak.json`` and the ``soak``
block of ``docs/benchmarks.md`` (``--no-docs`` leaves it).

The targets (issue 17): memory growth at most ``RSS_SLOPE_TARGET`` per process after
start-up, at most ``MISSED_TARGET`` of the deadlines missed, and no latency drift: the change
of the windows' median latency over the run (the fitted slope times the run's length) within
the spread of the window medians themselves (their interquartile range), below which a drift
cannot be told from the load's own variation.
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import time
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

PAGE_KB = os.sysconf('SC_PAGE_SIZE') / 1024.0
RSS_SLOPE_TARGET = 0.5  # MB/min
MISSED_TARGET = 0.001  # fraction of the deadlines


def children(pid: int) -> Dict[int, str]:
    """Return the processes whose parent is ``pid``: pid -> executable name."""
    out: Dict[int, str] = {}
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f'/proc/{entry}/stat').read_text()
            cmdline = Path(f'/proc/{entry}/cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        # The command name may contain spaces and parentheses: the fields follow the last ')'.
        fields = stat[stat.rfind(')') + 2:].split()
        if int(fields[1]) == pid:
            name = next((Path(arg.decode()).name for arg in cmdline[:2]
                         if arg and not arg.endswith(b'python3') and not arg.endswith(b'python')),
                        'process')
            out[int(entry)] = name
    return out


def resident_mb(pid: int) -> Optional[float]:
    """Return the resident memory of a process, MB, or None once it has gone."""
    try:
        pages = int(Path(f'/proc/{pid}/statm').read_text().split()[1])
    except (OSError, IndexError, ValueError):
        return None
    return pages * PAGE_KB / 1024.0


def slope_per_minute(times: Sequence[float], values: Sequence[float]) -> float:
    """Return the least-squares slope of values against time, per minute."""
    if len(times) < 2:
        return float('nan')
    return float(np.polyfit(np.asarray(times) / 60.0, np.asarray(values), 1)[0])


def scenario_file(out: Path, rate: float) -> Path:
    """Write the parameter overlay that sets the sample rate of the simulator and estimator."""
    path = out / 'soak_scenario.yaml'
    sample_time = 1.0 / rate
    path.write_text(
        '# soak: the paper scenario in real time at the soak rate\n'
        '/**/motor_sim:\n  ros__parameters:\n'
        f'    sample_time: {sample_time!r}\n'
        '    encoder:\n      noise_std: 1.0e-3\n      seed: 1\n'
        '/**/estimator:\n  ros__parameters:\n'
        f'    sample_time: {sample_time!r}\n')
    return path


def latency_windows(bag: Path) -> List[Dict[str, float]]:
    """Return the simulator's diagnostics reports from the bag, in order."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores

    store = get_typestore(Stores.ROS2_JAZZY)
    rows: List[Dict[str, float]] = []
    with AnyReader([bag], default_typestore=store) as reader:
        connections = [c for c in reader.connections if c.topic == '/diagnostics']
        for connection, stamp, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            for status in msg.status:
                if status.hardware_id != 'dc_motor_sim':
                    continue
                values = {kv.key: kv.value for kv in status.values}
                row = {'t': stamp / 1e9}
                for key in ('latency_median_ms', 'latency_p99_ms', 'latency_max_ms',
                            'late_commands', 'deadline_misses', 'deadlines', 'sim_time'):
                    try:
                        row[key] = float(values.get(key, 'nan'))
                    except ValueError:
                        row[key] = float('nan')
                rows.append(row)
    return rows


def run(minutes: float, rate: float, out: Path) -> Tuple[int, Dict[str, object]]:
    """Run the soak; return the bring-up's exit code and the figures."""
    out.mkdir(parents=True, exist_ok=True)
    duration = minutes * 60.0
    command = [sys.executable, '-m', 'dc_motor_bringup.bringup', '--realtime', '--scenario',
               str(scenario_file(out, rate)), '--duration', repr(duration), '--out',
               str(out / 'run'), '--force', '--quiet', '--timeout', repr(duration + 120.0)]
    process = subprocess.Popen(command)
    start = time.monotonic()
    memory: Dict[str, List[Tuple[float, float]]] = {}
    names = {process.pid: 'bringup + recorder'}
    next_print = start + 30.0
    while process.poll() is None:
        names.update({pid: name for pid, name in children(process.pid).items()
                      if pid not in names})
        now = time.monotonic() - start
        for pid, name in names.items():
            rss = resident_mb(pid)
            if rss is not None:
                memory.setdefault(name, []).append((now, rss))
        if time.monotonic() >= next_print:
            print(f'[soak] {now:.0f} s of {duration:.0f} s', file=sys.stderr, flush=True)
            next_print += 30.0
        time.sleep(1.0)
    code = process.wait()
    bag = out / 'run' / 'bag'
    windows = latency_windows(bag) if bag.exists() else []
    figures: Dict[str, object] = {'minutes': minutes, 'rate_hz': rate, 'exit_code': code,
                                  'memory': {}, 'latency': windows}
    for name, series in memory.items():
        # The first seconds are start-up (imports, discovery): growth is judged after them.
        steady = [(t, v) for t, v in series if t >= 10.0] or series
        figures['memory'][name] = {  # type: ignore[index]
            'start_mb': steady[0][1], 'end_mb': steady[-1][1],
            'max_mb': max(v for _, v in series),
            'slope_mb_per_min': slope_per_minute([t for t, _ in steady],
                                                 [v for _, v in steady])}
    return code, figures


def _met(ok: bool) -> str:
    return 'yes' if ok else '**no**'


def report(figures: Dict[str, object]) -> str:
    """Return the Markdown report."""
    lines = [f'Soak: real time at {figures["rate_hz"]:g} Hz for {figures["minutes"]:g} min '
             f'(bring-up exit code {figures["exit_code"]}).', '',
             '| process | RSS after start-up, MB | RSS at the end, MB | max, MB | slope, MB/min |',
             '|---|---|---|---|---|']
    for name, m in figures['memory'].items():  # type: ignore[attr-defined]
        lines.append(f'| {name} | {m["start_mb"]:.1f} | {m["end_mb"]:.1f} | '
                     f'{m["max_mb"]:.1f} | {m["slope_mb_per_min"]:+.2f} |')
    windows = [w for w in figures['latency']  # type: ignore[union-attr]
               if np.isfinite(w['latency_median_ms'])]
    lines += ['', '| part of the run | reports | latency median, ms | p99, ms | max, ms |',
              '|---|---|---|---|---|']
    if windows:
        thirds = np.array_split(np.arange(len(windows)), 3)
        for label, idx in zip(('first third', 'middle third', 'last third'), thirds):
            if idx.size == 0:
                continue
            part = [windows[i] for i in idx]
            lines.append(
                f'| {label} | {len(part)} | '
                f'{np.median([w["latency_median_ms"] for w in part]):.3f} | '
                f'{np.median([w["latency_p99_ms"] for w in part]):.3f} | '
                f'{max(w["latency_max_ms"] for w in part):.3f} |')
        slope = slope_per_minute([w['t'] for w in windows],
                                 [w['latency_median_ms'] for w in windows])
        medians = np.array([w['latency_median_ms'] for w in windows])
        spread = float(np.subtract(*np.percentile(medians, [75, 25])))
        drift = slope * (windows[-1]['t'] - windows[0]['t']) / 60.0
        last = windows[-1]
        missed = (last['deadline_misses'] / last['deadlines']
                  if np.isfinite(last.get('deadlines', np.nan)) and last['deadlines'] > 0
                  else float('nan'))
        slopes = [m['slope_mb_per_min'] for m in figures['memory'].values()  # type: ignore
                  if np.isfinite(m['slope_mb_per_min'])]
        growth = max(slopes, default=float('nan'))
        lines += ['', f'Latency median slope: {slope:+.4f} ms/min, a change of {drift:+.3f} ms '
                  f'over the run against a spread (IQR) of the window medians of {spread:.3f} '
                  f'ms. Late commands {last["late_commands"]:g}, missed deadlines '
                  f'{last["deadline_misses"]:g} of {last.get("deadlines", float("nan")):g} '
                  f'({100 * missed:.3f} %; cumulative, at sim time {last["sim_time"]:.1f} s).',
                  '', '| target | measured | met |', '|---|---|---|',
                  f'| RSS growth <= {RSS_SLOPE_TARGET:g} MB/min (every process) | '
                  f'{growth:+.2f} MB/min | {_met(growth <= RSS_SLOPE_TARGET)} |',
                  f'| no latency drift (change within the IQR) | {drift:+.3f} ms | '
                  f'{_met(abs(drift) <= spread)} |',
                  f'| missed deadlines <= {100 * MISSED_TARGET:g} % | {100 * missed:.3f} % | '
                  f'{_met(missed <= MISSED_TARGET)} |']
    else:
        lines.append('| (no latency report in the bag) | 0 | - | - | - |')
    return '\n'.join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--minutes', type=float, default=10.0, help='length of the run')
    parser.add_argument('--rate', type=float, default=1000.0, help='sample rate, Hz')
    parser.add_argument('--out', type=Path, default=Path('out/soak'), help='output folder')
    parser.add_argument('--no-docs', action='store_true',
                        help='leave docs/benchmarks.md as it is')
    args = parser.parse_args(argv)
    code, figures = run(args.minutes, args.rate, args.out)
    table = report(figures)
    print(table)
    (args.out / 'soak.md').write_text(table + '\n')
    (args.out / 'soak.json').write_text(json.dumps(figures, indent=1))
    if not args.no_docs and code == 0:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from benchmark_docs import update_block

        update_block('soak', '# Soak\n\n' + table,
                     ['./scripts/soak', *(argv if argv is not None else sys.argv[1:])])
    return code


if __name__ == '__main__':
    sys.exit(main())
