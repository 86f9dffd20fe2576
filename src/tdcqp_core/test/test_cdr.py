"""tdcqp_core.ros.cdr against rclpy's own serialisation: what we write, rclpy reads back field for
field (and it has the same length: the same layout); what rclpy writes, we read.  Bytes are
not compared whole: rclpy leaves its alignment padding uninitialised."""
import math
import struct

import pytest

pytest.importorskip("rclpy")

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402

from tdcqp_core.ros import cdr  # noqa: E402
from tdcqp_msgs.msg import InnerLoopStatus, RotorEffectiveness, RotorSpeeds  # noqa: E402

FRAMES = ["", "a", "imu", "imu_link", "base_link", "a_rather_long_frame_name_x"]   # every alignment


def same_as_rclpy(raw: bytes, msg) -> bool:
    """`raw` has the layout of rclpy's serialisation of `msg` and reads back to `msg`."""
    return len(raw) == len(serialize_message(msg)) and deserialize_message(raw, type(msg)) == msg


def test_clock():
    m = Clock()
    m.clock.sec, m.clock.nanosec = 12, 345_678_901
    assert cdr.encode_clock(12, 345_678_901) == serialize_message(m)   # no padding in a Clock


@pytest.mark.parametrize("frame", FRAMES)
def test_imu_encode_and_decode(frame):
    m = Imu()
    m.header.stamp.sec, m.header.stamp.nanosec = 3, 1_000_000
    m.header.frame_id = frame
    m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w = 0.1, -0.2, 0.3, 0.9
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = 0.01, -0.02, 0.5
    m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = 0.1, 0.2, 9.81
    m.orientation_covariance[0] = -1.0
    m.angular_velocity_covariance[4] = 1e-6
    m.linear_acceleration_covariance[8] = 4e-4
    enc = cdr.ImuEncoder(frame, m.orientation_covariance, m.angular_velocity_covariance,
                         m.linear_acceleration_covariance)
    raw = enc.encode(3, 1_000_000, (0.1, -0.2, 0.3, 0.9), (0.01, -0.02, 0.5), (0.1, 0.2, 9.81))
    assert same_as_rclpy(raw, m)
    assert cdr.decode_imu(serialize_message(m)) == (3, 1_000_000, (0.01, -0.02, 0.5), (0.1, 0.2, 9.81))


@pytest.mark.parametrize("frame", FRAMES)
@pytest.mark.parametrize("n", [0, 1, 6])
def test_rotor_speeds_encode_and_decode(frame, n):
    m = RotorSpeeds()
    m.header.stamp.sec, m.header.stamp.nanosec = 7, 999
    m.header.frame_id = frame
    m.speeds = [100.0 + i for i in range(n)]
    raw = cdr.RotorSpeedsEncoder(frame, n).encode(7, 999, m.speeds)
    assert same_as_rclpy(raw, m)
    assert cdr.decode_rotor_speeds(raw) == (7, 999, tuple(m.speeds))
    back = deserialize_message(raw, RotorSpeeds)
    assert list(back.speeds) == list(m.speeds) and back.header.frame_id == frame
    e = RotorEffectiveness(header=m.header, effectiveness=m.speeds)           # the same layout, the same codec
    assert same_as_rclpy(cdr.RotorEffectivenessEncoder(frame, n).encode(7, 999, m.speeds), e)
    assert cdr.decode_rotor_effectiveness(serialize_message(e)) == (7, 999, tuple(m.speeds))


@pytest.mark.parametrize("frame,mode,message", [("base_link", "tdcqp", ""), ("", "tdc", "qp: max iterations; x"),
                                                ("b", "none", "holding hover")])
def test_inner_status_encode_and_decode(frame, mode, message):
    m = InnerLoopStatus()
    m.header.stamp.sec, m.header.stamp.nanosec = 1, 2
    m.header.frame_id = frame
    m.mode = mode
    m.nu = [0.1 * i for i in range(6)]
    m.acceleration = [-0.1 * i for i in range(6)]
    m.u0 = [1e5 + i for i in range(6)]
    m.du = [-3.0, 2.0, 1.0, 0.0, 5.0, 6.0]
    m.command = [300.0 + i for i in range(6)]
    m.at_limit = [True, False, False, True, False, False]
    m.qp_status, m.qp_iterations = 2, 17
    m.compute_time, m.horizon_age, m.holding_hover = 4.2e-5, 0.003, True
    m.status_message = message
    fields = dict(sec=1, nanosec=2, frame_id=frame, mode=mode, nu=tuple(m.nu), acceleration=tuple(m.acceleration),
                  u0=tuple(m.u0), du=tuple(m.du), command=tuple(m.command), at_limit=tuple(m.at_limit),
                  qp_status=2, qp_iterations=17, compute_time=4.2e-5, horizon_age=0.003, holding_hover=True,
                  status_message=message)
    raw = cdr.encode_inner_status(**fields)
    assert same_as_rclpy(raw, m)
    assert cdr.decode_inner_status(serialize_message(m)) == fields


