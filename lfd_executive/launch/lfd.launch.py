"""The whole lfd graph, as ``lfd demo`` starts it: robot, recorder, the stage nodes, learning, executive.

learning_node composes the stage nodes over DDS (segmentation_node, frame_detection_node,
dmp_planner_node, fsa_node), so every one of them is started.

    ros2 launch lfd_executive lfd.launch.py                        # simulated PR2 (headless)
    ros2 launch lfd_executive lfd.launch.py sim:=false             # a real PR2's drivers provide the robot topics
    ros2 service call /lfd/learn_task lfd_msgs/srv/LearnTask "{bag_paths: ['bags/pick_and_place'], model_dir: '/tmp/pp_model', seed: 0}"
    ros2 service call /lfd/replay lfd_msgs/srv/Replay "{model_dir: '/tmp/pp_model', method: 'fsa-split'}"

Relative paths (``corrections_dir``, the bag paths of requests) are relative to the directory
``ros2 launch`` runs in. Ctrl-C stops every node.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def _typed(name: str, kind: type) -> ParameterValue:
    # typed, so that e.g. seed:=3 or gui:=false reach the nodes as the types they declare
    return ParameterValue(LaunchConfiguration(name), value_type=kind)


def generate_launch_description():
    arguments = [
        ("sim", "true", "start the simulated PR2 (sim_bridge_node); false: a real robot provides the topics"),
        ("scene", "pick_and_place", "simulated scene: pick_and_place or whiteboard"),
        ("gui", "false", "PyBullet GUI window"),
        ("sim_seed", "0", "simulator seed (fiducial noise)"),
        ("real_time_factor", "0.0", "simulation pacing: 1 = real time, 0 = as fast as the camera rendering allows"),
        ("corrections_dir", "corrections", "where interactive corrections are recorded (bags)"),
        ("chains", "10", "BP-AR-HMM chains of learning_node (thesis: 10)"),
        ("iterations", "1000", "sweeps per chain of learning_node (thesis: 1000)"),
        ("seed", "0", "learning seed when a request gives -1"),
        ("jobs", "0", "chain processes of segmentation_node (0: one per CPU core)"),
        ("method", "fsa-split", "executive's default sequencing method: fsa-split, fsa-basic, asm, fixed-order"),
    ]
    c = LaunchConfiguration
    sim = IfCondition(c("sim"))
    return LaunchDescription([
        *[DeclareLaunchArgument(name, default_value=value, description=text) for name, value, text in arguments],
        Node(package="lfd_sim_bridge", executable="sim_bridge_node", name="sim_bridge", output="screen", condition=sim,
             parameters=[{"scene": _typed("scene", str), "gui": _typed("gui", bool), "seed": _typed("sim_seed", int),
                          "real_time_factor": _typed("real_time_factor", float)}]),
        Node(package="lfd_sim_bridge", executable="demo_recorder_node", name="demo_recorder", output="screen",
             parameters=[{"bag_dir": _typed("corrections_dir", str)}]),
        Node(package="lfd_executive", executable="dmp_planner_node", name="dmp_planner", output="screen"),
        Node(package="lfd_executive", executable="learning_node", name="learning_node", output="screen",
             parameters=[{"chains": _typed("chains", int), "iterations": _typed("iterations", int),
                          "seed": _typed("seed", int)}]),
        Node(package="lfd_executive", executable="executive_node", name="executive_node", output="screen",
             parameters=[{"corrections_dir": _typed("corrections_dir", str), "method": _typed("method", str)}]),
        # the stage nodes learning_node composes
        Node(package="lfd_segmentation", executable="segmentation_node", name="segmentation_node", output="screen",
             parameters=[{"jobs": _typed("jobs", int)}]),
        Node(package="lfd_frames", executable="frame_detection_node", name="frame_detection", output="screen"),
        Node(package="lfd_fsa", executable="fsa_node", name="fsa_node", output="screen"),
    ])
