"""Start fsa_node (for a real ROS 2 install: ros2 launch lfd_fsa fsa.launch.py fsa_path:=/path/fsa.json)."""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("fsa_path", default_value="", description="FSA JSON to load at start"),
        DeclareLaunchArgument("alpha", default_value="0.05", description="significance level of the length test"),
        Node(package="lfd_fsa", executable="fsa_node", name="fsa_node", output="screen",
             parameters=[{
                 # typed: a bare "alpha:=1" would otherwise arrive as an integer and the node refuse it
                 "fsa_path": ParameterValue(LaunchConfiguration("fsa_path"), value_type=str),
                 "alpha": ParameterValue(LaunchConfiguration("alpha"), value_type=float),
             }]),
    ])
