"""
Launch the MRAC-OBA loop: plant, baseline and augmenter.

    ros2 launch mrac_altitude mrac_altitude.launch.py [lockstep:=true] [namespace:=uav1]
        [composed:=true]

By default one process per node (isolation; what a real vehicle uses).
``composed:=true`` runs the three nodes in one process instead (the ``loop``
executable, one executor: faster, for simulation campaigns); the node names,
topics and parameters are the same.  Machines without ros2 launch:
``ros2 run mrac_altitude bringup [--composed]`` does the same.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Return the three nodes (or the composed loop) with the shipped parameters."""
    params = os.path.join(get_package_share_directory('mrac_altitude'), 'config',
                          'mrac_altitude.yaml')
    lockstep = LaunchConfiguration('lockstep')
    namespace = LaunchConfiguration('namespace')
    composed = LaunchConfiguration('composed')
    separate = UnlessCondition(composed)
    return LaunchDescription([
        DeclareLaunchArgument('lockstep', default_value='false',
                              description='plant publishes /clock and waits for every answer'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the whole loop'),
        DeclareLaunchArgument('composed', default_value='false',
                              description='all nodes in one process (the loop executable)'),
        Node(package='mrac_altitude', executable='plant', name='plant', namespace=namespace,
             parameters=[params, {'lockstep': lockstep}], output='screen',
             condition=separate),
        Node(package='mrac_altitude', executable='baseline', name='baseline',
             namespace=namespace, parameters=[params, {'use_sim_time': lockstep}],
             output='screen', condition=separate),
        Node(package='mrac_altitude', executable='augmenter', name='augmenter',
             namespace=namespace, parameters=[params, {'use_sim_time': lockstep}],
             output='screen', condition=separate),
        # No name=: it would rename every node of the process.  The parameters apply
        # to all three nodes; the lockstep plant ignores use_sim_time (it is the clock).
        Node(package='mrac_altitude', executable='loop', namespace=namespace,
             parameters=[params, {'lockstep': lockstep, 'use_sim_time': lockstep}],
             output='screen', condition=IfCondition(composed)),
    ])
