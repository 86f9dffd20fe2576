"""ros2 launch tdcqp_bringup tdcqp.launch.py scenario:=S4 inner:=tdcqp [clock:=lockstep] [seed:=0]
[duration:=0.0] [namespace:=hexa] [vehicle_process:=false] [fault:=nmpc_stall@8:0.5,mocap_dropout@12:0.5]

The graph of `tdcqp run` (same arguments, same per-node parameters: tdcqp_bringup.launch_args)
for a full ROS 2 Jazzy install: sim_node, nmpc_node and inner_node with the scenario's params
file and then one of the launch's own (removed when the launch shuts down).  Recording: `ros2
bag record -a -s mcap`; metrics and figures from it: `tdcqp report BAG`.  An unknown argument
is an error.

Any node's exit shuts the whole graph down (OnProcessExit -> Shutdown), with a line saying
which node exited, with what code and why: with duration > 0 sim_node exits when the run has
finished (0) or crashed (1), its summary in its last log line; a node that dies or refuses its
parameters (inner:=bogus: exit 2 at once) ends the launch at once.

vehicle_process:=true runs sim_node and inner_node composed in one process (`tdcqp_bringup
vehicle`, as `tdcqp run --vehicle-process`; docs/realtime.md "Processes").
"""
import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit, OnShutdown
from launch.events import Shutdown
from launch_ros.actions import Node

from tdcqp_bringup.launch_args import ARGUMENTS, exit_reason, node_parameters, write_params_file


def _remove(path):
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


def _on_exit(name):
    def handler(event, context):
        why = exit_reason(name, event.returncode)
        return [LogInfo(msg=f"tdcqp: {why}"), EmitEvent(event=Shutdown(reason=why))]
    return handler


def _nodes(context):
    args = dict(context.launch_configurations)
    scenario, params = node_parameters(args)          # ValueError: unknown or bad argument
    path = write_params_file(params)
    files = [str(scenario), path]
    common = dict(namespace=args.get("namespace", ""), output="screen", emulate_tty=True)
    if args.get("vehicle_process", "false").lower() in ("true", "1"):
        processes = {"vehicle": Node(package="tdcqp_bringup", executable="vehicle", parameters=files, **common)}
    else:
        processes = {"sim_node": Node(package="hexa_sim", executable="sim_node", name="sim_node",
                                      parameters=files, **common),
                     "inner_node": Node(package="tdcqp_inner", executable="inner_node", name="inner_node",
                                        parameters=files, **common)}
    processes["nmpc_node"] = Node(package="tdcqp_nmpc", executable="nmpc_node", name="nmpc_node",
                                  parameters=files, **common)
    return list(processes.values()) + [
        # any node's exit (the run over, a crash, a dead or refused node) ends the launch
        RegisterEventHandler(OnProcessExit(target_action=action, on_exit=_on_exit(name)))
        for name, action in processes.items()] + [
        RegisterEventHandler(OnShutdown(on_shutdown=[OpaqueFunction(function=lambda context: _remove(path))]))]


def generate_launch_description():
    return LaunchDescription([DeclareLaunchArgument(name, default_value=default, description=text)
                              for name, (default, text) in ARGUMENTS.items()] + [OpaqueFunction(function=_nodes)])
