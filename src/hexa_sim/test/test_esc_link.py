"""The ESCs' command timeout (hexa_sim.esc_link) and the starvation verdict of a realtime run
(run_metrics.starvation)."""
import numpy as np
import pytest

from hexa_sim.esc_link import EscLink


def test_motors_take_the_last_command_within_the_timeout_and_stop_after_it():
    esc = EscLink(timeout=0.05, action="stop", dt=0.001, n_rotors=6)
    cmd = np.full(6, 300.0)
    esc.on_command(10)
    assert esc.motors(10 + 50, cmd) is cmd          # 50 ms: still within
    out = esc.motors(10 + 51, cmd)                  # 51 ms without a command: stopped
    np.testing.assert_array_equal(out, np.zeros(6))
    esc.motors(10 + 52, cmd)
    assert esc.counters["esc_timeouts"] == 1 and esc.counters["esc_timeout_ticks"] == 2
    esc.on_command(63)                              # the next valid command re-arms
    assert esc.motors(63, cmd) is cmd
    assert esc.counters["longest_command_gap_ms"] == pytest.approx(52.0)


def test_hold_keeps_the_last_command_and_counts_the_gap():
    esc = EscLink(timeout=0.02, action="hold", dt=0.001, n_rotors=6)
    cmd = np.full(6, 250.0)
    esc.on_command(0)
    assert all(esc.motors(k, cmd) is cmd for k in range(1, 100))
    assert esc.counters["esc_timeouts"] == 1 and esc.counters["esc_timeout_ticks"] == 99 - 20


def test_off_and_before_the_first_command_the_command_passes():
    cmd = np.full(6, 1.0)
    assert EscLink(0.0, "stop", 0.001, 6).motors(10_000, cmd) is cmd      # off (lockstep)
    assert EscLink(0.05, "stop", 0.001, 6).motors(10_000, cmd) is cmd     # no command yet: the start's idle


def test_an_unknown_action_is_refused():
    with pytest.raises(ValueError, match="stop, hold"):
        EscLink(0.05, "coast", 0.001, 6)


def test_a_realtime_run_that_ran_late_says_why():
    from tdcqp_bringup.run_metrics import starvation
    assert starvation({"deadline_miss_fraction": 0.004}, {"esc_timeouts": 0}, {"loop.late_horizon_ticks": 0},
                      False) == []
    why = starvation({"deadline_miss_fraction": 0.2}, {"esc_timeouts": 2, "longest_command_gap_ms": 180.0},
                     {"loop.late_horizon_ticks": 40}, False)
    assert why == ["20.0 % of the 1 kHz ticks late", "2 ESC timeouts (longest command gap 180 ms)",
                   "40 ticks on a late horizon"]
    # an injected NMPC fault makes late horizons on purpose: not starvation
    assert starvation({"deadline_miss_fraction": 0.0}, {}, {"loop.late_horizon_ticks": 40}, True) == []
