"""The benchmark command runs (quick mode) and writes its tables and raw figures.

Only that it runs and what it writes is checked; no benchmark figure is asserted.
"""

import json
from pathlib import Path
import runpy
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_bench_quick_writes_tables_and_json(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, 'argv', ['bench.py', '--quick', '--out', str(tmp_path)])
    with pytest.raises(SystemExit) as exit_info:
        runpy.run_path(str(ROOT / 'scripts' / 'bench.py'), run_name='__main__')
    assert exit_info.value.code == 0
    report = (tmp_path / 'bench.md').read_text()
    for title in ('The estimator against its targets', 'Identification, open loop',
                  'Identification, closed loop', 'peers over the algebraic estimator',
                  'State estimation', 'Issue 6 targets', 'The race to 1 %',
                  'The Cramer-Rao bound beside the results', 'Issue 15 target 3',
                  'Cost per sample'):
        assert title in report
    assert '| paper | noise-free |' in report
    raw = json.loads((tmp_path / 'bench.json').read_text())
    assert raw['config']['quick'] is True
    results = raw['results']
    assert {r['noise'] for r in results} == {0.0, 1e-3}
    assert {r['loop'] for r in results} == {'open', 'closed'}
    for run in results:
        assert set(run['identification']) == {'algebraic', 'numerical', 'svf', 'ekf', 'batch'}
        times = {'0.02', '0.1', '0.2', '0.4'}
        assert set(run['identification']['batch']['errors_at']) == times
        assert 'from' in run['states']
        if run['noise'] or run['counts']:
            assert set(run['bound']) == times
            assert all(value > 0.0 for at in run['bound'].values() for value in at.values())
        else:
            assert run['bound'] == {}
    assert raw['targets']
    assert set(raw['issue15_targets']) == {
        'beats_numerical_on_1pct_time', 'beats_svf_on_1pct_time', 'beats_ekf_on_1pct_time',
        'within_2x_of_batch, where the batch optimum is within 5 %'}
    assert raw['cost']['t_1s_us'] > 0.0


def test_emps_bench_quick_writes_the_table_and_json(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(ROOT / 'scripts'))
    import emps_bench
    assert emps_bench.main(['--quick', '--out', str(tmp_path)]) == 0
    raw = json.loads((tmp_path / 'emps.json').read_text())
    assert set(raw['files']) == {'DATA_EMPS'}
    final = raw['files']['DATA_EMPS']['final']
    assert set(final) >= {'A', 'B', 'mu', 'c'}
    assert raw['published']['A'] == pytest.approx(35.150652 / 95.1089)
    assert (tmp_path / 'DATA_EMPS' / 'identification.json').exists()


def test_a_suite_rewrites_only_its_block_of_the_benchmarks_doc(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(ROOT / 'scripts'))
    import benchmark_docs
    doc = tmp_path / 'benchmarks.md'
    benchmark_docs.update_block('emps', '# EMPS\n\n| a |\n|---|\n| 1 |', ['bench'], doc)
    benchmark_docs.update_block('graph', '## Graph\n\n| b |', ['bench', '--sections', 'graph'],
                                doc)
    benchmark_docs.update_block('emps', '# EMPS\n\n| a |\n|---|\n| 2 |', ['bench'], doc)
    text = doc.read_text()
    assert text.startswith('# Benchmarks')
    assert text.count('<!-- bench:emps -->') == 1 and '| 2 |' in text and '| 1 |' not in text
    assert '## EMPS' in text and '### Graph' in text
    assert '_Command: `bench --sections graph`' in text
    assert text.index('bench:emps') < text.index('bench:graph')
