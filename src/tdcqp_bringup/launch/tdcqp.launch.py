"""ros2 launch tdcqp_bringup tdcqp.launch.py scenario:=S4 inner:=tdcqp [clock:=lockstep] [seed:=0]
[duration:=0.0] [namespace:=hexa] [vehicle_process:=false]

The graph of `tdcqp run` (same arguments) for a full ROS 2 Jazzy install: sim_node,
nmpc_node and inner_node with the scenario's params file.  Recording: `ros2 bag record -a
-s mcap`; metrics and figures from it: `tdcqp report BAG`.

With duration > 0 the launch ends like `tdcqp run`: sim_node exits when the run has
finished (exit 0) or crashed (exit 1), its summary in its last log line, and its exit
shuts the whole graph down (OnProcessExit -> Shutdown).

vehicle_process:=true runs sim_node and inner_node composed in one process (`tdcqp_bringup
vehicle`, as `tdcqp run --vehicle-process`; docs/realtime.md "Processes"): their parameters go in one
params file with a block per node, since a parameter without a node name would reach both.
"""
import os
import tempfile

import yaml

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context):
    arg = lambda name: LaunchConfiguration(name).perform(context)  # noqa: E731
    scenario = arg("scenario")
    if not scenario.endswith((".yaml", ".yml")):
        scenario = os.path.join(get_package_share_directory("tdcqp_bringup"), "config", "scenarios", f"{scenario}.yaml")
    lockstep = arg("clock") == "lockstep"
    ns = arg("namespace")
    common = dict(namespace=ns, output="screen", emulate_tty=True)
    sim_params = {"clock_mode": arg("clock"), "seed": int(arg("seed")), "duration": float(arg("duration"))}
    inner_params = {"use_sim_time": True, "inner_mode": arg("inner"), "lockstep": lockstep}
    if arg("vehicle_process").lower() in ("true", "1"):
        with tempfile.NamedTemporaryFile("w", prefix="tdcqp_vehicle_", suffix=".yaml", delete=False) as f:
            yaml.safe_dump({"/**/sim_node": {"ros__parameters": sim_params},
                            "/**/inner_node": {"ros__parameters": inner_params}}, f)
        sim = Node(package="tdcqp_bringup", executable="vehicle", parameters=[scenario, f.name], **common)
        vehicle = [sim]
    else:
        sim = Node(package="hexa_sim", executable="sim_node", name="sim_node",
                   parameters=[scenario, sim_params], **common)
        vehicle = [sim, Node(package="tdcqp_inner", executable="inner_node", name="inner_node",
                             parameters=[scenario, inner_params], **common)]
    return vehicle + [
        Node(package="tdcqp_nmpc", executable="nmpc_node", name="nmpc_node",
             parameters=[scenario, {"use_sim_time": True, "trigger": "odometry" if lockstep else "timer"}], **common),
        # the simulator's exit (run finished or crashed, or the node died) ends the launch
        RegisterEventHandler(OnProcessExit(target_action=sim, on_exit=[
            EmitEvent(event=Shutdown(reason="sim_node exited: the run is over"))])),
    ]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("scenario", default_value="S1", description="S1..S4, hover, or a scenario YAML"),
        DeclareLaunchArgument("inner", default_value="tdcqp", description="none | tdc | tdcqp | indi"),
        DeclareLaunchArgument("clock", default_value="lockstep", description="lockstep | realtime"),
        DeclareLaunchArgument("seed", default_value="0"),
        DeclareLaunchArgument("duration", default_value="0.0", description="s of sim time; 0: until Ctrl-C"),
        DeclareLaunchArgument("namespace", default_value=""),
        DeclareLaunchArgument("vehicle_process", default_value="false",
                              description="true: sim_node and inner_node in one process (tdcqp_bringup vehicle)"),
        OpaqueFunction(function=_nodes),
    ])
