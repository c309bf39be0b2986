"""The soak command runs a short real-time loop and reports memory and latency.

No timing is asserted: the figures are the command's output, not the test's.
"""

import json
from pathlib import Path
import runpy
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_short_soak_reports_memory_of_every_process_and_latency(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, 'argv', ['soak.py', '--minutes', '0.1', '--out', str(tmp_path),
                                      '--no-docs'])
    with pytest.raises(SystemExit) as exit_info:
        runpy.run_path(str(ROOT / 'scripts' / 'soak.py'), run_name='__main__')
    assert exit_info.value.code == 0
    figures = json.loads((tmp_path / 'soak.json').read_text())
    # Real time runs the recommended deployment: motor_sim and adaptive_loop.
    assert {'bringup + recorder', 'motor_sim', 'adaptive_loop'} <= set(figures['memory'])
    assert figures['latency'], 'no latency report of the simulator in the bag'
    assert '| motor_sim |' in (tmp_path / 'soak.md').read_text()
