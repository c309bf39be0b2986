"""The benchmark command runs (quick mode) and writes its table and raw figures."""

import json
from pathlib import Path
import runpy
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_bench_quick_writes_table_and_json(tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, 'argv', ['bench.py', '--quick', '--out', str(tmp_path)])
    with pytest.raises(SystemExit) as exit_info:
        runpy.run_path(str(ROOT / 'scripts' / 'bench.py'), run_name='__main__')
    assert exit_info.value.code == 0
    table = (tmp_path / 'bench.md').read_text()
    assert '| paper | noise-free |' in table
    raw = json.loads((tmp_path / 'bench.json').read_text())
    assert {r['noise'] for r in raw['results']} == {0.0, 1e-3}
    assert raw['cost']['t_1s_us'] > 0.0
