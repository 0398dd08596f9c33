"""Launch the ocular lifecycle node with the shipped ROS parameter file.

    ros2 launch ocular_skill ocular.launch.py [params_file:=my.yaml] [tree:=/path/tree.yaml] \
        [use_sim_time:=true] [autostart:=true] [namespace:=robot]

``params_file`` defaults to the package's config/ocular_ros.yaml (every parameter at its default: copy it and
change what you need). ``tree``, ``use_sim_time`` and ``autostart`` are empty unless given: only a launch argument
that is given overrides the params file (so ``use_sim_time: true`` or ``tree:`` in ``my.yaml`` holds), and one
given in neither place keeps the node's default (trees/ocular.yaml, wall time, autostart). With ``autostart``
false the node waits unconfigured for a lifecycle manager (``ros2 lifecycle set /ocular configure`` then
``activate``).
"""

import os

BOOLEANS = {"true": True, "false": False}


def launch_overrides(tree: str, use_sim_time: str, autostart: str) -> dict:
    """The parameters the launch arguments set over the params file: only those given (non-empty)."""
    out: dict = {}
    if tree.strip():
        out["tree"] = tree.strip()
    for name, text in (("use_sim_time", use_sim_time), ("autostart", autostart)):
        value = text.strip().lower()
        if not value:
            continue
        if value not in BOOLEANS:
            raise ValueError(f"launch argument {name}: expected true or false, got {text!r}")
        out[name] = BOOLEANS[value]
    return out


def _node(context, *args, **kwargs):
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import LifecycleNode

    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    overrides = launch_overrides(arg("tree"), arg("use_sim_time"), arg("autostart"))
    return [LifecycleNode(
        package="ocular_skill",
        executable="ocular_node",
        name="ocular",
        namespace=arg("namespace"),
        output="screen",
        parameters=[arg("params_file"), *([overrides] if overrides else [])],
    )]


def generate_launch_description():
    from ament_index_python.packages import get_package_share_directory
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    from launch import LaunchDescription

    share = get_package_share_directory("ocular_skill")
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=os.path.join(share, "config", "ocular_ros.yaml"),
                              description="ROS parameter file of the node"),
        DeclareLaunchArgument("tree", default_value="",
                              description="behaviour tree YAML file the node ticks (empty: the params file's)"),
        DeclareLaunchArgument("use_sim_time", default_value="",
                              description="tick on /clock (empty: the params file's)"),
        DeclareLaunchArgument("autostart", default_value="",
                              description="configure and activate at start (empty: the params file's)"),
        DeclareLaunchArgument("namespace", default_value="", description="namespace of the node"),
        OpaqueFunction(function=_node),
    ])
