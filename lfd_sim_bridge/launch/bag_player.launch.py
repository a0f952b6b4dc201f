"""Replay a demonstration bag on its original topics with /clock (for a real ROS 2 Jazzy install).

    ros2 launch lfd_sim_bridge bag_player.launch.py bag:=bags/pick_and_place/pp_01 rate:=2.0
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("bag", description="bag folder to replay"),
        DeclareLaunchArgument("rate", default_value="1.0"),
        DeclareLaunchArgument("loop", default_value="false"),
        DeclareLaunchArgument("publish_clock", default_value="true"),
        Node(package="lfd_sim_bridge", executable="bag_player_node", name="bag_player", output="screen",
             parameters=[{
                 "bag": ParameterValue(LaunchConfiguration("bag"), value_type=str),
                 "rate": ParameterValue(LaunchConfiguration("rate"), value_type=float),
                 "loop": ParameterValue(LaunchConfiguration("loop"), value_type=bool),
                 "publish_clock": ParameterValue(LaunchConfiguration("publish_clock"), value_type=bool),
             }]),
    ])
