"""sim_node on its own (as `ros2 run` starts it) with this test process standing in for the
inner loop: a node named inner_node (the one the motors obey, bound.rotor_speed_cmd) that
answers each IMU sample with a command."""
import os
import subprocess
import time


def fly_sim_node_alone(log, domain: str, params: list[str], speed: float = 0.0, answers: int | None = None):
    """Run sim_node with `-p` `params` until it exits (90 s at most), answering each IMU sample with
    every rotor at `speed` rad/s, the first `answers` samples only (None: all); its log to `log`.
    Returns (exit code, non-blank log lines, the stamps [s] of the samples answered)."""
    import rclpy
    from rclpy.context import Context
    from sensor_msgs.msg import Imu
    from tdcqp_core.ros.node_util import make_executor, reliable_qos
    from tdcqp_msgs.msg import RotorSpeeds
    from tdcqp_bringup.runner import executable

    env = dict(os.environ, ROS_DOMAIN_ID=domain)
    cmd = [executable("hexa_sim", "sim_node"), "--ros-args"] + sum((["-p", p] for p in params), [])
    context = Context()
    rclpy.init(context=context, domain_id=int(domain))
    node = rclpy.create_node("inner_node", context=context)
    pub = node.create_publisher(RotorSpeeds, "rotor_speed_cmd", reliable_qos())
    answered = []

    def on_imu(msg):
        if answers is not None and len(answered) >= answers:
            return
        out = RotorSpeeds()
        out.header.stamp = msg.header.stamp
        out.speeds = [speed] * 6
        pub.publish(out)
        answered.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)

    node.create_subscription(Imu, "imu", on_imu, reliable_qos())
    executor = make_executor(context=context)
    executor.add_node(node)
    with open(log, "w") as f:
        proc = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env)
        try:
            t_end = time.monotonic() + 90.0
            while proc.poll() is None and time.monotonic() < t_end:
                executor.spin_once(timeout_sec=0.05)
        finally:
            if proc.poll() is None:
                proc.kill()
            code = proc.wait()
            executor.shutdown()
            node.destroy_node()
            rclpy.shutdown(context=context)
    return code, [ln for ln in log.read_text().splitlines() if ln.strip()], answered
