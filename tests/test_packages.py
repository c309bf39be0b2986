"""Every package.xml declares what its code and its tests import, and the packages form no cycle.

The workspace's own packages and the ROS packages (message packages, rclpy, ament_index_python)
are checked by name; pure-Python dependencies (numpy, yaml, ...) by their rosdep keys. Imports
without a rosdep key (rosbags and mcap from pip, launch and launch_ros of the launch file,
setuptools of setup.py) are not checked.
"""

import ast
from pathlib import Path
from typing import Dict, Set
import xml.etree.ElementTree as ElementTree

import pytest

SRC = Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src'
PACKAGES = sorted(path.parent.name for path in SRC.glob('*/package.xml'))
#: Import name -> package.xml key, for what is not a ROS package of the same name.
ROSDEP_KEYS = {'numpy': 'python3-numpy', 'yaml': 'python3-yaml', 'scipy': 'python3-scipy',
               'matplotlib': 'python3-matplotlib', 'pytest': 'python3-pytest',
               'hypothesis': 'python3-hypothesis'}
ROS_PACKAGES = {'rclpy', 'sensor_msgs', 'std_msgs', 'std_srvs', 'diagnostic_msgs',
                'rcl_interfaces', 'builtin_interfaces', 'rosgraph_msgs', 'ament_index_python'}


def _dependencies(package: str) -> Dict[str, Set[str]]:
    root = ElementTree.parse(SRC / package / 'package.xml').getroot()
    found: Dict[str, Set[str]] = {'exec': set(), 'test': set()}
    for tag, kind in (('exec_depend', 'exec'), ('depend', 'exec'), ('test_depend', 'test')):
        found[kind].update(element.text or '' for element in root.iter(tag))
    return found


def _imports(paths: Set[Path]) -> Set[str]:
    names: Set[str] = set()
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(alias.name.split('.')[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split('.')[0])
    return names


def _declared_key(name: str) -> str:
    if name in PACKAGES or name in ROS_PACKAGES:
        return name
    return ROSDEP_KEYS.get(name, '')


@pytest.mark.parametrize('package', PACKAGES)
def test_package_xml_declares_every_import(package: str) -> None:
    deps = _dependencies(package)
    code = set((SRC / package / package).rglob('*.py'))
    code |= set((SRC / package / 'launch').glob('*.py'))
    tests = set((SRC / package / 'test').glob('*.py'))
    for paths, allowed in ((code, deps['exec']), (tests, deps['exec'] | deps['test'])):
        for name in sorted(_imports(paths)):
            key = _declared_key(name)
            if key and name != package:
                assert key in allowed, f'{package} imports {name}: declare {key}'


def test_the_packages_form_no_cycle() -> None:
    graph = {p: {d for kind in _dependencies(p).values() for d in kind if d in PACKAGES}
             for p in PACKAGES}
    done: Set[str] = set()

    def visit(package: str, path: tuple) -> None:
        assert package not in path, 'dependency cycle: ' + ' -> '.join(path + (package,))
        if package in done:
            return
        for dep in graph[package]:
            visit(dep, path + (package,))
        done.add(package)

    for package in PACKAGES:
        visit(package, ())
    # The plant and the estimator depend on the common plumbing only; the controller may also
    # run the estimator in its process; nothing at run time depends on the tools.
    for core in ('dc_motor_sim', 'algebraic_estimator'):
        assert _dependencies(core)['exec'] & set(PACKAGES) == {'dc_motor_common'}, core
    assert _dependencies('adaptive_pd')['exec'] & set(PACKAGES) <= {
        'dc_motor_common', 'algebraic_estimator'}
    assert not any('dc_motor_bringup' in _dependencies(p)['exec'] for p in PACKAGES)
