"""Launch the ocular lifecycle node with the shipped ROS parameter file.

    ros2 launch ocular_skill ocular.launch.py [params_file:=my.yaml] [tree:=/path/tree.yaml] \
        [use_sim_time:=true] [autostart:=true] [namespace:=robot]

``params_file`` defaults to the package's config/ocular_ros.yaml (every parameter at its default: copy it and
change what you need); ``tree`` to trees/ocular.yaml. With ``autostart`` false the node waits unconfigured for a
lifecycle manager (``ros2 lifecycle set /ocular configure`` then ``activate``).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode
from launch_ros.parameter_descriptions import ParameterValue

from launch import LaunchDescription


def generate_launch_description():
    share = get_package_share_directory("ocular_skill")
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=os.path.join(share, "config", "ocular_ros.yaml"),
                              description="ROS parameter file of the node"),
        DeclareLaunchArgument("tree", default_value=os.path.join(share, "trees", "ocular.yaml"),
                              description="behaviour tree YAML file the node ticks"),
        DeclareLaunchArgument("use_sim_time", default_value="false", description="tick on /clock"),
        DeclareLaunchArgument("autostart", default_value="true", description="configure and activate at start"),
        DeclareLaunchArgument("namespace", default_value="", description="namespace of the node"),
        LifecycleNode(
            package="ocular_skill",
            executable="ocular_node",
            name="ocular",
            namespace=LaunchConfiguration("namespace"),
            output="screen",
            parameters=[
                LaunchConfiguration("params_file"),
                {
                    "tree": LaunchConfiguration("tree"),
                    "use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool),
                    "autostart": ParameterValue(LaunchConfiguration("autostart"), value_type=bool),
                },
            ],
        ),
    ])