def test_stamp_ns_reads_the_first_stamp_of_any_stamped_message():
    c = Clock()
    c.clock.sec, c.clock.nanosec = 12, 345_678_901
    imu = Imu()
    imu.header.stamp.sec, imu.header.stamp.nanosec = 3, 1_000_000
    imu.header.frame_id = "imu_link"
    assert cdr.stamp_ns(serialize_message(c)) == 12_345_678_901
    assert cdr.stamp_ns(serialize_message(imu)) == 3_001_000_000
    big_endian = b"\x00\x00\x00\x00" + struct.pack(">iI", 7, 5)
    assert cdr.stamp_ns(big_endian) == 7_000_000_005


def test_malformed_input_raises_value_error():
    good = cdr.RotorSpeedsEncoder("base_link", 6).encode(1, 2, [1.0] * 6)
    for bad in (b"", b"\x01\x00\x00\x00" + good[4:], good[:-3], good[:10]):
        with pytest.raises(ValueError):
            cdr.decode_rotor_speeds(bad)
    huge = bytearray(good)
    struct.pack_into("<I", huge, 4 + 8, 10**9)           # an absurd frame_id length
    with pytest.raises(ValueError):
        cdr.decode_rotor_speeds(bytes(huge))
    with pytest.raises(ValueError):
        cdr.decode_imu(good)                              # a RotorSpeeds is too short to be an Imu
    nan = cdr.RotorSpeedsEncoder("b", 2).encode(0, 0, [math.nan, 1.0])
    assert math.isnan(cdr.decode_rotor_speeds(nan)[2][0])  # NaN is well-formed CDR: the node rejects it


@pytest.mark.parametrize("frame", FRAMES)
def test_pose_stamped_encode(frame):
    from geometry_msgs.msg import PoseStamped
    from tdcqp_core.ros import rosio
    import numpy as np
    m = PoseStamped()
    m.header.stamp.sec, m.header.stamp.nanosec = 5, 7_000_000
    m.header.frame_id = frame
    p, q = np.array([0.1, -2.0, 1.5]), np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2])
    rosio.set_vector3(m.pose.position, p)
    rosio.set_quaternion(m.pose.orientation, q)
    raw = cdr.PoseStampedEncoder(frame).encode(5, 7_000_000, *rosio.pose_fields(p, q))
    assert same_as_rclpy(raw, m)


@pytest.mark.parametrize("frame,child", [(a, b) for a in FRAMES for b in ("", "b", "base_link", "abcdefg")])
def test_odometry_encode(frame, child):
    """What OdometryEncoder writes is what rosio.fill_odometry builds (REP 105: the twist in the
    body frame), field for field, zero covariances."""
    from nav_msgs.msg import Odometry
    from tdcqp_core.ros import rosio
    import numpy as np
    p, v, w = np.array([1.0, 2.0, -3.0]), np.array([0.5, -0.25, 2.0]), np.array([0.1, 0.2, -0.3])
    q = np.array([0.8, 0.2, -0.1, 0.4]) / np.linalg.norm([0.8, 0.2, -0.1, 0.4])
    m = rosio.fill_odometry(Odometry(), 12.345, p, q, v, w, frame, child)
    raw = cdr.OdometryEncoder(frame, child).encode(*rosio.sec_nanosec(12.345), *rosio.odometry_fields(p, q, v, w))
    assert same_as_rclpy(raw, m)
    back = deserialize_message(raw, Odometry)
    assert abs(back.twist.twist.linear.x - 0.5) > 1e-3           # rotated into the body frame, not world
    assert list(back.pose.covariance) == [0.0] * 36 and list(back.twist.covariance) == [0.0] * 36


