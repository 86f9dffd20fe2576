"""tdcqp_core.ros.diagnostics: a node's summary goes out on /diagnostics as text and comes
back, through parse_status, as the same Python values (what runner, faults and monitor read)."""
from __future__ import annotations

import math

import numpy as np

from tdcqp_core.ros import diagnostics

SUMMARY = {
    "state": "crashed", "sim_time": 3.217, "wall_time": 12.0, "ticks": 3217, "crashed": True,
    "crash_time": 3.2170000000000005, "crash_reason": "tilt 91.3 deg > 90 deg", "deadline_misses": 0,
    "sched_fifo": "off", "cpu_affinity": "cpu 1", "latency_us_p50": float("nan"), "mocap_lost": False,
    "window_start": None, "negative": -4, "big": 10 ** 15, "tiny": 1e-300, "np_float": np.float64(0.1),
    "np_int": np.int64(7), "np_bool": np.bool_(True),
    "published": {"imu": 3217, "mpc/horizon": 322}, "rejected": {"rotor_speed_cmd": 2},
    "metrics": {"window_ticks": 3000, "horizon_age_ms_p50": 0.25, "window_end": None},
}


class _Node:
    def get_fully_qualified_name(self) -> str:
        return "/sim_node"


def _same(a, b) -> bool:
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b and type(a) is type(b)


def _py(v):
    """The Python value a numpy scalar stands for (what the text of either says)."""
    return v.item() if isinstance(v, np.generic) else v


def test_a_status_on_the_wire_reads_back_as_the_summary():
    from builtin_interfaces.msg import Time
    arr = diagnostics.diagnostic_array(_Node(), Time(sec=3), diagnostics.SIM, 2, "crashed", SUMMARY)
    st = arr.status[0]
    assert st.name == "hexa_sim" and st.hardware_id == "/sim_node"
    text = {kv.key: kv.value for kv in st.values}
    assert text["crashed"] == "True" and text["published.imu"] == "3217" and text["window_start"] == "None"
    assert text["crash_time"] == "3.2170000000000005"        # the wire format: str(value), as before
    back = diagnostics.parse_status(st)
    flat = diagnostics.report(SUMMARY)
    assert list(back) == list(flat)
    for key, value in flat.items():
        assert _same(back[key], _py(value)), (key, back[key], value)


def test_text_keys_stay_text_and_other_words_are_kept():
    assert diagnostics.parse_value("state", "None") == "None"        # a text key is never read as a value
    assert diagnostics.parse_value("cpu_affinity", "1") == "1"
    assert diagnostics.parse_value("x", "1") == 1 and diagnostics.parse_value("x", "1.0") == 1.0
    assert diagnostics.parse_value("x", "inf") == math.inf
    assert diagnostics.parse_value("x", "[0, 1]") == "[0, 1]"        # not a scalar: the text


def test_count_and_section():
    flat = diagnostics.report(SUMMARY)
    assert diagnostics.count(flat, "rejected.rotor_speed_cmd") == 2
    assert diagnostics.count(flat, "rejected.imu") is None           # not reported
    assert diagnostics.count(flat, "crashed") is None                # a flag is not a count
    assert diagnostics.count(flat, "latency_us_p50") is None         # nor is nan
    assert diagnostics.section(flat, diagnostics.PUBLISHED) == {"imu": 3217, "mpc/horizon": 322}


def test_the_run_monitor_reads_the_end_of_the_run_typed():
    from builtin_interfaces.msg import Time
    from tdcqp_bringup.monitor import RunData
    data = RunData()
    data._on_diagnostics(diagnostics.diagnostic_array(_Node(), Time(), diagnostics.SIM, 2, "", SUMMARY))
    assert data.end_state == "crashed"
    assert data.sim_status["crashed"] is True and data.sim_status["crash_time"] == SUMMARY["crash_time"]
    assert data.published_counts() == {"imu": 3217, "mpc/horizon": 322}
    running = dict(SUMMARY, state="running")
    data = RunData()
    data._on_diagnostics(diagnostics.diagnostic_array(_Node(), Time(), diagnostics.SIM, 0, "", running))
    assert data.end_state is None


def test_end_states_are_the_simulators():
    from hexa_sim.sim_node import EXIT_CODES
    assert set(diagnostics.END_STATES) == set(EXIT_CODES)
