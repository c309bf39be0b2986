"""docs/interfaces.md carries the parameter tables its script writes from the declarations."""

from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / 'scripts' / 'interfaces_doc.py'


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=ROOT, text=True,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=120.0,
                          check=False)


def test_the_parameter_tables_are_up_to_date() -> None:
    result = run('--check')
    assert result.returncode == 0, result.stdout


def test_every_declared_parameter_has_a_row() -> None:
    from adaptive_pd.settings import PARAMETERS as CONTROLLER
    from algebraic_estimator.settings import PARAMETERS as ESTIMATOR
    from dc_motor_sim.settings import PARAMETERS as MOTOR_SIM

    text = (ROOT / 'docs' / 'interfaces.md').read_text()
    for node, parameters in (('motor_sim', MOTOR_SIM), ('estimator', ESTIMATOR),
                             ('controller', CONTROLLER)):
        block = text.split(f'<!-- parameters:{node} -->')[1].split(
            f'<!-- /parameters:{node} -->')[0]
        rows = [line.split('|')[1].strip().strip('`') for line in block.splitlines()
                if line.startswith('| `')]
        assert rows == list(parameters.names), node


def test_a_stale_or_missing_block_is_rewritten_and_the_rest_kept(tmp_path: Path) -> None:
    doc = tmp_path / 'interfaces.md'
    doc.write_text('# Interfaces\n\nTopics.\n\n<!-- parameters:motor_sim -->\nstale row\n'
                   '<!-- /parameters:motor_sim -->\n\nBad input: held.\n')
    assert run('--check', '--doc', str(doc)).returncode == 1
    assert 'stale row' in doc.read_text()  # --check changes nothing
    assert run('--doc', str(doc)).returncode == 0
    text = doc.read_text()
    assert text.startswith('# Interfaces\n\nTopics.\n\n<!-- parameters:motor_sim -->\n| ')
    assert 'stale row' not in text and '\n\nBad input: held.\n' in text
    assert '## Parameters of `controller`\n\n<!-- parameters:controller -->\n| ' in text
    assert run('--check', '--doc', str(doc)).returncode == 0
    created = tmp_path / 'new' / 'interfaces.md'
    assert run('--doc', str(created)).returncode == 0
    assert '<!-- parameters:estimator -->' in created.read_text()
