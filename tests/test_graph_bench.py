"""The graph benchmark runs in its quick mode through ./scripts/bench and writes its tables.

Only that it runs and what it writes is checked: no rate, latency or target is asserted (the
figures depend on the machine and its load; they are the benchmark's output, not the test's).
"""

import json
import os
from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.graph


def test_graph_bench_quick_writes_every_section(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, str(ROOT / 'scripts' / 'bench.py'), '--quick', '--sections', 'graph',
         '--out', str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
        timeout=240, env=dict(os.environ))
    assert result.returncode == 0, result.stderr.decode(errors='replace')[-3000:]
    report = (tmp_path / 'bench.md').read_text()
    for title in ('The graph in lock-step against the raw rclpy ceiling',
                  'The graph in real time',
                  'Scale: 1 to 8 motors, each with its own driver and control process'):
        assert title in report
    assert 'Estimator benchmark' not in report
    single = 'SingleThreadedExecutor'
    for row in (f'| raw rclpy ceiling (3-hop JointState ping) | {single} | 3 |',
                f'| raw rclpy ceiling (3-hop JointState ping) | {single} | 1 |',
                f'| motor_sim + estimator + controller | {single} | 3 |',
                f'| motor_sim + estimator + controller | {single} | 1 |',
                f'| {single} | 3 | 1000 |', f'| {single} | 1 | 1000 |',
                f'| {single} | 3 | 200 |', '| 1 | 2 |', '| 2 | 4 |'):
        assert row in report
    assert 'failed' not in report, report
    raw = json.loads((tmp_path / 'bench.json').read_text())
    assert raw['config']['sections'] == ['graph']
    graph = raw['graph']
    assert graph['config']['quick'] is True
    assert set(graph['ceiling']) == {'single_1p', 'single_3p'}
    assert set(graph['realtime']) == {'single_3p_1000hz', 'single_1p_1000hz', 'single_3p_200hz'}
    assert set(graph['scale_realtime']) == set(graph['scale_lockstep']) == {'1', '2'}
    for run in (*graph['lockstep'].values(), *graph['realtime'].values(),
                graph['scale_realtime']['2']):
        assert run['status'] == 'done' and run['complete']
        assert all(loop['done'] for loop in run['loops'])
    assert len(graph['scale_realtime']['2']['loops']) == 2
    assert set(raw['graph_targets']) == {'lockstep', 'realtime', 'scale'}
    assert raw['graph_targets']['scale']['holds_up_to'] in (0, 1, 2)
    assert 'Holds the deadlines at 500 Hz up to' in report
