"""RunMonitor: watches a running graph, optionally records it, and makes the metrics.

One node subscribes (raw, no deserialisation unless needed) to every topic of
the graph: it counts messages, writes them to a rosbag2 bag (MCAP storage,
through the `rosbags` library, custom message definitions included so the bag
is self-describing) when asked, keeps what the metrics need, and sees the
simulator's end-of-run status on /diagnostics.

Cost: the monitor does the least per message.
- It takes only what the run needs: every topic of the graph when recording (the bag holds
  every message) or when a fault is injected (the fault summaries read mocap, odometry,
  rotor speeds, imu); otherwise METRIC_TOPICS, so imu, mocap/pose, rotor_speeds, odometry
  and reference have their consumer as their only reader (one delivery less per message
  for their publisher; their counts are the nodes' own, `published` in metrics.json).  With
  the vehicle process (docs/realtime.md "Processes") not rotor_speed_cmd either (VEHICLE_METRIC_TOPICS):
  the command then never leaves that process (measured: its CPU -13 %, S1 lockstep, one pair
  under load), and its
  bound check is the inner loop's own count (run_metrics.metrics_from_data).
- Its subscriptions sit on a node no executor spins: poll() takes what has queued, in one
  batch per call (the launcher calls it every few ms), instead of one executor wake-up and
  Python callback per message.
- It is not a use_sim_time node (that would be a second /clock subscription); its sim time,
  the bag's receive stamps, is the newest stamp of /clock and imu it has taken (each poll
  takes those two topics first).
- Messages are kept as bytes and decoded (tdcqp_core.ros.cdr) only when the metrics ask.
"""
from __future__ import annotations


import struct
import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
import rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from tdcqp_core import quaternion as quat
from tdcqp_core.ros import cdr, diagnostics, rosio
from tdcqp_core.ros.node_util import BoundSenders, RclTake, take_all
from tdcqp_msgs.msg import InnerLoopStatus, MpcHorizon, RotorSpeeds

#: the graph of DESIGN.md: relative name -> (type, ROS type name)
GRAPH_TOPICS = {
    "/clock": (Clock, "rosgraph_msgs/msg/Clock"),
    "imu": (Imu, "sensor_msgs/msg/Imu"),
    "mocap/pose": (PoseStamped, "geometry_msgs/msg/PoseStamped"),
    "rotor_speeds": (RotorSpeeds, "tdcqp_msgs/msg/RotorSpeeds"),
    "ground_truth": (Odometry, "nav_msgs/msg/Odometry"),
    "odometry": (Odometry, "nav_msgs/msg/Odometry"),
    "mpc/horizon": (MpcHorizon, "tdcqp_msgs/msg/MpcHorizon"),
    "reference": (Odometry, "nav_msgs/msg/Odometry"),
    "rotor_speed_cmd": (RotorSpeeds, "tdcqp_msgs/msg/RotorSpeeds"),
    "inner/status": (InnerLoopStatus, "tdcqp_msgs/msg/InnerLoopStatus"),
    "/diagnostics": (DiagnosticArray, "diagnostic_msgs/msg/DiagnosticArray"),
}
CUSTOM_TYPES = ("RotorSpeeds", "MpcHorizon", "InnerLoopStatus")

#: what metrics.json needs of a run without faults (sim time and the start, tracking errors
#: and figures, the NMPC's solve times and latency, the commands, the loop's status and the
#: nodes' final reports): the topics the monitor takes when it neither records nor watches a fault
METRIC_TOPICS = ("/clock", "ground_truth", "mpc/horizon", "rotor_speed_cmd", "inner/status", "/diagnostics")
VEHICLE_METRIC_TOPICS = tuple(t for t in METRIC_TOPICS if t != "rotor_speed_cmd")
#: topics whose run data are the bound node's messages only (each node's bound.* default)
BOUND_METRIC_TOPICS = {"rotor_speed_cmd": "inner_node", "mpc/horizon": "nmpc_node"}


def taken_topics(recording: bool, faults: bool, vehicle_process: bool = False) -> tuple:
    """The topics the run monitor takes: every topic of the graph when it records (the bag
    holds every message) or watches a fault (the summaries read mocap, odometry, rotor speeds,
    imu), else METRIC_TOPICS (VEHICLE_METRIC_TOPICS with the vehicle process)."""
    if recording or faults:
        return tuple(GRAPH_TOPICS)
    return VEHICLE_METRIC_TOPICS if vehicle_process else METRIC_TOPICS


#: taken first in every poll: the sim time the others are recorded at
_TIME_TOPICS = ("/clock", "imu")



