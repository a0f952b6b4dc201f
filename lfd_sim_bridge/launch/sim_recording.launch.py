"""The simulated PR2 and the demo recorder (for a real ROS 2 Jazzy install; not run by the tests).

    ros2 launch lfd_sim_bridge sim_recording.launch.py scene:=whiteboard bag_dir:=~/lfd_bags
    ros2 service call /lfd/reset_scene lfd_msgs/srv/ResetScene "{}"
    ros2 service call /lfd/start_recording lfd_msgs/srv/StartRecording "{task_name: whiteboard, required_objects: [marker_holder, checkbox_robot, checkbox_male, checkbox_female]}"
    ros2 service call /lfd/run_teacher lfd_msgs/srv/RunTeacher "{task_name: whiteboard, recording_token: <the start's recording_token>}"
    ros2 service call /lfd/stop_recording lfd_msgs/srv/StopRecording "{recording_token: <the start's recording_token>}"

The table assembly (thesis Ch. 5.4.1; both arms, the closed-loop teacher of table_teacher.py):

    ros2 launch lfd_sim_bridge sim_recording.launch.py scene:=table_assembly bag_dir:=~/lfd_bags
    ros2 service call /lfd/start_recording lfd_msgs/srv/StartRecording "{task_name: table_assembly, required_objects: [tabletop, leg]}"
    ros2 service call /lfd/run_teacher lfd_msgs/srv/RunTeacher "{task_name: table_assembly, recording_token: <the start's recording_token>}"
    ros2 service call /lfd/stop_recording lfd_msgs/srv/StopRecording "{recording_token: <the start's recording_token>}"
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    args = {
        "scene": "pick_and_place", "physics_hz": "240.0", "joint_state_hz": "50.0", "fiducial_hz": "5.0",
        "ground_truth_hz": "0.0", "gui": "false", "seed": "0", "real_time_factor": "1.0", "fiducial_noise": "true",
        "bag_dir": "recordings", "rate_hz": "10.0", "smoothing": "savgol", "raw_joint_state_hz": "0.0",
    }
    c = {k: LaunchConfiguration(k) for k in args}
    return LaunchDescription([
        *[DeclareLaunchArgument(k, default_value=v) for k, v in args.items()],
        Node(package="lfd_sim_bridge", executable="sim_bridge_node", name="sim_bridge", output="screen",
             parameters=[{
                 "scene": ParameterValue(c["scene"], value_type=str),
                 "physics_hz": ParameterValue(c["physics_hz"], value_type=float),
                 "joint_state_hz": ParameterValue(c["joint_state_hz"], value_type=float),
                 "fiducial_hz": ParameterValue(c["fiducial_hz"], value_type=float),
                 "ground_truth_hz": ParameterValue(c["ground_truth_hz"], value_type=float),   # 0: fiducial_hz
                 "gui": ParameterValue(c["gui"], value_type=bool),
                 "seed": ParameterValue(c["seed"], value_type=int),
                 "real_time_factor": ParameterValue(c["real_time_factor"], value_type=float),
                 "fiducial_noise": ParameterValue(c["fiducial_noise"], value_type=bool),
             }]),
        Node(package="lfd_sim_bridge", executable="demo_recorder_node", name="demo_recorder", output="screen",
             parameters=[{
                 "bag_dir": ParameterValue(c["bag_dir"], value_type=str),
                 "rate_hz": ParameterValue(c["rate_hz"], value_type=float),
                 "smoothing": ParameterValue(c["smoothing"], value_type=str),
                 "raw_joint_state_hz": ParameterValue(c["raw_joint_state_hz"], value_type=float),
             }]),
    ])