@pytest.mark.parametrize("n_states,n_inputs,message", [(21 * 13, 20 * 6, "ok"), (0, 0, ""), (13, 6, "é fallback")])
def test_mpc_horizon_decode(n_states, n_inputs, message):
    import numpy as np
    from tdcqp_msgs.msg import MpcHorizon
    rng = np.random.default_rng(n_states)
    m = MpcHorizon()
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = 3, 10_000_000, "world"
    m.dt, m.nx, m.nu = 0.05, 13, 6
    m.states = rng.normal(size=n_states).tolist()
    m.inputs = rng.normal(size=n_inputs).tolist()
    m.status, m.status_message, m.cost, m.solve_time, m.iterations = 2, message, 12.5, 6.1e-4, 1
    d = cdr.decode_mpc_horizon(serialize_message(m))
    assert (d["sec"], d["nanosec"], d["frame_id"], d["dt"], d["nx"], d["nu"]) == (3, 10_000_000, "world", 0.05, 13, 6)
    np.testing.assert_array_equal(d["states"], np.asarray(m.states))
    np.testing.assert_array_equal(d["inputs"], np.asarray(m.inputs))
    assert (d["status"], d["status_message"], d["cost"], d["solve_time"], d["iterations"]) == (2, message, 12.5,
                                                                                                6.1e-4, 1)
    with pytest.raises(ValueError):
        cdr.decode_mpc_horizon(serialize_message(m)[:40])


@pytest.mark.parametrize("frame", FRAMES)
def test_imu_decode_fixed_layout_rejects_malformed(frame):
    """decode_imu reads at offsets computed from the frame_id's length: every truncation, a wrong
    encapsulation or an absurd frame_id length is a ValueError, never a misread."""
    raw = cdr.ImuEncoder(frame).encode(3, 5, (0.0, 0.0, 0.0, 1.0), (1.0, 2.0, 3.0), (4.0, 5.0, 6.0))
    assert cdr.decode_imu(raw) == (3, 5, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0))
    for cut in range(len(raw)):
        with pytest.raises(ValueError):
            cdr.decode_imu(raw[:cut])
    for head in (b"\x01\x00\x00\x00", b"\x00\x00\x00\x00"):      # not little-endian CDR
        with pytest.raises(ValueError):
            cdr.decode_imu(head + raw[4:])
    for n in (len(frame) + 9, 10**9):                            # frame_id longer than the message
        bad = bytearray(raw)
        struct.pack_into("<I", bad, 12, n)
        with pytest.raises(ValueError):
            cdr.decode_imu(bytes(bad))


def test_imu_decode_empty_frame_id_as_length_zero():
    """Some writers send an empty string as length 0 (no NUL): the doubles then start at offset 20."""
    m = Imu()
    m.header.stamp.sec, m.header.stamp.nanosec = 1, 2
    m.angular_velocity.x, m.linear_acceleration.z = 0.5, 9.81
    raw = bytearray(serialize_message(m))
    assert struct.unpack_from("<I", raw, 12)[0] == 1               # rclpy: length 1, the NUL; doubles at 20
    struct.pack_into("<I", raw, 12, 0)
    raw[16] = 0xAA                                                 # what was the NUL is padding now
    assert cdr.decode_imu(bytes(raw)) == (1, 2, (0.5, 0.0, 0.0), (0.0, 0.0, 9.81))


@pytest.mark.parametrize("frame", FRAMES)
def test_pose_stamped_decode(frame):
    from geometry_msgs.msg import PoseStamped
    m = PoseStamped()
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = 9, 123, frame
    m.pose.position.x, m.pose.position.y, m.pose.position.z = 0.5, -1.5, 2.25
    o = m.pose.orientation
    o.x, o.y, o.z, o.w = 0.1, -0.2, 0.3, 0.927
    raw = serialize_message(m)
    assert cdr.decode_pose_stamped(raw) == (9, 123, frame, (0.5, -1.5, 2.25), (0.1, -0.2, 0.3, 0.927))
    for cut in (0, 3, 15, len(raw) - 1):
        with pytest.raises(ValueError):
            cdr.decode_pose_stamped(raw[:cut])