#: publishers each topic has in the graph (every node reports on /diagnostics)
GRAPH_PUBLISHERS = {name: (3 if name == "/diagnostics" else 1) for name in GRAPH_TOPICS}


def _qos():
    # KEEP_ALL: a recorder that falls behind queues instead of dropping the oldest samples
    return QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_ALL)


def make_typestore():
    """rosbags typestore of ROS 2 Jazzy plus tdcqp_msgs, from the installed .msg files."""
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg
    from tdcqp_core.config import share_file
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name in CUSTOM_TYPES:
        text = share_file("tdcqp_msgs", f"msg/{name}.msg").read_text()
        types.update(get_types_from_msg(text, f"tdcqp_msgs/msg/{name}"))
    store.register(types)
    return store


#: an MCAP message record's head: opcode, record length, channel id, sequence, log time, publish time
_MCAP_MESSAGE = struct.Struct("<BQHIQQ")


class BagRecorder:
    """Writes serialized messages into a rosbag2 bag with MCAP storage."""

    def __init__(self, path: Path, topics: dict[str, str], metadata: dict | None = None):
        from rosbags.rosbag2 import StoragePlugin, Writer
        self.typestore = make_typestore()
        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        for key, value in (metadata or {}).items():  # metadata.yaml custom_data: what `tdcqp report` needs
            self.writer.set_custom_data(key, value)
        self.writer.open()
        self.connections = {name: self.writer.add_connection(name, type_name, typestore=self.typestore)
                            for name, type_name in topics.items()}
        self.path = path
        self.closed = False
        # the MCAP message record written here directly (rosbags 0.11's McapWriter.write builds
        # it field by field in a BytesIO: 6 against 1.2 µs per message, measured); through
        # Writer.write on any other rosbags
        from rosbags.rosbag2 import storage_mcap
        from rosbags.rosbag2.enums import CompressionMode
        storage = getattr(self.writer, "storage", None)
        self._mcap = storage if (type(storage) is getattr(storage_mcap, "McapWriter", None)
                                 and all(hasattr(storage, a) for a in ("chunk", "channel_stats", "close_chunk"))
                                 and all(hasattr(self.writer, a) for a in ("counts", "min_timestamp", "max_timestamp"))
                                 and getattr(self.writer, "compression_mode", None) == CompressionMode.NONE) else None

    def write(self, topic: str, t_ns: int, data: bytes) -> None:
        conn = self.connections[topic]
        st = self._mcap
        if st is None:
            self.writer.write(conn, t_ns, data)
            return
        # what McapWriter.write does, in the MCAP format: message record (opcode 0x05, length,
        # channel id, sequence 0, log time, publish time, data), the chunk's and the bag's time
        # range, the channel's count; Writer.write's count and time range for metadata.yaml
        cid, chunk = conn.id, st.chunk
        if t_ns < st.message_start_time:
            st.message_start_time = t_ns
        if t_ns > st.message_end_time:
            st.message_end_time = t_ns
        if t_ns < chunk.message_start_time:
            chunk.message_start_time = t_ns
        if t_ns > chunk.message_end_time:
            chunk.message_end_time = t_ns
        st.channel_stats[cid] += 1
        bio = chunk.bio
        chunk.msgs[cid].append((t_ns, bio.tell()))
        bio.write(_MCAP_MESSAGE.pack(0x05, 22 + len(data), cid, 0, t_ns, t_ns))
        bio.write(data)
        if bio.tell() > 2**20:
            st.close_chunk()
        w = self.writer
        w.counts[cid] += 1
        if t_ns < w.min_timestamp:
            w.min_timestamp = t_ns
        if t_ns > w.max_timestamp:
            w.max_timestamp = t_ns

    def close(self) -> None:
        if not self.closed:
            self.writer.close()
            self.closed = True


_DECODED = ("cmd_t", "cmd_speeds", "status_t", "status_holding", "status_age", "status_qp", "status_messages")
#: the loop's internals per status message, kept with `internals` (tdcqp run --record-internals)
_INTERNALS = ("nu", "acceleration", "u0", "du")


def _decoded(name: str) -> property:
    return property(lambda self: self.decoded()[name])


