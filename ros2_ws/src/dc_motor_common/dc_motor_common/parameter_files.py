"""ROS 2 parameter files (``--params-file``) read as rcl reads them, without rclpy.

The bring-up, the offline tools and the tests need the values a node gets from its YAML
files before (or without) starting it; ``node_parameters`` applies rcl's matching rules
(``/**``, ``*``, nested namespaces, files in order) to them.
"""

from __future__ import annotations

from pathlib import Path
import re
from typing import Any, Dict, List, Sequence, Tuple

import yaml

__all__ = ['node_parameters']


def _key_pattern(key: str) -> 're.Pattern[str]':
    """Regex of a node key of a ROS parameter file (rcl's rules: ``/**``, ``*``).

    A key without a leading slash names a node in the root namespace, ``**`` matches any
    number of namespace tokens and ``*`` any part of one token.
    """
    key = key if key.startswith('/') else '/' + key
    parts = []
    for token in key.strip('/').split('/'):
        if token == '**':
            parts.append('(?:/[^/]+)*')
        else:
            parts.append('/' + '[^/]*'.join(re.escape(piece) for piece in token.split('*')))
    return re.compile(''.join(parts) + '$')


def _flatten(values: Dict[str, Any], prefix: str = '') -> Dict[str, Any]:
    flat: Dict[str, Any] = {}
    for key, value in values.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def _sections(data: Dict[str, Any], prefix: str = '') -> List[Tuple[str, Dict[str, Any]]]:
    """(node key, ros__parameters) of a parameter file, nested namespaces expanded."""
    found = []
    for key, value in data.items():
        if not isinstance(value, dict):
            continue
        name = f'{prefix}/{str(key).strip("/")}' if prefix else str(key)
        if 'ros__parameters' in value:
            found.append((name, value['ros__parameters'] or {}))
        else:
            found.extend(_sections(value, name))
    return found


def node_parameters(files: Sequence[Path], node_fqn: str) -> Dict[str, Any]:
    """Return what ``--params-file`` of ``files`` (in order) give the node ``node_fqn``.

    Parameters
    ----------
    files : sequence of Path
        ROS 2 parameter files.
    node_fqn : str
        Fully qualified node name, e.g. ``'/motor_sim'``.

    Returns
    -------
    dict
        Flat parameter names (``'encoder.noise_std'``) to values.

    Raises
    ------
    ValueError
        If a file is not a ROS parameter file.

    Notes
    -----
    rcl's rules, checked against the nodes in tests/test_closed_loop.py: the files are merged
    into one table of node keys in the order each key first appears (a later file updates
    the values of a key it repeats), and the keys that match the node are applied in that
    order. So a ``/**`` of the package's config YAML comes before a ``/**/motor_sim`` of the
    scenario, whatever the scenario's own ``/**`` says.
    """
    table: Dict[str, Dict[str, Any]] = {}
    for path in files:
        data = yaml.safe_load(Path(path).read_text()) or {}
        if not isinstance(data, dict):
            raise ValueError(f'{path} is not a ROS parameter file')
        for key, section in _sections(data):
            if not isinstance(section, dict):
                raise ValueError(f'{path}: ros__parameters of {key} is not a mapping')
            name = key if key.startswith('/') else '/' + key
            table.setdefault(name, {}).update(_flatten(section))
    values: Dict[str, Any] = {}
    for key, section in table.items():
        if _key_pattern(key).match(node_fqn):
            values.update(section)
    return values
