"""Two hosts on one machine: the NMPC on a "ground" host, the simulator, the inner loop and
the run monitor on a "vehicle" host, two Linux network namespaces joined by a veth pair,
DDS over UDP between them (docs/two-machines.md).  ROS-free: it runs `ip` and `tc`.

What a user does between two real machines, and what this emulates:
- discovery without multicast: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (no multicast) and
  ROS_STATIC_PEERS=<the other host's address> on each side;
- no shared memory across the link: on two machines Fast DDS cannot use it; here both
  namespaces see the same /dev/shm, so the ground host's participants get a UDP-only
  profile (config/fastdds_udp.xml) and every byte between the hosts crosses the veth;
- link faults (`tc` here has tbf but no netem): the link down for a while
  (`ip link set DEV down` on both ends), a bandwidth limit (tbf on both ends), a small MTU.

Namespaces are named tdcqp-<pid>-ground / tdcqp-<pid>-vehicle, the addresses are the
RFC 5737 documentation block 192.0.2.0/30 (never routed, on no other interface); they are
removed on exit, whatever happens (and stale ones of dead processes before a new run).
"""
from __future__ import annotations

import dataclasses
import json
import os
import re
import signal
import subprocess
import time
import xml.etree.ElementTree as ET
from pathlib import Path

HOSTS = ("ground", "vehicle")
#: which host each node runs on
NODE_HOST = {"nmpc_node": "ground", "sim_node": "vehicle", "inner_node": "vehicle", "monitor": "vehicle",
             "vehicle": "vehicle"}   # the last: the composed process (tdcqp_bringup.vehicle)
ADDRESSES = {"ground": "192.0.2.1", "vehicle": "192.0.2.2"}
PREFIX_LEN = 30
SOCKET_BUFFER = 4 * 1024 * 1024    # bytes, each DDS socket's send and receive buffer
_NS = re.compile(r"^tdcqp-(\d+)-(ground|vehicle)$")
#: the environment variable that tells a launcher it runs on the vehicle host of a two-host run
PLAN_ENV = "TDCQP_TWO_HOSTS_PLAN"


class HostsError(RuntimeError):
    pass


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    r = subprocess.run(["ip", *args], capture_output=True, text=True)
    if check and r.returncode != 0:
        raise HostsError(f"ip {' '.join(args)}: {r.stderr.strip() or r.returncode}")
    return r


def available() -> tuple[bool, str]:
    """(True, "") if network namespaces can be made here, else (False, why not)."""
    if os.geteuid() != 0:
        return False, "network namespaces need root"
    probe = f"tdcqp-{os.getpid()}-probe"
    try:
        r = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    except FileNotFoundError:
        return False, "the `ip` command (iproute2) is not installed"
    if r.returncode != 0:
        return False, f"ip netns add failed: {r.stderr.strip()}"
    _ip("netns", "del", probe, check=False)
    return True, ""


def remove_stale() -> list[str]:
    """Delete tdcqp namespaces whose process is gone (a launcher killed with SIGKILL)."""
    removed = []
    for line in _ip("netns", "list", check=False).stdout.splitlines():
        m = _NS.match(line.split()[0]) if line.strip() else None
        if m and not Path(f"/proc/{m.group(1)}").exists():
            _ip("netns", "del", m.group(0), check=False)
            removed.append(m.group(0))
    return removed


@dataclasses.dataclass
class LinkState:
    up: bool = True
    rate_kbit: float | None = None


