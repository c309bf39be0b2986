"""The benchmark tables in docs/: each suite has a block of ``docs/benchmarks.md``.

``docs/benchmarks.md`` holds one block per suite between ``<!-- bench:NAME -->`` and
``<!-- /bench:NAME -->``. A benchmark command that measures a suite calls
:func:`update_block` with its Markdown; the block is replaced (or appended) with a header that
says the command, the date and the machine, and the rest of the file is left as it is. So
``./scripts/bench --sections emps`` rewrites the EMPS tables only, and a quick or partial run
never leaves stale figures under a new date.
"""

from __future__ import annotations

import datetime
import os
from pathlib import Path
import platform
import re
import shlex
import sys
from typing import Optional, Sequence

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / 'docs' / 'benchmarks.md'
_HEADER = """# Benchmarks

Every table below is written by the command named above it, with the date and the machine it
ran on; rerun the command to refresh its block. The machines are shared 2-core VMs: figures
of time are medians and percentiles, and the load average is printed with them.
"""


def machine() -> str:
    """One line naming the CPU, the core count, the Python and the load average."""
    model = platform.machine()
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    try:
        load = ', '.join(f'{value:.2f}' for value in os.getloadavg())
    except OSError:
        load = 'unknown'
    return (f'{model}, {os.cpu_count()} cores, {platform.python_implementation()} '
            f'{platform.python_version()}, load average {load}')


def update_block(name: str, markdown: str, command: Optional[Sequence[str]] = None,
                 path: Path = DOC) -> Path:
    """Replace the block of suite ``name`` in ``path`` by ``markdown`` under a fresh header.

    Parameters
    ----------
    name : str
        The suite, e.g. ``'estimator'``; the block's markers are ``<!-- bench:name -->``.
    markdown : str
        The tables. A leading ``# `` heading is demoted to ``## `` to fit the file.
    command : sequence of str, optional
        The command line that measured it (default: this process's ``sys.argv``).
    path : Path
        The file (default ``docs/benchmarks.md``); created with its header if absent.

    Returns
    -------
    Path
        The file written.
    """
    words = list(command) if command is not None else [Path(sys.argv[0]).name, *sys.argv[1:]]
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')
    body = re.sub(r'^(#+) ', r'#\1 ', markdown.strip(), flags=re.M)
    block = (f'<!-- bench:{name} -->\n_Command: `{shlex.join(words)}`; {stamp}; '
             f'{machine()}._\n\n{body}\n<!-- /bench:{name} -->')
    text = path.read_text() if path.exists() else _HEADER
    pattern = re.compile(rf'<!-- bench:{re.escape(name)} -->.*?<!-- /bench:{re.escape(name)} -->',
                         re.S)
    if pattern.search(text):
        text = pattern.sub(lambda _: block, text)
    else:
        text = text.rstrip('\n') + '\n\n' + block
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text.rstrip('\n') + '\n')
    return path
