"""
Launch the MRAC-OBA loop: plant, baseline and augmenter, one process each.

    ros2 launch mrac_altitude mrac_altitude.launch.py [lockstep:=true] [namespace:=uav1]

Machines without ros2 launch: ``ros2 run mrac_altitude bringup`` does the same.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Return the three nodes with the shipped parameters."""
    params = os.path.join(get_package_share_directory('mrac_altitude'), 'config',
                          'mrac_altitude.yaml')
    lockstep = LaunchConfiguration('lockstep')
    namespace = LaunchConfiguration('namespace')
    return LaunchDescription([
        DeclareLaunchArgument('lockstep', default_value='false'),
        DeclareLaunchArgument('namespace', default_value=''),
        Node(package='mrac_altitude', executable='plant', name='plant', namespace=namespace,
             parameters=[params, {'lockstep': lockstep}], output='screen'),
        Node(package='mrac_altitude', executable='baseline', name='baseline',
             namespace=namespace, parameters=[params, {'use_sim_time': lockstep}],
             output='screen'),
        Node(package='mrac_altitude', executable='augmenter', name='augmenter',
             namespace=namespace, parameters=[params, {'use_sim_time': lockstep}],
             output='screen'),
    ])