class RunData:
    """What the metrics and figures need from a run, fed message by message
    (live by RunMonitor, or from a bag by tdcqp_bringup.report)."""

    #: series decoded from the kept bytes on first access (RunData.decoded)
    cmd_t = _decoded("cmd_t")
    cmd_speeds = _decoded("cmd_speeds")
    status_t = _decoded("status_t")
    status_holding = _decoded("status_holding")    # hover hold per tick
    status_age = _decoded("status_age")            # horizon age [s]
    status_qp = _decoded("status_qp")              # QP status
    status_messages = _decoded("status_messages")  # (t, status_message) of the ticks that had one

    #: read only for the fault summaries (tdcqp_bringup.faults): mocap, odometry, rotor speeds
    FAULT_TOPICS = ("mocap/pose", "odometry", "rotor_speeds")

    def __init__(self, topics=tuple(GRAPH_TOPICS), faults: bool = True, internals: bool = False):
        self.counts = {name: 0 for name in topics}   # messages taken, per topic taken
        self.internals = internals      # keep nu, x2dot_0, u0, du of every inner/status (save: timeseries.npz)
        self._internals = {k: [] for k in _INTERNALS}
        self.truth_t, self.truth_p, self.truth_q = [], [], []
        self._raw_cmd, self._raw_status = [], []   # serialized rotor_speed_cmd / inner/status, not yet decoded
        self._series = {k: [] for k in _DECODED}
        self.solve_times = []
        self.horizon_t, self.horizon_bad = [], []   # stamp of each horizon; malformed (NaN, sizes) on the wire
        self.horizon_latency_ns = []                # DDS reception - source timestamp of each horizon (live runs)
        self.mocap_t = []
        self.odom_t, self.odom_p = [], []           # the inner loop's estimate (odometry)
        self.motor_t, self.motor_finite = [], []    # measured rotor speeds (rotor_speeds): all finite?
        self.sim_status: dict = {}
        self.node_status: dict = {}
        self.end_state = None
        self._raw_handlers = {"rotor_speed_cmd": self._raw_cmd.append, "inner/status": self._raw_status.append,
                              "ground_truth": self._on_truth, "mpc/horizon": self._on_horizon}
        self._handlers = {"/diagnostics": self._on_diagnostics, "mocap/pose": self._on_mocap,
                          "odometry": self._on_odometry, "rotor_speeds": self._on_motors}
        if not faults:    # a run without faults: counted (and recorded), not decoded
            for name in self.FAULT_TOPICS:
                del self._handlers[name]

    def wants(self, name: str) -> bool:
        return name in self._handlers or name in self._raw_handlers

    def add(self, name: str, raw: bytes) -> None:
        """One serialized message of topic `name` (a wanted one). The 1 kHz topics, ground_truth
        and mpc/horizon are read with tdcqp_core.ros.cdr, the others through rclpy's message types."""
        if name in self._raw_handlers:
            self._raw_handlers[name](raw)
        else:
            self._handlers[name](deserialize_message(raw, GRAPH_TOPICS[name][0]))

    def _on_truth(self, raw: bytes) -> None:
        sec, nanosec, p, q_xyzw = cdr.decode_odometry_pose(raw)
        self.truth_t.append(sec + nanosec * 1e-9)
        self.truth_p.append(np.array(p))
        self.truth_q.append(quat.from_ros_xyzw(*q_xyzw))

    def decoded(self) -> dict:
        """Decode the bytes kept since the last call into the cmd_* / status_* series."""
        s = self._series
        raw_cmd, raw_status, self._raw_cmd, self._raw_status = self._raw_cmd, self._raw_status, [], []
        for raw in raw_cmd:           # tdcqp_msgs/RotorSpeeds on rotor_speed_cmd
            sec, nanosec, speeds = cdr.decode_rotor_speeds(raw)
            s["cmd_t"].append(sec + nanosec * 1e-9)
            s["cmd_speeds"].append(np.asarray(speeds, float))
        for raw in raw_status:        # tdcqp_msgs/InnerLoopStatus on inner/status
            m = cdr.decode_inner_status(raw)
            t = m["sec"] + m["nanosec"] * 1e-9
            s["status_t"].append(t)
            s["status_holding"].append(m["holding_hover"])
            s["status_age"].append(m["horizon_age"])
            s["status_qp"].append(m["qp_status"])
            if self.internals:
                for k in _INTERNALS:
                    self._internals[k].append(np.asarray(m[k], float))
            if m["status_message"]:
                s["status_messages"].append((t, m["status_message"]))
        return s

    def _on_horizon(self, raw: bytes) -> None:
        msg = cdr.decode_mpc_horizon(raw)
        self.solve_times.append(msg["solve_time"])
        self.horizon_t.append(msg["sec"] + msg["nanosec"] * 1e-9)
        states, inputs, nx = msg["states"], msg["inputs"], msg["nx"]
        self.horizon_bad.append(bool(nx <= 0 or states.size % nx or states.size // nx
                                     != inputs.size // max(msg["nu"], 1) + 1 or not np.all(np.isfinite(states))
                                     or not np.all(np.isfinite(inputs))))

    def _on_mocap(self, msg: PoseStamped) -> None:
        self.mocap_t.append(rosio.stamp_to_sec(msg.header.stamp))

    def _on_odometry(self, msg: Odometry) -> None:
        self.odom_t.append(rosio.stamp_to_sec(msg.header.stamp))
        self.odom_p.append(rosio.vector3(msg.pose.pose.position))

    def _on_motors(self, msg: RotorSpeeds) -> None:
        self.motor_t.append(rosio.stamp_to_sec(msg.header.stamp))
        self.motor_finite.append(bool(np.all(np.isfinite(msg.speeds))))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            values = diagnostics.parse_status(st)
            if st.name == diagnostics.SIM:
                self.sim_status = values
                if values.get("state") in diagnostics.END_STATES:
                    self.end_state = values["state"]
            else:
                self.node_status[st.name] = values

    def node_reports(self) -> dict:
        """{status name (diagnostics.SIM, INNER, NMPC): {key: value}}, as last on /diagnostics."""
        reports = dict(self.node_status)
        if self.sim_status:
            reports[diagnostics.SIM] = self.sim_status
        return reports

    def published_counts(self) -> dict:
        """{topic: messages published}, as the nodes last reported on /diagnostics."""
        counts = {}
        for values in (self.sim_status, *self.node_status.values()):
            counts.update(diagnostics.section(values, diagnostics.PUBLISHED))
        return counts

    def arrays(self) -> dict:
        """The time series of the figures (timeseries.npz's arrays, by name)."""
        extra = {}
        if self.internals:      # the loop's internals per tick: status_t, status_nu, status_acceleration (x2dot_0), ...
            self.decoded()
            extra = {"status_t": np.asarray(self.status_t), "status_qp": np.asarray(self.status_qp),
                     **{f"status_{k}": np.asarray(v) for k, v in self._internals.items()}}
        return dict(truth_t=np.asarray(self.truth_t), truth_p=np.asarray(self.truth_p),
                    truth_q=np.asarray(self.truth_q), cmd_t=np.asarray(self.cmd_t),
                    cmd_speeds=np.asarray(self.cmd_speeds), **extra)

    def save(self, path: Path, arrays: dict | None = None) -> None:
        """The time series of the figures (`arrays()`, or those given), as .npz."""
        np.savez_compressed(path, **(self.arrays() if arrays is None else arrays))


