"""Two hosts (docs/two-machines.md): the NMPC in one network namespace, the simulator, the
inner loop and the monitor in another, DDS over UDP across a veth pair.  The namespace tests
need root and iproute2; they are skipped, with the reason, where namespaces cannot be made."""
import json
import os
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from domains import domain
from tdcqp_bringup import twohosts
from tdcqp_bringup.faults import parse_fault

ROOT = Path(__file__).resolve().parents[2]
CAN, WHY = twohosts.available()
needs_namespaces = pytest.mark.skipif(not CAN, reason=f"network namespaces cannot be made here: {WHY}")


def _namespaces() -> set[str]:
    out = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    return {line.split()[0] for line in out.splitlines() if line.strip()}


def test_host_profile_is_udp_on_the_link_address_unicast_discovery_and_keeps_the_discovery_timing(tmp_path):
    src = ROOT / "src" / "tdcqp_bringup" / "config" / "fastdds.xml"
    out = twohosts.write_host_profile(src, tmp_path / "g.xml", "192.0.2.1", ["192.0.2.2"])
    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ET.parse(out).getroot()
    part = root.find("f:participant[@is_default_profile='true']", ns)
    assert part.find("f:rtps/f:useBuiltinTransports", ns).text == "false"      # no shared memory
    tid = part.find("f:rtps/f:userTransports/f:transport_id", ns).text
    desc = root.find(f"f:transport_descriptors/f:transport_descriptor[f:transport_id='{tid}']", ns)
    assert desc.find("f:type", ns).text == "UDPv4"
    assert [a.text for a in desc.findall("f:interfaceWhiteList/f:address", ns)] == ["192.0.2.1"]
    addresses = lambda path: [a.text for a in part.findall(path + "/f:locator/f:udpv4/f:address", ns)]  # noqa: E731
    assert addresses("f:rtps/f:builtin/f:initialPeersList") == ["192.0.2.1", "192.0.2.2"]
    assert addresses("f:rtps/f:builtin/f:metatrafficUnicastLocatorList") == ["192.0.2.1"]
    assert part.find("f:rtps/f:builtin/f:metatrafficMulticastLocatorList", ns) is None      # no multicast
    src_count = ET.parse(src).getroot().find(".//f:initialAnnouncements/f:count", ns).text
    assert part.find(".//f:initialAnnouncements/f:count", ns).text == src_count


class _FakeHosts:
    def __init__(self):
        self.calls = []

    def set_link(self, up):
        self.calls.append(up)


def test_link_schedule_takes_the_link_down_at_sim_time_and_back_after_wall_time(monkeypatch):
    clock = [100.0]
    monkeypatch.setattr(twohosts.time, "monotonic", lambda: clock[0])
    hosts = _FakeHosts()
    s = twohosts.LinkSchedule(hosts, [parse_fault("link_down@2:0.5"), parse_fault("nmpc_stall@1:1")], log=lambda m: None)
    s.poll(1.999)
    assert hosts.calls == []
    s.poll(2.0)
    assert hosts.calls == [False]
    clock[0] += 0.49                      # sim time may stand still (lockstep): wall time decides
    s.poll(2.0)
    assert hosts.calls == [False]
    clock[0] += 0.02
    s.poll(2.0)
    assert hosts.calls == [False, True]
    assert s.events == [{"spec": "link_down@2:0.5", "down_at_sim_s": 2.0, "wall_s": 0.5, "up_at_sim_s": 2.0}]


def test_link_down_without_two_hosts_is_refused():
    from tdcqp_bringup.faults import check_faults
    with pytest.raises(ValueError, match="--hosts two"):
        check_faults([parse_fault("link_down@1:0.5")], 5.0, in_process=False)


@needs_namespaces
def test_namespaces_are_removed_even_when_the_run_fails():
    with pytest.raises(RuntimeError, match="boom"):
        with twohosts.TwoHosts(mtu=1400) as h:
            made = set(h.ns.values())
            assert made <= _namespaces()
            raise RuntimeError("boom")
    assert not made & _namespaces()


def _run_two_hosts(out: Path, *extra) -> tuple[int, dict]:
    env = dict(os.environ, ROS_DOMAIN_ID=domain(5), PYTHONUNBUFFERED="1")
    r = subprocess.run([str(ROOT / "tools" / "run"), "tdcqp", "run", "--scenario", "hover", "--inner", "tdcqp",
                        "--duration", "2", "--hosts", "two", "--out", str(out), *extra],
                       capture_output=True, text=True, env=env, timeout=300)
    m = json.loads((out / "metrics.json").read_text()) if (out / "metrics.json").exists() else {}
    return r.returncode, m


@needs_namespaces
def test_two_hosts_lockstep_flies_over_the_link_loses_nothing_and_repeats(tmp_path):
    runs = []
    for i in range(2):
        rc, m = _run_two_hosts(tmp_path / f"r{i}")
        assert rc == 0, m
        made = set(json.loads((tmp_path / f"r{i}" / "two_hosts.json").read_text())["ns"].values())
        assert made and not made & _namespaces()          # this run's namespaces are gone
        runs.append(m)
    m = runs[0]
    assert not m["crashed"] and m["end_state"] == "finished"
    # every horizon crossed the link: the ground host sent at least their bytes
    n_h = m["messages"]["mpc/horizon"]
    assert n_h == m["published"]["mpc/horizon"] == 200
    horizon_bytes = 8 * (21 * 13 + 20 * 6)
    assert m["two_hosts"]["counters"]["ground"]["tx_bytes"] > n_h * horizon_bytes
    for topic, n in m["published"].items():     # every topic the monitor took (not recording: docs/metrics-and-bags.md "The run monitor")
        assert m["messages"].get(topic, n) == n, topic
    assert m["horizon_latency_ms"]["p50"] > 0.0           # DDS source -> reception, across the link
    for host in ("ground", "vehicle"):                    # no datagram dropped on either host
        assert m["two_hosts"]["counters"][host]["udp_RcvbufErrors"] == 0
    # lockstep across two hosts is repeatable with one seed
    a, b = (np.load(tmp_path / f"r{i}" / "timeseries.npz") for i in range(2))
    assert np.array_equal(a["truth_p"], b["truth_p"]) and np.array_equal(a["cmd_speeds"], b["cmd_speeds"])
