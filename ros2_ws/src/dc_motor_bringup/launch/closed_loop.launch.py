"""Closed loop with a full ROS 2 install: motor_sim, estimator and controller.

    ros2 launch dc_motor_bringup closed_loop.launch.py scenario:=paper_noisy duration:=1.5

The same three nodes with the same parameter files as ``python -m dc_motor_bringup.bringup``:
each gets its package's config/<node>.yaml, then the scenario (a name in
share/dc_motor_bringup/config/scenarios or a path), then the bring-up's overrides
(``dc_motor_bringup.graph_plan.node_overrides``). Nothing is recorded: the lock-step simulator
waits
for ``wait_for_subscribers`` encoder subscribers (2: estimator and controller); to record,
start ``ros2 bag record -a -s mcap`` and launch with ``wait_for_subscribers:=3``, or use the
bring-up, whose recorder loses nothing.
"""

from dc_motor_bringup.graph_plan import node_overrides, plan_graph, resolve_scenario
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context, *args, **kwargs):
    plan = plan_graph(
        resolve_scenario(LaunchConfiguration('scenario').perform(context)),
        float(LaunchConfiguration('duration').perform(context)),
        LaunchConfiguration('realtime').perform(context).lower() == 'true',
        recorder=False)
    wait = int(LaunchConfiguration('wait_for_subscribers').perform(context))
    actions = []
    for node in plan.nodes:
        overrides = dict(node_overrides(node.node_name, plan.duration_s, plan.realtime,
                                        recorder=False))
        if 'sample_time' in node.overrides:  # the estimator's: the simulator's period
            overrides['sample_time'] = node.overrides['sample_time']
        if 'lockstep.wait_for_subscribers' in overrides:
            overrides['lockstep.wait_for_subscribers'] = wait
        actions.append(Node(
            package=node.package, executable=node.executable, name=node.node_name,
            parameters=[*(str(path) for path in node.params_files), overrides],
            output='screen'))
    return actions


def generate_launch_description():
    """Arguments scenario, duration, realtime, wait_for_subscribers; the three nodes."""
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='paper_noise_free',
                              description='scenario name or parameter file'),
        DeclareLaunchArgument('duration', default_value='1.5',
                              description='simulated time [s]'),
        DeclareLaunchArgument('realtime', default_value='false',
                              description='true: wall clock instead of lock-step'),
        DeclareLaunchArgument('wait_for_subscribers', default_value='2',
                              description='encoder subscribers the lock-step sim waits for'),
        OpaqueFunction(function=_nodes),
    ])
