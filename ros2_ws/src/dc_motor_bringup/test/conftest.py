"""Test fixtures of this package: the workspace's shared in-process fixtures."""

from dc_motor_testing import (  # noqa: F401 - fixtures are found by name
    add_node, executor, ros_context, spin_until, wait_until)
