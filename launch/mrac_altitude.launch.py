"""
Launch the MRAC-OBA loop: plant, baseline and augmenter (and the estimator).

    ros2 launch mrac_altitude mrac_altitude.launch.py [lockstep:=true] [namespace:=uav1]
        [composed:=true] [estimator:=true]

By default one process per node (isolation; what a real vehicle uses).
``composed:=true`` runs the three nodes in one process instead (the ``loop``
executable, one executor: faster, for simulation campaigns); the node names,
topics and parameters are the same.  Machines without ros2 launch:
``ros2 run mrac_altitude bringup [--composed]`` does the same.  The nodes, the
arguments and their defaults come from ``mrac_altitude.ros.startup``, which
bringup and the loop executable read too.  ``estimator:=true`` adds the state
estimator (for a scenario with a ``state_filter``: give the estimator the
plant's scenario in the parameter file).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import AndSubstitution, LaunchConfiguration, NotSubstitution
from launch_ros.actions import Node
from mrac_altitude.ros.startup import (clock_parameters, COMPOSED_EXECUTABLE, ESTIMATOR,
                                       LAUNCH_ARGUMENTS, LOOP_NODES, PARAMS_FILE)


def generate_launch_description():
    """Return the three nodes, the estimator if asked (or the composed loop), parameterised."""
    params = os.path.join(get_package_share_directory('mrac_altitude'), *PARAMS_FILE)
    lockstep = LaunchConfiguration('lockstep')
    namespace = LaunchConfiguration('namespace')
    composed = LaunchConfiguration('composed')
    estimator = LaunchConfiguration('estimator')
    clock = clock_parameters(lockstep)
    arguments = [DeclareLaunchArgument(name, default_value=default, description=text)
                 for name, (default, text) in LAUNCH_ARGUMENTS.items()]
    separate = [Node(package='mrac_altitude', executable=name, name=name, namespace=namespace,
                     parameters=[params, clock[name]], output='screen',
                     condition=UnlessCondition(composed))
                for name in LOOP_NODES]
    separate.append(Node(package='mrac_altitude', executable=ESTIMATOR, name=ESTIMATOR,
                         namespace=namespace, parameters=[params, clock[ESTIMATOR]],
                         output='screen', condition=IfCondition(AndSubstitution(
                             estimator, NotSubstitution(composed)))))
    # No name=: it would rename every node of the process.  The parameters apply
    # to all three nodes; the lockstep plant ignores use_sim_time (it is the clock).
    together = [Node(package='mrac_altitude', executable=COMPOSED_EXECUTABLE,
                     namespace=namespace, arguments=flags,
                     parameters=[params, {**clock['plant'], **clock['baseline']}],
                     output='screen', condition=IfCondition(AndSubstitution(composed, when)))
                for flags, when in (([], NotSubstitution(estimator)),
                                    (['--estimator'], estimator))]
    return LaunchDescription(arguments + separate + together)