class RunMonitor(Node):
    """Counts, records and keeps the run's data; `done` once the simulator says the run ended.

    faults: the run injects faults: take every topic of the graph even when not recording and
    keep what the fault summaries read."""

    def __init__(self, bag_path: Path | None = None, bag_metadata: dict | None = None, faults: bool = False,
                 vehicle_process: bool = False, internals: bool = False, **kwargs):
        super().__init__("tdcqp_monitor", **kwargs)
        ns = self.get_namespace().rstrip("/")
        self.resolved = {name: (name if name.startswith("/") else f"{ns}/{name}") for name in GRAPH_TOPICS}
        self.topics = taken_topics(bag_path is not None, faults, vehicle_process)
        self.data = RunData(self.topics, faults=faults, internals=internals)
        self.recorder = BagRecorder(bag_path, {self.resolved[n]: GRAPH_TOPICS[n][1] for n in GRAPH_TOPICS},
                                    bag_metadata) if bag_path else None
        self.wall_start = time.monotonic()
        self.sim_time_ns = 0      # newest /clock or imu stamp taken (ns of sim time)
        self.last_imu_ns = -1     # newest imu stamp taken (when imu is taken)
        self.last_cmd_ns = -1     # newest rotor_speed_cmd stamp taken
        # the subscriptions are on a node no executor spins: poll() takes their queues in a
        # batch; a take also gives each sample's DDS source and reception timestamps (the
        # horizon's latency, across a link too), which the EventsExecutor cannot pass to a callback
        self._reader = rclpy.create_node("tdcqp_monitor_reader", context=self.context,
                                         namespace=self.get_namespace())
        order = [n for n in _TIME_TOPICS if n in self.topics] + [n for n in self.topics if n not in _TIME_TOPICS]
        self.subscriptions_by_topic = {
            name: self._reader.create_subscription(GRAPH_TOPICS[name][0], name, lambda raw: None, _qos(), raw=True)
            for name in order}
        self._takers = [(self.subscriptions_by_topic[name], self._make_cb(name), name) for name in order]
        # the run's data count the commands and horizons of the nodes the graph obeys only (README
        # "Who may command"); the bag records every publisher's.  Taken with the publisher's gid.
        self.senders = BoundSenders(self._reader, taker="the run's metrics count")
        for name, node in BOUND_METRIC_TOPICS.items():
            self.senders.bind(name, node)
        self._rcl_take = RclTake.get()
        self._bufs = {name: self._rcl_take.buffer() for name in BOUND_METRIC_TOPICS if name in self.topics}
        self.foreign = {name: 0 for name in self._bufs}    # messages of other publishers (recorded only)
        # taken, in order, not yet judged: the first waits until its publisher's node is in the graph
        self._held = {name: [] for name in self._bufs}

    def poll(self) -> int:
        """Take every message that has arrived (call it every few ms); returns how many."""
        n = 0
        for sub, cb, name in self._takers:
            buf = self._bufs.get(name)
            if buf is None:
                for raw, info in take_all(sub):
                    cb(raw, info)
                    n += 1
                continue
            held = self._held[name]
            while (taken := self._rcl_take.take(sub.handle, *buf)) is not None:
                held.append(taken)
                n += 1
            n += self._judge(name, cb, held)
        return n

    def taken_callbacks(self) -> dict:
        """{topic (relative name): callback(raw, info)} of every topic this monitor takes, as
        poll() calls them: for a transport other than DDS (tdcqp_bringup.direct)."""
        return {name: self._make_cb(name) for name in self.subscriptions_by_topic}

    def _judge(self, name: str, cb, held: list, final: bool = False) -> int:
        """The messages `held` of a bound topic, in order: the bound node's to the run's data, the
        others' to the bag only; stops at one whose publisher is not resolved yet (unless `final`)."""
        done = 0
        for raw, gid, received, source in held:
            if not final and not self.senders.resolved(name, gid):
                break
            done += 1
            if self.senders.check_gid(name, gid):
                cb(raw, {"received_timestamp": received, "source_timestamp": source})
            else:
                self.foreign[name] += 1
                if self.recorder is not None and not self.recorder.closed:
                    self.recorder.write(self.resolved[name], self.sim_time_ns, raw)
        del held[:done]
        return 0

    def unmatched_topics(self) -> list[str]:
        """Topics taken whose publishers this monitor has not matched yet; a run starts only
        when this is empty (startup.wait_for_start), so no message is missed for late discovery."""
        return [name for name, sub in self.subscriptions_by_topic.items()
                if sub.get_publisher_count() < GRAPH_PUBLISHERS[name]]

    @property
    def done(self) -> bool:
        return self.data.end_state is not None

    def last_imu_unanswered(self) -> bool:
        """Lockstep, at the end: has a command for the simulator's last IMU sample not come yet?
        (its stamp, when imu is taken; else every IMU sample the simulator reported sending,
        re-sent ones too, is answered by one command)"""
        if "imu" in self.topics:
            return self.last_cmd_ns < self.last_imu_ns
        sent = self.data.published_counts().get("imu")
        return sent is not None and self.data.counts["rotor_speed_cmd"] < sent

    def _make_cb(self, name):
        topic = self.resolved[name]
        data, counts = self.data, self.data.counts
        wanted = data.wants(name)
        recorder = self.recorder

        def cb(raw: bytes, info: dict) -> None:
            counts[name] += 1
            if recorder is not None and not recorder.closed:
                recorder.write(topic, self.sim_time_ns, raw)
            if wanted:
                data.add(name, raw)

        if name in _TIME_TOPICS:          # CDR: 4-byte header, then the stamp first
            def cb(raw: bytes, info: dict, inner=cb) -> None:  # noqa: F811
                t = cdr.stamp_ns(raw)
                if t > self.sim_time_ns:
                    self.sim_time_ns = t
                if name == "imu" and t > self.last_imu_ns:
                    self.last_imu_ns = t
                inner(raw, info)
        elif name == "rotor_speed_cmd":
            def cb(raw: bytes, info: dict, inner=cb) -> None:  # noqa: F811
                t = cdr.stamp_ns(raw)
                if t > self.last_cmd_ns:
                    self.last_cmd_ns = t
                inner(raw, info)
        elif name == "mpc/horizon":
            latency = data.horizon_latency_ns

            def cb(raw: bytes, info: dict, inner=cb) -> None:  # noqa: F811
                latency.append(info["received_timestamp"] - info["source_timestamp"])
                inner(raw, info)
        return cb

    def destroy_node(self) -> None:
        self._reader.destroy_node()
        super().destroy_node()

    def close(self) -> None:
        self.poll()
        for sub, cb, name in self._takers:
            if name in self._held:
                self._judge(name, cb, self._held[name], final=True)
        if self.recorder is not None:
            self.recorder.close()
