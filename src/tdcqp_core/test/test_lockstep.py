"""The lockstep protocol (tdcqp_core.lockstep, DESIGN.md "Time"): the simulator's gate, the
inner loop's gate and the mocap fusion delay on their own (flown in
tests/integration/test_lockstep_flights.py)."""
from tdcqp_core.lockstep import FusionDelay, InnerGate, SimGate

DT = 1e-3


# --- the simulator's gate -------------------------------------------------------------
def test_sim_gate_waits_for_the_command_and_on_nmpc_ticks_for_the_horizon():
    g = SimGate(nmpc_every=10, dt=DT)
    assert g.ready()                    # nothing sent yet
    g.sent(9)
    assert not g.ready()
    g.on_command(8)                     # an older command does not answer tick 9
    assert not g.ready()
    g.on_command(9)
    assert g.ready()                    # tick 9 is not an NMPC tick
    g.sent(10)
    g.on_command(10)
    assert not g.ready() and g.waiting_only_for_horizon()
    g.on_horizon(10)
    assert g.ready() and not g.waiting_only_for_horizon()


def test_sim_gate_does_not_wait_for_horizons_in_a_gap_and_counts_them():
    g = SimGate(nmpc_every=10, dt=DT, horizon_gaps=((0.015, 0.035),))
    for j, waits in ((10, True), (20, False), (30, False), (40, True)):
        g.sent(j)
        g.on_command(j)
        assert g.ready() is (not waits), j
    assert g.horizon_ticks_not_awaited == 2


# --- the inner loop's gate ------------------------------------------------------------
def test_inner_gate_holds_the_tick_after_an_nmpc_tick_until_its_horizon_arrives():
    g = InnerGate(nmpc_every=10, dt=DT)
    assert g.admit(5, "s5", now=0.0) == [(5, "s5")]       # no NMPC tick before it in this period
    g.on_horizon(0)
    assert g.admit(11, "s11", now=0.0) == []                # the simulator had horizon 10, we do not
    assert g.pending[0] == 11 and g.deferred == 1 and g.early == 1
    assert g.on_horizon(10) == [(11, "s11")]                # released by its arrival
    assert g.admit(12, "s12", now=0.0) == [(12, "s12")]     # later ticks of the period run at once
    assert g.admit(21, "s21", now=0.0) == []
    assert g.on_horizon(30) == [(21, "s21")]                # a newer horizon releases it too


def test_inner_gate_times_out_counts_and_does_not_wait_in_gaps_or_when_disabled():
    g = InnerGate(nmpc_every=10, dt=DT, timeout=0.5, horizon_gaps=((0.015, 0.025),))
    assert g.admit(11, "a", now=0.0) == []
    assert g.expire(now=0.4) == []
    assert g.expire(now=0.6) == [(11, "a")] and g.timed_out == 1
    assert g.admit(21, "b", now=1.0) == [(21, "b")]         # tick 20 is in the gap: not awaited
    assert g.stop_waiting() == [] and not g.enabled
    assert g.admit(31, "c", now=1.0) == [(31, "c")]
    assert g.early == 2 and g.deferred == 1                 # the race still counted, not held
    off = InnerGate(nmpc_every=10, dt=DT, enabled=False)
    assert off.admit(11, "d", now=0.0) == [(11, "d")] and off.early == 1


def test_inner_gate_never_holds_two_ticks():
    g = InnerGate(nmpc_every=10, dt=DT)
    assert g.admit(11, "a", now=0.0) == []
    assert g.admit(12, "b", now=0.0) == [(11, "a"), (12, "b")] and g.overtaken == 1


def test_with_a_lead_the_gates_wait_for_horizon_g_only_when_its_tick_uses_it():
    """NMPC latency 3 ms (lead 2): the inner loop applies horizon g from tick g + 3, so the
    simulator steps past g and g + 1 without it and waits only past g + 2; the inner loop holds
    IMU g + 3, not g + 1."""
    from tdcqp_core.lockstep import horizon_lead
    assert horizon_lead(0.0, DT) == 0 and horizon_lead(0.001, DT) == 0
    assert horizon_lead(0.003, DT) == 2 and horizon_lead(0.0025, DT) == 2
    s = SimGate(nmpc_every=10, dt=DT, lead=2)
    for j, waits in ((10, False), (11, False), (12, True)):
        s.sent(j)
        s.on_command(j)
        assert s.ready() is (not waits) and s.waiting_only_for_horizon() is waits, j
    s.on_horizon(10)
    assert s.ready()
    first = SimGate(nmpc_every=10, dt=DT, lead=2)
    first.sent(2)
    first.on_command(2)
    assert not first.ready()                               # 2 - lead = 0, an NMPC tick: horizon 0 awaited
    g = InnerGate(nmpc_every=10, dt=DT, lead=2)
    g.on_horizon(0)
    assert g.admit(11, "s11", now=0.0) == [(11, "s11")]    # uses horizon 0 still
    assert g.admit(12, "s12", now=0.0) == [(12, "s12")]
    assert g.admit(13, "s13", now=0.0) == []                # its tick applies horizon 10
    assert g.on_horizon(10) == [(13, "s13")]


# --- the mocap fusion delay -----------------------------------------------------------
def test_fusion_delay_fuses_each_sample_at_the_first_tick_past_its_delay_and_counts_late_ones():
    f = FusionDelay(0.007)
    f.push(0.010, "m10")
    f.push(0.005, "m5")
    assert f.due(0.011) == []
    assert f.due(0.012) == [(0.005, "m5")]
    assert f.due(0.016) == []
    assert f.due(0.017) == [(0.010, "m10")]                 # exactly t + delay
    f.push(0.009, "late")                                   # its tick (0.016) has passed
    assert f.late == 1 and f.due(0.018) == [(0.009, "late")]
