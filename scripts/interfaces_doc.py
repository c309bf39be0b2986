#!/usr/bin/env python3
"""Write the parameter tables of docs/interfaces.md from the nodes' settings declarations.

Usage::

    source scripts/_env.sh
    python scripts/interfaces_doc.py            # rewrite the tables in docs/interfaces.md
    python scripts/interfaces_doc.py --check    # exit 1 if a table is not up to date

Each node's table stands between ``<!-- parameters:NODE -->`` and ``<!-- /parameters:NODE -->``
and lists every ROS parameter the node declares, in the order it declares them: name, ROS
type, default, unit, the descriptor's range with the further constraints, whether it is
read-only, and its description, all from the fields of the settings dataclasses
(``dc_motor_common.parameters``). The rest of the file is left as it is; a node whose markers
are missing gets its table appended, and a missing file is created.
"""

from __future__ import annotations

import argparse
import importlib
import math
from pathlib import Path
import re
import sys
from typing import Any, List, Optional, Sequence, Tuple

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / 'docs' / 'interfaces.md'
# (node name, module holding its PARAMETERS).
NODES: Tuple[Tuple[str, str], ...] = (
    ('motor_sim', 'dc_motor_sim.settings'),
    ('estimator', 'algebraic_estimator.settings'),
    ('controller', 'adaptive_pd.settings'),
)
_HEADER = """# Interfaces: topics, messages, parameters, failure behaviour

Parameter tables between `<!-- parameters:NODE -->` markers are written by
`python scripts/interfaces_doc.py` from the settings' declarations.
"""


def _number(value: float) -> str:
    """Return a bound or default as a reader writes it: 0.001, 1e-09, 1.0e+09, inf."""
    if math.isinf(value):
        return 'inf' if value > 0 else '-inf'
    if isinstance(value, float) and abs(value) >= 1e6:
        return f'{value:.1e}'
    return repr(value)


def _default(value: object) -> str:
    if isinstance(value, bool):
        return '`true`' if value else '`false`'
    if isinstance(value, str):
        return f"`'{value}'`"
    if isinstance(value, float) and math.isinf(value):
        return '`.inf`' if value > 0 else '`-.inf`'
    return f'`{_number(value)}`' if isinstance(value, (int, float)) else f'`{value!r}`'


def _cell(text: str) -> str:
    """Return text that is safe inside a Markdown table cell."""
    return text.replace('|', '\\|')


def table(parameters: Any) -> str:
    """Return the Markdown table of a ``ParameterSet``."""
    lines = ['| parameter | type | default | unit | range | read-only | description |',
             '|---|---|---|---|---|---|---|']
    for item in parameters:
        spec = item.spec
        bounds = item.bounds
        allowed = [] if bounds is None else [f'[{_number(bounds[0])}, {_number(bounds[1])}]']
        if spec.constraints:
            allowed.append(spec.constraints)
        lines.append('| ' + ' | '.join((
            f'`{item.name}`', item.type_name, _default(item.default), _cell(spec.unit),
            _cell('; '.join(allowed)), 'yes' if spec.read_only else 'no',
            _cell(spec.description))) + ' |')
    return '\n'.join(lines)


def render(text: str, tables: Sequence[Tuple[str, str]]) -> str:
    """Return ``text`` with each node's block replaced (or appended) by its table."""
    for node, body in tables:
        start, end = f'<!-- parameters:{node} -->', f'<!-- /parameters:{node} -->'
        block = f'{start}\n{body}\n{end}'
        pattern = re.compile(re.escape(start) + r'.*?' + re.escape(end), re.DOTALL)
        if pattern.search(text):
            text = pattern.sub(lambda _: block, text, count=1)
        else:
            text = text.rstrip('\n') + f'\n\n## Parameters of `{node}`\n\n{block}\n'
    return text


def node_tables() -> List[Tuple[str, str]]:
    """(node, table) of every node, from the PARAMETERS of its settings module."""
    return [(node, table(importlib.import_module(module).PARAMETERS))
            for node, module in NODES]


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Rewrite the tables, or with ``--check`` tell whether they are up to date.

    Returns
    -------
    int
        0 if written or up to date, 1 if ``--check`` found a table out of date.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--check', action='store_true',
                        help='change nothing; exit 1 if a table is not up to date')
    parser.add_argument('--doc', type=Path, default=DOC, help='the file (default: %(default)s)')
    options = parser.parse_args(argv)
    current = options.doc.read_text() if options.doc.exists() else _HEADER
    updated = render(current, node_tables())
    if options.check:
        if updated != current or not options.doc.exists():
            print(f'{options.doc} is not up to date: run python scripts/interfaces_doc.py',
                  file=sys.stderr)
            return 1
        return 0
    if updated != current or not options.doc.exists():
        options.doc.parent.mkdir(parents=True, exist_ok=True)
        options.doc.write_text(updated)
        print(f'wrote {options.doc}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