class TwoHosts:
    """Context manager: make the two namespaces and the link, remove them on exit."""

    def __init__(self, mtu: int = 1500, rate_kbit: float | None = None, tag: int | None = None):
        if not 576 <= mtu <= 9000:
            raise ValueError(f"link MTU {mtu}; allowed: 576..9000 bytes")
        if rate_kbit is not None and not rate_kbit > 0:
            raise ValueError(f"link rate {rate_kbit} kbit/s; allowed: > 0")
        tag = os.getpid() if tag is None else tag
        self.ns = {h: f"tdcqp-{tag}-{h}" for h in HOSTS}
        self.dev = {"ground": f"tdq{tag % 100000}g", "vehicle": f"tdq{tag % 100000}v"}
        self.mtu = mtu
        self.initial_rate = rate_kbit
        self.state = LinkState()
        self._made = False

    # --- the plan: what the launcher on the vehicle host needs to know ------------------
    def plan(self) -> dict:
        return {"ns": self.ns, "dev": self.dev, "mtu": self.mtu, "rate_kbit": self.initial_rate}

    def profile(self, host: str, out_dir: Path) -> str:
        """The Fast DDS profile written by write_profiles for `host`."""
        return str(out_dir / f"fastdds_{host}.xml")

    @classmethod
    def attach(cls, plan: dict) -> "TwoHosts":
        """The hosts another process made (it removes them): run nodes, apply link faults."""
        self = cls(mtu=plan["mtu"], rate_kbit=plan["rate_kbit"])
        self.ns, self.dev = dict(plan["ns"]), dict(plan["dev"])
        return self

    @classmethod
    def from_environment(cls) -> "TwoHosts | None":
        path = os.environ.get(PLAN_ENV)
        return cls.attach(json.loads(Path(path).read_text())) if path else None

    # --- set-up and tear-down -------------------------------------------------
    def __enter__(self) -> "TwoHosts":
        ok, why = available()
        if not ok:
            raise HostsError(f"two hosts need network namespaces: {why}")
        remove_stale()
        try:
            for h in HOSTS:
                _ip("netns", "add", self.ns[h])
            self._made = True
            _ip("link", "add", self.dev["ground"], "type", "veth", "peer", "name", self.dev["vehicle"])
            for h in HOSTS:
                _ip("link", "set", self.dev[h], "netns", self.ns[h])
                _ip("-n", self.ns[h], "addr", "add", f"{ADDRESSES[h]}/{PREFIX_LEN}", "dev", self.dev[h])
                _ip("-n", self.ns[h], "link", "set", self.dev[h], "mtu", str(self.mtu))
                _ip("-n", self.ns[h], "link", "set", "lo", "up")
                _ip("-n", self.ns[h], "link", "set", self.dev[h], "up")
            if self.initial_rate:
                self.set_rate(self.initial_rate)
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        if self._made:
            for h in HOSTS:   # deleting a namespace deletes its end of the veth, and so the pair
                _ip("netns", "del", self.ns[h], check=False)
            self._made = False

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

    # --- running nodes on a host ----------------------------------------------
    def command(self, host: str, argv: list[str]) -> list[str]:
        """argv run on `host`."""
        return ["ip", "netns", "exec", self.ns[host], *argv]

    def env(self, host: str, base: dict, profile: str) -> dict:
        """The environment of a process on `host`: its Fast DDS profile (write_host_profile),
        which the rmw must not override (discovery range SYSTEM_DEFAULT: the profile's)."""
        env = dict(base, ROS_AUTOMATIC_DISCOVERY_RANGE="SYSTEM_DEFAULT", FASTRTPS_DEFAULT_PROFILES_FILE=profile)
        env.pop("ROS_STATIC_PEERS", None)
        return env

    def write_profiles(self, profile: Path, out_dir: Path) -> dict:
        """{host: path of its Fast DDS profile} in out_dir."""
        return {h: str(write_host_profile(profile, out_dir / f"fastdds_{h}.xml", ADDRESSES[h],
                                          [a for o, a in ADDRESSES.items() if o != h])) for h in HOSTS}

    # --- link faults ----------------------------------------------------------
    def set_link(self, up: bool) -> None:
        for h in HOSTS:
            _ip("-n", self.ns[h], "link", "set", self.dev[h], "up" if up else "down")
        self.state.up = up

    def set_rate(self, rate_kbit: float | None) -> None:
        """Token-bucket limit of `rate_kbit` kbit/s on both ends (None: no limit)."""
        for h in HOSTS:
            base = ["ip", "netns", "exec", self.ns[h], "tc", "qdisc"]
            subprocess.run(base + ["del", "dev", self.dev[h], "root"], capture_output=True)
            if rate_kbit is not None:
                # burst: one MTU at least, or 10 ms at the rate; queue: 50 ms of traffic at the rate
                burst = max(self.mtu + 100, int(rate_kbit * 1000 / 8 * 0.01))
                r = subprocess.run(base + ["add", "dev", self.dev[h], "root", "tbf", "rate", f"{rate_kbit:g}kbit",
                                           "burst", str(burst), "latency", "50ms"], capture_output=True, text=True)
                if r.returncode != 0:
                    raise HostsError(f"tc tbf on {self.dev[h]}: {r.stderr.strip()}")
        self.state.rate_kbit = rate_kbit

    def counters(self) -> dict:
        """Bytes, packets and drops each end sent and received (/sys via `ip -s`)."""
        out = {}
        for h in HOSTS:
            r = _ip("-n", self.ns[h], "-s", "-j", "link", "show", self.dev[h], check=False)
            try:
                st = json.loads(r.stdout)[0]["stats64"]
                out[h] = {"tx_bytes": st["tx"]["bytes"], "tx_packets": st["tx"]["packets"],
                          "tx_dropped": st["tx"]["dropped"], "rx_bytes": st["rx"]["bytes"],
                          "rx_packets": st["rx"]["packets"]}
            except (ValueError, KeyError, IndexError):
                out[h] = {}
            out[h].update(_snmp(self.ns[h]))
        return out


