"""scripts/switch_bench.py on a tiny configuration: its tables, its block, its verdicts."""

import importlib
from pathlib import Path
import sys

SCRIPTS = Path(__file__).resolve().parents[1] / 'scripts'
if str(SCRIPTS) not in sys.path:
    sys.path.insert(0, str(SCRIPTS))
switch_bench = importlib.import_module('switch_bench')


def test_a_tiny_run_writes_its_block_with_the_noise_free_switch(tmp_path: Path,
                                                                capsys) -> None:
    doc = tmp_path / 'benchmarks.md'
    assert switch_bench.main(['--seeds', '1', '--duration', '0.1', '--jobs', '1',
                              '--doc', str(doc)]) == 0
    printed = capsys.readouterr().out
    text = doc.read_text()
    assert '<!-- bench:switch -->' in text and '<!-- /bench:switch -->' in text
    assert '_Command: `' in text
    # Noise-free, both estimators switch within 0.03 s with A and B exact to 1e-4, the stage
    # no later than the windows alone.
    exact = [line for line in printed.splitlines() if '| exact |' in line]
    assert len(exact) == 2
    for line in exact:
        cells = [cell.strip() for cell in line.split('|')[1:-1]]
        assert float(cells[2]) <= 0.03
        assert float(cells[3]) < 0.01 and float(cells[4]) < 0.01
    assert float(exact[1].split('|')[3]) <= float(exact[0].split('|')[3])
    # Nothing noisy switches within 0.1 s, and the verdicts say the target is missed.
    assert '| algebraic | 10 | 0 of 1 |' in printed
    assert printed.count('misses target 1') == 2