@pytest.mark.parametrize("empty", [("u0",), ("du", "command"), ("u0", "du", "command", "at_limit")])
def test_inner_status_with_empty_sequences(empty):
    """rclpy writes no alignment padding after the length of an empty float64 sequence: what we
    write, rclpy reads; what rclpy writes, we read (the u0 = [] of an InnerLoopStatus was misread
    before).  rclpy's buffer is then longer than its data (its size estimate counts padding it does
    not write; the tail is uninitialised): its bytes cut to our length read back the same."""
    m = InnerLoopStatus()
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = 4, 5, "base_link"
    m.mode = "tdc"
    m.nu, m.acceleration = [0.5] * 6, [-0.5] * 6
    m.u0, m.du, m.command = [1e5 + i for i in range(6)], [1.0 * i for i in range(6)], [300.0 + i for i in range(6)]
    m.at_limit = [False, True, False, False, False, True]
    for name in empty:
        setattr(m, name, [])
    m.qp_status, m.qp_iterations, m.compute_time, m.horizon_age = 1, 3, 1e-5, 0.004
    m.holding_hover, m.status_message = False, "after the empty ones"
    fields = dict(sec=4, nanosec=5, frame_id="base_link", mode="tdc", nu=tuple(m.nu), acceleration=tuple(m.acceleration),
                  u0=tuple(m.u0), du=tuple(m.du), command=tuple(m.command), at_limit=tuple(m.at_limit),
                  qp_status=1, qp_iterations=3, compute_time=1e-5, horizon_age=0.004, holding_hover=False,
                  status_message="after the empty ones")
    raw = cdr.encode_inner_status(**fields)
    assert deserialize_message(raw, InnerLoopStatus) == m
    assert deserialize_message(serialize_message(m)[:len(raw)], InnerLoopStatus) == m
    assert cdr.decode_inner_status(serialize_message(m)) == fields


def test_inner_status_encoder_one_layout_per_mode_and_length():
    """One InnerStatusEncoder (the node's) across a live mode switch and other sequence lengths:
    each message as rclpy reads it, the cached layouts not mixed up."""
    enc = cdr.InnerStatusEncoder("base_link")
    for mode, n, message in [("tdc", 6, ""), ("tdcqp", 6, "qp: max iterations"), ("tdc", 6, "x"),
                             ("none", 4, "holding hover"), ("tdcqp", 6, "")]:
        m = InnerLoopStatus()
        m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = 8, 9, "base_link"
        m.mode, m.status_message = mode, message
        m.nu, m.acceleration = [1.5] * 6, [-2.5] * 6
        m.u0, m.du, m.command = [1e5 + i for i in range(n)], [0.5 * i for i in range(n)], [250.0 + i for i in range(n)]
        m.at_limit = [i % 2 == 0 for i in range(n)]
        m.qp_status, m.qp_iterations, m.compute_time, m.horizon_age, m.holding_hover = 1, 2, 3e-5, -1.0, True
        raw = enc.encode(8, 9, mode, m.nu, m.acceleration, m.u0, m.du, m.command, m.at_limit, 1, 2, 3e-5, -1.0, True,
                         message)
        assert same_as_rclpy(raw, m)


@pytest.mark.parametrize("frame", FRAMES)
@pytest.mark.parametrize("n", [0, 1, 6])
def test_rotor_speeds_decode_fixed_layout_rejects_malformed(frame, n):
    """decode_rotor_speeds reads at offsets computed from the frame_id's and the sequence's
    lengths: what CdrReader's walk reads, and every truncation is a ValueError, never a misread."""
    raw = cdr.RotorSpeedsEncoder(frame, n).encode(7, 999, [100.0 + i for i in range(n)])
    r = cdr.CdrReader(raw)
    assert cdr.decode_rotor_speeds(raw) == (*r.header()[:2], r.f64_sequence())
    for cut in range(r.pos):                 # (an empty sequence needs none of the encoder's padding after it)
        with pytest.raises(ValueError):
            cdr.decode_rotor_speeds(raw[:cut])
    bad = bytearray(raw)
    struct.pack_into("<I", bad, 4 + 12 + len(frame) + 1 + (-(13 + len(frame)) % 4), 10**9)   # absurd length
    with pytest.raises(ValueError):
        cdr.decode_rotor_speeds(bytes(bad))


@pytest.mark.parametrize("frame", FRAMES)
def test_header_stamp_checks_the_header(frame):
    imu = Imu()
    imu.header.stamp.sec, imu.header.stamp.nanosec, imu.header.frame_id = 3, 1_000_000, frame
    raw = serialize_message(imu)
    assert cdr.header_stamp(raw) == (3, 1_000_000)
    for bad in [raw[:cut] for cut in range(4 + 12 + len(frame) + 1)] + [b"\x01\x00\x00\x00" + raw[4:]]:
        with pytest.raises(ValueError):
            cdr.header_stamp(bad)