def _snmp(ns: str) -> dict:
    """The namespace's UDP receive errors and failed IP reassemblies (/proc/net/snmp): where a
    sample lost on the link was dropped."""
    r = subprocess.run(["ip", "netns", "exec", ns, "cat", "/proc/net/snmp"], capture_output=True, text=True)
    rows: dict = {}
    for line in r.stdout.splitlines():
        proto, _, rest = line.partition(":")
        rows.setdefault(proto, []).append(rest.split())
    want = {"Udp": ("InErrors", "RcvbufErrors"), "Ip": ("ReasmFails",)}
    out = {}
    for proto, keys in want.items():
        if len(rows.get(proto, [])) == 2:
            table = dict(zip(*rows[proto]))
            out.update({f"{proto.lower()}_{k}": int(table[k]) for k in keys if k in table})
    return out


_FASTDDS_NS = "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"


def write_host_profile(profile: Path, out: Path, address: str, peers: list[str]) -> Path:
    """The Fast DDS profile of one host, written to `out`: `profile` (the project's,
    config/fastdds.xml: its discovery timing) with the default participant on UDPv4 alone
    (no shared memory), bound to the link's `address` alone, discovering by unicast to
    `peers` (no multicast).  Why not ROS_STATIC_PEERS: with it (and the LOCALHOST range it
    needs to stay off multicast) the ground host sent every sample through two sockets, once
    from a socket bound to 0.0.0.0: measured 2.7x the packets of this profile for one topic."""
    ET.register_namespace("", _FASTDDS_NS)
    q = lambda tag: f"{{{_FASTDDS_NS}}}{tag}"   # noqa: E731
    tree = ET.parse(profile)
    root = tree.getroot()

    def sub(parent, tag, text=None):
        e = ET.SubElement(parent, q(tag))
        e.text = text
        return e

    def locators(parent, tag, addresses):
        lst = sub(parent, tag)
        for a in addresses:
            sub(sub(sub(lst, "locator"), "udpv4"), "address", a)

    descriptors = ET.Element(q("transport_descriptors"))
    d = sub(descriptors, "transport_descriptor")
    sub(d, "transport_id", "tdcqp_udp")
    sub(d, "type", "UDPv4")
    sub(sub(d, "interfaceWhiteList"), "address", address)
    # the kernel's default socket buffer (212 kB) overflowed when the run monitor lagged: 306
    # datagrams dropped (Udp RcvbufErrors) in a 6 s hover; capped by net.core.rmem_max / wmem_max
    for tag in ("sendBufferSize", "receiveBufferSize"):
        sub(d, tag, str(SOCKET_BUFFER))
    root.insert(0, descriptors)
    part = next(p for p in root.iter(q("participant")) if p.get("is_default_profile") == "true")
    rtps = part.find(q("rtps"))
    user = ET.Element(q("userTransports"))
    sub(user, "transport_id", "tdcqp_udp")
    builtin = ET.Element(q("useBuiltinTransports"))
    builtin.text = "false"
    for i, e in enumerate((user, builtin)):
        rtps.insert(i, e)
    b = rtps.find(q("builtin"))
    if b is None:
        b = sub(rtps, "builtin")
    locators(b, "metatrafficUnicastLocatorList", [address])
    locators(b, "initialPeersList", [address, *peers])
    locators(rtps, "defaultUnicastLocatorList", [address])
    out.parent.mkdir(parents=True, exist_ok=True)
    tree.write(out, xml_declaration=True, encoding="UTF-8")
    return out


