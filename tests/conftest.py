"""Fixtures for the graph-level tests: one rclpy Context per test, and node processes.

The in-process fixtures come from ``dc_motor_testing``, shared by every test folder of
the workspace. Usage::

    def test_something(ros_context, add_node, wait_until, spin_until, node_process):
        process = node_process('dc_motor_sim', 'motor_sim', ['--ros-args', ...])
        probe = add_node(Node('probe', context=ros_context))
        wait_until(lambda: ('motor_sim', '/') in probe.get_node_names_and_namespaces(), ...)

- ``ros_context``: a fresh ``rclpy.Context`` initialized with the session's ROS_DOMAIN_ID
  (set by the top-level conftest.py). At teardown it fails the test if a node of this context
  is still alive, or if the test left the default context initialized.
- ``executor``: a ``SingleThreadedExecutor`` of that context.
- ``add_node(node, spin=True)``: adds the node to the executor (unless ``spin=False``) and
  destroys it at teardown; returns the node.
- ``spin_until(future, what, timeout_sec=20.0)``: spins until the future is done, else fails
  the test naming ``what``. The timeout only bounds a hang; nothing is asserted about time.
- ``wait_until(predicate, what, timeout_sec=20.0)``: completes a Future from a 10 ms wall
  timer once ``predicate()`` is true (discovery, graph changes), spinning meanwhile.
- ``node_process(package, executable, args)``: starts ``<prefix>/lib/<package>/<executable>``
  (found as ``ros2 run`` finds it) in its own session with stdout and stderr in files; returns
  a ``NodeProcess``. Teardown SIGKILLs the process group if the test left it running.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
import signal
import subprocess
from typing import Callable, Iterator, List, Optional, Sequence, TypeVar

from ament_index_python.packages import get_package_prefix
from dc_motor_testing import (  # noqa: F401 - fixtures are found by name
    add_node, executor, ros_context, spin_until, wait_until)
import pytest
from rclpy.node import Node

NodeT = TypeVar('NodeT', bound=Node)

# Period [s] of the wall timer that polls a wait_until predicate.
_POLL_PERIOD = 0.01


@dataclass
class NodeProcess:
    """A node executable running in its own session (process group = its pid)."""

    process: 'subprocess.Popen[bytes]'
    stdout_path: Path
    stderr_path: Path

    @property
    def stderr(self) -> str:
        return self.stderr_path.read_text(errors='replace')

    @property
    def stdout(self) -> str:
        return self.stdout_path.read_text(errors='replace')

    def interrupt(self, timeout_sec: float = 15.0) -> Optional[int]:
        """SIGINT the process group, as Ctrl-C would; the exit code, or None if it hangs."""
        return self.send(signal.SIGINT, timeout_sec)

    def send(self, signum: int, timeout_sec: float = 15.0) -> Optional[int]:
        """Send a signal to the process group; the exit code, or None if it does not exit."""
        if self.process.poll() is None:
            os.killpg(self.process.pid, signum)
        try:
            return self.process.wait(timeout=timeout_sec)
        except subprocess.TimeoutExpired:
            return None

    def wait(self, timeout_sec: float = 30.0) -> Optional[int]:
        """Wait for the process to exit; the exit code, or None if it is still running."""
        try:
            return self.process.wait(timeout=timeout_sec)
        except subprocess.TimeoutExpired:
            return None


def executable_path(package: str, executable: str) -> str:
    """<prefix>/lib/<package>/<executable>, resolved through the ament index like ros2 run."""
    return os.path.join(get_package_prefix(package), 'lib', package, executable)


@pytest.fixture
def node_process(tmp_path: Path) -> Iterator[Callable[..., NodeProcess]]:
    """Start node executables; kill whatever the test left running."""
    started: List[NodeProcess] = []

    def start(package: str, executable: str, args: Sequence[str] = ()) -> NodeProcess:
        index = len(started)
        stdout_path = tmp_path / f'{executable}-{index}.stdout'
        stderr_path = tmp_path / f'{executable}-{index}.stderr'
        with open(stdout_path, 'wb') as stdout, open(stderr_path, 'wb') as stderr:
            process = subprocess.Popen(
                [executable_path(package, executable), *args], stdout=stdout, stderr=stderr,
                stdin=subprocess.DEVNULL, start_new_session=True)
        started.append(NodeProcess(process, stdout_path, stderr_path))
        return started[-1]

    try:
        yield start
    finally:
        for node in started:
            if node.process.poll() is None:
                os.killpg(node.process.pid, signal.SIGKILL)
                node.process.wait()