@pytest.mark.parametrize("frame,child", [("world", "base_link"), ("", "b"), ("odom_frame", ""), ("a", "abcdefg")])
def test_odometry_decode(frame, child):
    """Every field nmpc_node reads (and the run monitor's pose of ground_truth), as rclpy wrote it;
    a cut message is a ValueError."""
    from nav_msgs.msg import Odometry
    m = Odometry()
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id, m.child_frame_id = 7, 250_000_000, frame, child
    m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z = 1.5, -2.0, 0.25
    o = m.pose.pose.orientation
    o.x, o.y, o.z, o.w = 0.1, -0.2, 0.3, 0.927
    m.pose.covariance[3] = m.twist.covariance[35] = 5.0             # not read, skipped
    t = m.twist.twist
    t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = 9.0, -8.0, 7.0, 0.5, -0.25, 0.125
    raw = serialize_message(m)
    assert cdr.decode_odometry(raw) == (7, 250_000_000, frame, child, (1.5, -2.0, 0.25), (0.1, -0.2, 0.3, 0.927),
                                        (9.0, -8.0, 7.0), (0.5, -0.25, 0.125))
    assert cdr.decode_odometry_pose(raw) == (7, 250_000_000, (1.5, -2.0, 0.25), (0.1, -0.2, 0.3, 0.927))
    for cut in (0, 10, 60, len(raw) - 1):
        for decode in (cdr.decode_odometry, cdr.decode_odometry_pose):
            with pytest.raises(ValueError):
                decode(raw[:cut])


@pytest.mark.parametrize("n_nodes,nu,frame,message", [(21, 6, "world", ""), (2, 6, "", "max iterations"),
                                                       (21, 4, "map", "é fallback"), (3, 6, "w", "ok")])
def test_mpc_horizon_encode(n_nodes, nu, frame, message):
    """encode_mpc_horizon writes the layout of rclpy's serialisation of horizon_to_msg's message
    and it reads back field for field (the doubles bit for bit); decode_mpc_horizon reads it."""
    import numpy as np
    from tdcqp_core.horizon import Horizon
    from tdcqp_core.ros import rosio
    from tdcqp_msgs.msg import MpcHorizon
    rng = np.random.default_rng(n_nodes + nu)
    h = Horizon(t0=12.34, dt=0.05, states=rng.normal(size=(n_nodes, 13)), inputs=rng.normal(size=(n_nodes - 1, nu)),
                status=2, status_message=message, cost=3.5, solve_time=6.1e-4, iterations=1)
    raw = cdr.encode_mpc_horizon(**rosio.horizon_fields(h, frame))
    m = rosio.horizon_to_msg(h, MpcHorizon(), frame)
    assert same_as_rclpy(raw, m)
    d = cdr.decode_mpc_horizon(raw)
    np.testing.assert_array_equal(d["states"], h.states.ravel())
    np.testing.assert_array_equal(d["inputs"], np.asarray(m.inputs))


def test_mpc_horizon_encode_empty_sequences():
    """No padding after the length of an empty sequence (as rclpy writes it; its buffer is then
    longer than its data: its bytes cut to our length read back the same)."""
    import numpy as np
    from tdcqp_msgs.msg import MpcHorizon
    for states, inputs in ((np.zeros(0), np.zeros(0)), (np.arange(13.0), np.zeros(0)), (np.zeros(0), np.ones(6))):
        f = dict(sec=1, nanosec=2, frame_id="world", dt=0.05, nx=13, nu=6, states=states, inputs=inputs,
                 status=3, status_message="x", cost=0.5, solve_time=0.25, iterations=7)
        raw = cdr.encode_mpc_horizon(**f)
        m = deserialize_message(raw, MpcHorizon)
        assert (m.header.frame_id, m.nx, m.nu, list(m.states), list(m.inputs), m.status, m.status_message,
                m.cost, m.solve_time, m.iterations) == ("world", 13, 6, states.tolist(), inputs.tolist(), 3, "x",
                                                        0.5, 0.25, 7)
        assert deserialize_message(serialize_message(m)[:len(raw)], MpcHorizon) == m