class LinkSchedule:
    """link_down faults of a run, applied as the run's sim time passes their start; the link
    comes back after DURATION s of wall time (in lockstep, sim time stops while the link is
    down: the simulator waits for the horizon that cannot arrive)."""

    def __init__(self, hosts: TwoHosts, faults, log=print):
        self.hosts, self.log = hosts, log
        self.pending = sorted((f for f in faults if f.name == "link_down"), key=lambda f: f.t)
        self.up_at = None
        self.events: list[dict] = []

    def poll(self, t_sim: float) -> None:
        now = time.monotonic()
        if self.up_at is not None and now >= self.up_at:
            self.hosts.set_link(True)
            self.events[-1]["up_at_sim_s"] = t_sim
            self.log(f"run: link up at t = {t_sim:.3f} s")
            self.up_at = None
        if self.up_at is None and self.pending and t_sim >= self.pending[0].t:
            f = self.pending.pop(0)
            self.hosts.set_link(False)
            self.up_at = now + f.duration
            self.events.append({"spec": f.spec, "down_at_sim_s": t_sim, "wall_s": f.duration})
            self.log(f"run: link down at t = {t_sim:.3f} s for {f.duration:g} s of wall time")

    def close(self) -> None:
        if self.up_at is not None:
            self.hosts.set_link(True)
            self.up_at = None


def launch_on_two_hosts(argv: list[str], out_dir: Path, mtu: int, rate_kbit: float | None, log=print) -> int:
    """`tdcqp run --hosts two`: make the hosts, run this launcher again (argv) on the vehicle
    host, remove the hosts whatever happens.  Ctrl-C reaches the inner launcher (same
    process group), which stops its graph; SIGTERM to this one is passed on."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with TwoHosts(mtu=mtu, rate_kbit=rate_kbit) as hosts:
        plan = out_dir / "two_hosts.json"
        plan.write_text(json.dumps(hosts.plan(), indent=2) + "\n")
        log(f"run: two hosts: ground {hosts.ns['ground']} ({ADDRESSES['ground']}, nmpc_node), vehicle "
            f"{hosts.ns['vehicle']} ({ADDRESSES['vehicle']}: sim_node, inner_node, monitor), MTU {mtu}"
            + (f", {rate_kbit:g} kbit/s" if rate_kbit else ""))
        profiles = hosts.write_profiles(Path(os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"]), out_dir)
        env = hosts.env("vehicle", dict(os.environ, **{PLAN_ENV: str(plan)}), profiles["vehicle"])
        child = subprocess.Popen(hosts.command("vehicle", argv), env=env)
        old = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT,)}
        old[signal.SIGTERM] = signal.signal(signal.SIGTERM, lambda s, f: child.send_signal(signal.SIGTERM))
        try:
            return child.wait()
        finally:
            for sig, h in old.items():
                signal.signal(sig, h)
            if child.poll() is None:
                child.kill()
                child.wait()


__all__ = ["TwoHosts", "LinkSchedule", "launch_on_two_hosts", "PLAN_ENV", "HostsError", "available", "remove_stale", "NODE_HOST", "ADDRESSES"]
