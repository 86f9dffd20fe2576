"""tdcqp sweep SPEC.yaml --out DIR: Monte Carlo flights over mismatch, saturation and controller.

Each flight is `tdcqp run --engine direct` (runner.run, lockstep, the same metrics.json; `--engine
graph` flies the ROS 2 graph in one process instead, the same flight bit for bit); the sweep
only writes the flight's scenario file (the base scenario with the flight's parameters set) and
collects what the runner returns.  Flights run in local worker processes (one per core by
default) or, with `--scheduler ADDRESS`, on a Dask distributed cluster: the same task function
`fly`.  Each worker process claims its own ROS domain id (a lock file per id, released when the
process dies) so that two flights never hear each other.

The spec (YAML; config/sweeps/default.yaml is an example):

    name: default
    base: S1                      # scenario every flight starts from (name or file)
    controllers: [none, tdc, tdcqp]
    duration: null                # s of sim time per flight; null: the trajectory's own
    samples: 2                    # Monte Carlo draws per grid cell (run seeds 0..samples-1)
    seed: 0                       # seed of the draws of the random axes
    set: {NODE.PARAM: value}      # fixed for every flight (NODE: sim_node | nmpc_node | inner_node)
    axes:                         # the grid is the product of the axes with values/levels
      f_m: {param: nmpc_node.trajectory.peak_frequency, values: [0.4, 0.6]}
      inertia: {param: sim_node.mismatch.inertia_scale, op: scale, values: [1.0, 1.3]}
      payload: {levels: {none: {}, arm: {sim_node.payload.count: 1, ...}}}
      twist: {param: sim_node.mismatch.tilt_deg, op: add, uniform: [0.0, 2.0]}   # drawn per flight
    map: [f_m, payload]           # the two axes of the crash-rate map

`op` is `set` (default), `scale` (multiplies the base value, element-wise for lists) or `add`.
A random axis (`uniform: [lo, hi]` or `normal: [mean, std]`) is drawn once per (cell, sample),
the same draw for every controller, so controllers are compared on the same plants.

Outputs in DIR: flights.jsonl (one line per finished flight, appended and flushed as it ends:
the resume log), flights.csv (the same as a table, rewritten after each flight), sweep.json
(spec, counts, wall time, machine load, the summary), summary.md / summary.csv (per cell and
controller: crash rate with a 95 % Wilson interval, bound-violation rate, median and p90 RMS,
the RMS against NMPC alone on the same plant and seed), crash_map.png (per controller, over the
two map axes, cells annotated with n), rms_box.png; flights/<id>/ holds each flight's run.
Re-running the same spec into the same DIR skips the flights already in flights.jsonl.
"""
from __future__ import annotations

import copy
import csv
import fcntl
import hashlib
import itertools
import json
import math
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from tdcqp_bringup.scenario import NODES, scenario_path, split_controller
from tdcqp_core.config import load_yaml, safe_load

OPS = ("set", "scale", "add")
Z95 = 1.959963984540054


# ------------------------------------------------------------------------------ the spec
class SpecError(ValueError):
    pass


def _split(key: str) -> tuple[str, str]:
    node, _, param = key.partition(".")
    if node not in NODES or not param:
        raise SpecError(f"parameter {key!r}: write NODE.PARAM with NODE one of {', '.join(NODES)}")
    return node, param


def load_spec(path) -> dict:
    """The spec file, checked; "{spec_dir}" in a string value is the file's directory (so a spec
    can name files installed beside it, e.g. config/vehicles/*.yaml)."""
    spec = safe_load(Path(path).read_text()) or {}
    d = str(Path(path).resolve().parent)

    def subst(x):
        if isinstance(x, str):
            return x.replace("{spec_dir}", d)
        if isinstance(x, dict):
            return {k: subst(v) for k, v in x.items()}
        if isinstance(x, list):
            return [subst(v) for v in x]
        return x
    return check_spec(subst(spec))


def check_spec(spec: dict) -> dict:
    spec = copy.deepcopy(spec)
    spec.setdefault("name", "sweep")
    spec.setdefault("base", "S1")
    spec.setdefault("controllers", ["none", "tdc", "tdcqp"])
    spec.setdefault("duration", None)
    spec.setdefault("samples", 1)
    spec.setdefault("seed", 0)
    spec.setdefault("set", {})
    spec.setdefault("axes", {})
    scenario_path(str(spec["base"]))  # raises ValueError naming what is allowed
    for c in spec["controllers"]:
        try:
            split_controller(c)
        except ValueError as e:
            raise SpecError(str(e)) from None
    if not (isinstance(spec["samples"], int) and spec["samples"] >= 1):
        raise SpecError(f"samples = {spec['samples']!r}; allowed: an integer >= 1")
    for k in spec["set"]:
        _split(k)
    for name, ax in spec["axes"].items():
        kinds = [k for k in ("values", "levels", "uniform", "normal") if k in ax]
        if len(kinds) != 1:
            raise SpecError(f"axis {name}: give exactly one of values, levels, uniform, normal")
        if ax.get("op", "set") not in OPS:
            raise SpecError(f"axis {name}: op {ax['op']!r}; allowed: {', '.join(OPS)}")
        if kinds[0] == "levels":
            for lv, params in (ax["levels"] or {}).items():
                for k in params or {}:
                    _split(k)
        else:
            if "param" not in ax:
                raise SpecError(f"axis {name}: 'param: NODE.PARAM' is required with {kinds[0]}")
            if ax["param"] != "seed":
                _split(ax["param"])
        if kinds[0] in ("uniform", "normal") and len(ax[kinds[0]]) != 2:
            raise SpecError(f"axis {name}: {kinds[0]} takes [a, b]")
    grid = grid_axes(spec)
    spec.setdefault("map", grid[:2])
    if len(spec["map"]) != 2 or any(a not in grid for a in spec["map"]):
        raise SpecError(f"map = {spec['map']!r}: two of the grid axes {grid}")
    return spec


def grid_axes(spec) -> list[str]:
    return [n for n, ax in spec["axes"].items() if "values" in ax or "levels" in ax]


def random_axes(spec) -> list[str]:
    return [n for n, ax in spec["axes"].items() if "uniform" in ax or "normal" in ax]


def _apply(params: dict, base: dict, key: str, value, op: str) -> None:
    """params[node][param] = value (op set) / base * value (scale) / base + value (add)."""
    node, p = _split(key)
    if op != "set":
        b = params.get(node, {}).get(p, base[node].get(p))
        if b is None:
            raise SpecError(f"{key}: op {op} needs a base value, and neither the scenario nor the defaults have one")
        bv = np.asarray(b, float)
        v = bv * float(value) if op == "scale" else bv + float(value)
        value = v.tolist() if isinstance(b, list) else float(v)
    params.setdefault(node, {})[p] = value


def base_parameters(spec) -> dict:
    """Package defaults < base scenario, per node (what `op: scale|add` act on)."""
    from tdcqp_bringup.scenario import RunConfig
    cfg = RunConfig(str(spec["base"]))
    return {n: cfg.base_parameters(n) for n in NODES}


def flights(spec) -> list[dict]:
    """Every flight of the spec, in a fixed order (grid cell, sample, controller)."""
    base = base_parameters(spec)
    grid = grid_axes(spec)
    rng = np.random.default_rng(int(spec["seed"]))
    choices = []
    for name in grid:
        ax = spec["axes"][name]
        if "values" in ax:
            choices.append([(v, v) for v in ax["values"]])
        else:
            choices.append(list((ax["levels"] or {}).items()))
    out = []
    for combo in itertools.product(*choices) if grid else [()]:
        cell = {name: (lab if not isinstance(lab, float) else float(lab)) for name, (lab, _) in zip(grid, combo)}
        for s in range(int(spec["samples"])):
            params: dict = {}
            for k, v in spec["set"].items():
                _apply(params, base, k, v, "set")
            seed = s
            draws = {}
            for name, (lab, val) in zip(grid, combo):
                ax = spec["axes"][name]
                if "levels" in ax:
                    for k, v in (val or {}).items():
                        _apply(params, base, k, v, "set")
                elif ax["param"] == "seed":
                    seed = int(val)
                else:
                    _apply(params, base, ax["param"], val, ax.get("op", "set"))
            for name in random_axes(spec):  # drawn in a fixed order: the same plants for every controller
                ax = spec["axes"][name]
                a, b = (float(x) for x in ax.get("uniform") or ax["normal"])
                x = rng.uniform(a, b) if "uniform" in ax else rng.normal(a, b)
                draws[name] = round(float(x), 6)
                _apply(params, base, ax["param"], draws[name], ax.get("op", "set"))
            for c in spec["controllers"]:
                f = {"controller": c, "cell": cell, "sample": s, "seed": seed, "draws": draws,
                     "params": params, "duration": spec["duration"], "base": str(spec["base"])}
                f["id"] = flight_id(f)
                out.append(f)
    return out


def flight_id(f: dict) -> str:
    key = json.dumps({k: f[k] for k in ("controller", "seed", "params", "duration", "base")}, sort_keys=True,
                     default=str)
    return hashlib.sha1(key.encode()).hexdigest()[:12]


# ------------------------------------------------------------------------------ one flight
class _QuotedDumper(yaml.SafeDumper):
    """Strings quoted: a ROS params file reads a bare y / n / on as a boolean."""


_QuotedDumper.add_representer(str, lambda d, s: d.represent_scalar("tag:yaml.org,2002:str", s, style='"'))


def write_scenario(f: dict, path: Path) -> Path:
    """The base scenario file with the flight's parameters set in its node blocks."""
    data = load_yaml(scenario_path(f["base"]))     # parsed once per worker, a copy per flight
    for node, params in f["params"].items():
        block = data.setdefault(f"/**/{node}", {}).setdefault("ros__parameters", {})
        block.update(params)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as fh:
        fh.write(f"# tdcqp sweep flight {f['id']}: base {f['base']}, cell {json.dumps(f['cell'])}, "
                 f"sample {f['sample']}, draws {json.dumps(f['draws'])}\n")
        yaml.dump(data, fh, Dumper=_QuotedDumper, sort_keys=False)
    return path


_DOMAIN_LOCK = None


def claim_domain(lo: int, hi: int) -> int:
    """Claim a ROS domain id in [lo, hi] for this process (a flock on a lock file, held while the
    process lives; a killed process releases it) and set ROS_DOMAIN_ID to it."""
    global _DOMAIN_LOCK
    if _DOMAIN_LOCK is not None:
        return _DOMAIN_LOCK[1]
    lock_dir = Path(os.environ.get("TDCQP_SWEEP_LOCK_DIR", "/tmp/tdcqp-domains"))
    lock_dir.mkdir(parents=True, exist_ok=True)
    for d in range(lo, hi + 1):
        fh = open(lock_dir / f"domain-{d}.lock", "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        _DOMAIN_LOCK = (fh, d)
        os.environ["ROS_DOMAIN_ID"] = str(d)
        return d
    raise RuntimeError(f"no free ROS domain id in {lo}..{hi} (every one is held by another sweep worker)")


def fly(f: dict, out_root: str, domains: tuple[int, int], engine: str = "direct") -> dict:
    """The task function (local workers and Dask alike): one flight -> one row of flights.csv."""
    from tdcqp_bringup.runner import run
    from tdcqp_bringup.scenario import RunConfig
    domain = claim_domain(*domains)
    d = Path(out_root) / "flights" / f["id"]
    scen = write_scenario(f, d / "scenario.yaml")
    t0 = time.monotonic()
    row = {"id": f["id"], "controller": f["controller"], **{f"cell.{k}": v for k, v in f["cell"].items()},
           "sample": f["sample"], "seed": f["seed"], **{f"draw.{k}": v for k, v in f["draws"].items()},
           "domain": domain, "host": os.uname().nodename}
    try:
        mode, profile = split_controller(f["controller"])
        cfg = RunConfig(str(scen), inner=mode, seed=int(f["seed"]), duration=f["duration"], profile=profile)
        with open(d / "run.log", "w") as logf, _output_to(logf):
            m = run(cfg, d, in_process=engine == "graph", engine=engine,
                    log=lambda s: print(s, file=logf, flush=True))
    except Exception as e:  # noqa: BLE001  a flight that cannot run is a row saying why, not a dead sweep
        row.update(end_state="error", error=f"{type(e).__name__}: {e}", wall_s=time.monotonic() - t0)
        return row
    row.update(metrics_row(m))
    row["wall_s"] = round(time.monotonic() - t0, 2)
    return row


class _output_to:
    """The nodes' log lines (rcutils writes to fd 1/2) go to the flight's run.log, not the sweep's terminal."""

    def __init__(self, fh):
        self.fh = fh

    def __enter__(self):
        sys.stdout.flush()
        sys.stderr.flush()
        self.saved = (os.dup(1), os.dup(2))
        os.dup2(self.fh.fileno(), 1)
        os.dup2(self.fh.fileno(), 2)

    def __exit__(self, *exc):
        sys.stdout.flush()
        sys.stderr.flush()
        for fd, saved in zip((1, 2), self.saved):
            os.dup2(saved, fd)
            os.close(saved)
        return False


def metrics_row(m: dict) -> dict:
    rp, rq = m.get("rms_position_m"), m.get("rms_attitude_deg")
    row = {"end_state": m["end_state"], "crashed": bool(m["crashed"]), "crash_time_s": m["crash_time_s"],
           "crash_reason": m.get("crash_reason"), "duration_s": m["duration_s"],
           "e_p_m": float(np.linalg.norm(rp)) if rp else None, "e_q_deg": float(np.linalg.norm(rq)) if rq else None,
           "input_bound_violations": m["input_bound_violations"],
           "saturated_fraction": m["saturated_fraction"], "sim_wall_s": m["wall_s"]}
    for i, a in enumerate("xyz"):
        row[f"e_p_{a}_m"] = rp[i] if rp else None
    for i, a in enumerate(("roll", "pitch", "yaw")):
        row[f"e_q_{a}_deg"] = rq[i] if rq else None
    for k, v in (m.get("qp_paths") or {}).items():
        row[f"qp.{k}"] = v
    return row


# ------------------------------------------------------------------------------ the sweep
def _worker_init():
    """Local worker: die with the sweep (Linux PR_SET_PDEATHSIG), ignore Ctrl-C (the sweep stops us)."""
    try:
        import ctypes
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)
    except (OSError, AttributeError):
        pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def read_done(out: Path) -> dict:
    """Finished flights of flights.jsonl (id -> row); a line cut by a kill is dropped (and the
    file truncated to the last whole line)."""
    log = out / "flights.jsonl"
    rows = {}
    if not log.exists():
        return rows
    good = 0
    with open(log, "rb") as fh:
        for line in fh:
            if not line.endswith(b"\n"):
                break
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                break
            good += len(line)
            if r.get("end_state") in ("finished", "crashed"):
                rows[r["id"]] = r
    if good != log.stat().st_size:
        with open(log, "r+b") as fh:
            fh.truncate(good)
    return rows


def write_csv(rows: list[dict], path: Path) -> None:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def _fmt_eta(s: float) -> str:
    s = int(round(s))
    return f"{s // 60}:{s % 60:02d}"


def default_domains() -> tuple[int, int]:
    """TDCQP_SWEEP_DOMAINS=LO-HI, else ROS_DOMAIN_ID .. ROS_DOMAIN_ID + 19 (at most 232)."""
    env = os.environ.get("TDCQP_SWEEP_DOMAINS")
    if env:
        lo, hi = (int(x) for x in env.split("-"))
        return lo, hi
    lo = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    return lo, min(lo + 19, 232)


def run_sweep(spec: dict, out: Path, jobs: int | None = None, scheduler: str | None = None,
              domains: tuple[int, int] | None = None, log=print, engine: str = "direct") -> dict:
    """Run every flight of `spec` not yet in OUT/flights.jsonl; write the outputs; return sweep.json."""
    from tdcqp_bringup.hostload import LoadMeter, machine_info
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    spec_file = out / "spec.yaml"
    if spec_file.exists() and safe_load(spec_file.read_text()) != spec:
        log(f"sweep: {out} holds another spec's flights; flights of both are kept, only this spec's are reported")
    spec_file.write_text(yaml.safe_dump(spec, sort_keys=False))
    domains = domains or default_domains()
    all_flights = flights(spec)
    ids = {f["id"] for f in all_flights}
    done = read_done(out)
    todo = [f for f in all_flights if f["id"] not in done]
    jobs = jobs or os.cpu_count() or 1
    where = f"Dask scheduler {scheduler}" if scheduler else f"{min(jobs, max(1, len(todo)))} local worker processes"
    log(f"sweep {spec['name']}: {len(all_flights)} flights, {len(all_flights) - len(todo)} already done, "
        f"{len(todo)} to fly on {where}, engine {engine} (ROS domains {domains[0]}..{domains[1]})")
    meter = LoadMeter().start()
    t0 = time.monotonic()
    n_new = [0]
    crashes = [sum(1 for r in done.values() if r["id"] in ids and r.get("crashed"))]

    def on_row(row, logf):
        if row.get("end_state") in ("finished", "crashed"):
            logf.write(json.dumps(row, default=float) + "\n")
            logf.flush()
            os.fsync(logf.fileno())
            done[row["id"]] = row
            crashes[0] += bool(row.get("crashed"))
            write_csv([done[i] for i in (f["id"] for f in all_flights) if i in done], out / "flights.csv")
        n_new[0] += 1
        el = time.monotonic() - t0
        eta = el / n_new[0] * (len(todo) - n_new[0])
        what = (f"CRASH at {row['crash_time_s']:.1f} s" if row.get("crashed") else
                f"e_p {1e3 * row['e_p_m']:.1f} mm" if row.get("e_p_m") is not None else
                f"{row.get('end_state')} {row.get('error', '')}")
        cell = " ".join(f"{k[5:]}={v}" for k, v in row.items() if k.startswith("cell."))
        log(f"[{sum(1 for i in ids if i in done)}/{len(all_flights)}] {row['controller']} {cell} "
            f"sample {row['sample']}: {what} ({row.get('wall_s', 0):.0f} s); {crashes[0]} crashes so far; "
            f"elapsed {_fmt_eta(el)}, ETA {_fmt_eta(eta)}")

    with open(out / "flights.jsonl", "a") as logf:
        if todo and scheduler:
            from distributed import Client, as_completed
            with Client(scheduler) as client:
                futs = [client.submit(fly, f, str(out), domains, engine, key=f"tdcqp-flight-{f['id']}", pure=False)
                        for f in todo]
                for fut in as_completed(futs):
                    on_row(fut.result(), logf)
        elif todo:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor, as_completed as cf_completed
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=min(jobs, len(todo)), mp_context=ctx,
                                     initializer=_worker_init) as pool:
                futs = [pool.submit(fly, f, str(out), domains, engine) for f in todo]
                try:
                    for fut in cf_completed(futs):
                        on_row(fut.result(), logf)
                except KeyboardInterrupt:
                    for fu in futs:
                        fu.cancel()
                    log("sweep: interrupted; finished flights are kept, re-run to resume")
                    raise
    wall = time.monotonic() - t0
    rows = [done[f["id"]] for f in all_flights if f["id"] in done]
    write_csv(rows, out / "flights.csv")
    summary = summarize(spec, rows)
    result = {"spec": spec, "flights": len(all_flights), "finished": len(rows),
              "flown_now": n_new[0], "failed_now": n_new[0] - sum(1 for f in todo if f["id"] in done),
              "wall_s_this_run": round(wall, 1), "load": meter.stop(), "machine": machine_info(),
              "date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
              "flight_wall_s": {"median": _q([r.get("wall_s") for r in rows], 50),
                                "p90": _q([r.get("wall_s") for r in rows], 90)},
              "summary": summary}
    (out / "sweep.json").write_text(json.dumps(result, indent=2, default=float) + "\n")
    (out / "summary.md").write_text(summary_markdown(spec, summary))
    write_csv(summary, out / "summary.csv")
    try:
        figures(spec, rows, out)
    except Exception as e:  # noqa: BLE001  the table is the result; a figure that fails says so
        log(f"sweep: figures failed: {type(e).__name__}: {e}")
    return result


# ------------------------------------------------------------------------------ statistics
def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (95 % by default)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    den = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z / den * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, c - h), min(1.0, c + h)


def _q(xs, q):
    xs = [x for x in xs if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return float(np.percentile(xs, q)) if xs else None


def _plant_key(r: dict) -> tuple:
    """Same plant and seed, any controller (to compare a flight with NMPC alone)."""
    return tuple(sorted((k, v) for k, v in r.items() if k.startswith(("cell.", "draw."))) + [("sample", r["sample"])])


def summarize(spec, rows: list[dict], by=None) -> list[dict]:
    """One entry per (grid cell, controller); with `by` (axis names) over those axes only."""
    by = grid_axes(spec) if by is None else by
    nmpc = {_plant_key(r): r for r in rows if r["controller"] == "none"}
    groups: dict = {}
    for r in rows:
        key = tuple(r.get(f"cell.{a}") for a in by) + (r["controller"],)
        groups.setdefault(key, []).append(r)
    out = []
    order = {c: i for i, c in enumerate(spec["controllers"])}
    def rank(axis, v):   # the spec's order of an axis' values / levels
        ax = spec["axes"].get(axis, {})
        vals = [str(x) for x in (ax.get("values") or list(ax.get("levels") or {}))]
        return vals.index(str(v)) if str(v) in vals else len(vals)

    for key in sorted(groups, key=lambda k: (tuple(rank(a, v) for a, v in zip(by, k[:-1])), order.get(k[-1], 99))):
        g = groups[key]
        n = len(g)
        k = sum(1 for r in g if r.get("crashed"))
        lo, hi = wilson(k, n)
        ok = [r for r in g if not r.get("crashed")]
        rel = []
        for r in ok:
            ref = nmpc.get(_plant_key(r))
            if ref is not None and ref.get("e_p_m") and r.get("e_p_m") is not None:
                rel.append(r["e_p_m"] / ref["e_p_m"])
        rel_yaw = []
        for r in ok:
            ref = nmpc.get(_plant_key(r))
            if ref is not None and ref.get("e_q_yaw_deg") and r.get("e_q_yaw_deg") is not None:
                rel_yaw.append(r["e_q_yaw_deg"] / ref["e_q_yaw_deg"])
        e = {**{a: v for a, v in zip(by, key[:-1])}, "controller": key[-1], "n": n, "crashes": k,
             "crash_rate": k / n, "crash_ci_lo": lo, "crash_ci_hi": hi,
             "violation_rate": sum(1 for r in g if (r.get("input_bound_violations") or 0) > 0) / n,
             "saturated_median": _q([r.get("saturated_fraction") for r in g], 50),
             "e_p_mm_median": _mm(_q([r.get("e_p_m") for r in ok], 50)),
             "e_p_mm_p90": _mm(_q([r.get("e_p_m") for r in ok], 90)),
             "e_q_deg_median": _q([r.get("e_q_deg") for r in ok], 50),
             "e_q_deg_p90": _q([r.get("e_q_deg") for r in ok], 90),
             "yaw_deg_median": _q([r.get("e_q_yaw_deg") for r in ok], 50),
             "e_p_vs_nmpc_median": _q(rel, 50), "yaw_vs_nmpc_median": _q(rel_yaw, 50)}
        out.append(e)
    return out


def _mm(x):
    return None if x is None else 1e3 * x


def _f(x, fmt="{:.1f}"):
    return "–" if x is None else fmt.format(x)


def summary_markdown(spec, summary: list[dict]) -> str:
    axes = grid_axes(spec)
    head = axes + ["controller", "n", "crash rate [95 % CI]", "bound viol.", "sat. (med)",
                   "e_p med / p90 [mm]", "e_q med / p90 [deg]", "yaw med [deg]", "e_p / NMPC", "yaw / NMPC"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in summary:
        lines.append("| " + " | ".join(
            [str(e[a]) for a in axes] +
            [e["controller"], str(e["n"]),
             f"{e['crashes']}/{e['n']} = {100 * e['crash_rate']:.0f} % [{100 * e['crash_ci_lo']:.0f}, "
             f"{100 * e['crash_ci_hi']:.0f}]",
             f"{100 * e['violation_rate']:.0f} %", _f(e["saturated_median"] and 100 * e["saturated_median"], "{:.0f} %"),
             f"{_f(e['e_p_mm_median'])} / {_f(e['e_p_mm_p90'])}",
             f"{_f(e['e_q_deg_median'], '{:.2f}')} / {_f(e['e_q_deg_p90'], '{:.2f}')}",
             _f(e["yaw_deg_median"], "{:.2f}"),
             _f(e["e_p_vs_nmpc_median"], "{:.2f}"), _f(e["yaw_vs_nmpc_median"], "{:.2f}")]) + " |")
    return "\n".join(lines) + "\n"


def figures(spec, rows: list[dict], out: Path) -> list[Path]:
    """crash_map.png (per controller, over the map axes, cells annotated with n) and rms_box.png."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ax_x, ax_y = spec["map"]
    ctrls = [c for c in spec["controllers"] if any(r["controller"] == c for r in rows)]
    labels = {a: [str(v) for v in (spec["axes"][a].get("values") or list(spec["axes"][a]["levels"]))]
              for a in (ax_x, ax_y)}
    summ = summarize(spec, rows, by=[ax_x, ax_y])
    fig, axs = plt.subplots(1, len(ctrls), figsize=(3.6 * len(ctrls) + 1, 3.4), squeeze=False)
    from tdcqp_bringup.report import TITLES
    im = None
    for j, c in enumerate(ctrls):
        a = axs[0, j]
        M = np.full((len(labels[ax_y]), len(labels[ax_x])), np.nan)
        for e in summ:
            if e["controller"] == c:
                ix, iy = labels[ax_x].index(str(e[ax_x])), labels[ax_y].index(str(e[ax_y]))
                M[iy, ix] = e["crash_rate"]
                a.text(ix, iy, f"{100 * e['crash_rate']:.0f} %\nn={e['n']}", ha="center", va="center", fontsize=8,
                       color="white" if e["crash_rate"] > 0.5 else "black")
        im = a.imshow(M, vmin=0, vmax=1, cmap="Reds", origin="lower", aspect="auto")
        a.set_xticks(range(len(labels[ax_x])), labels[ax_x])
        a.set_yticks(range(len(labels[ax_y])), labels[ax_y] if j == 0 else [""] * len(labels[ax_y]))
        a.set_xlabel(ax_x)
        if j == 0:
            a.set_ylabel(ax_y)
        a.set_title(TITLES.get(c, c), fontsize=9)
    fig.colorbar(im, ax=axs[0, :].tolist(), label="crash rate")
    fig.suptitle(f"sweep {spec['name']}: crash rate ({len(rows)} flights)", fontsize=10)
    p1 = out / "crash_map.png"
    fig.savefig(p1, dpi=110, bbox_inches="tight")
    plt.close(fig)
    fig, axs = plt.subplots(1, 2, figsize=(11, 3.6))
    xs = labels[ax_x]
    width = 0.8 / max(1, len(ctrls))
    for k, (key, unit, scale) in enumerate((("e_p_m", "e_p RMS [mm]", 1e3), ("e_q_yaw_deg", "yaw RMS [deg]", 1.0))):
        a = axs[k]
        for j, c in enumerate(ctrls):
            data = [[scale * r[key] for r in rows if r["controller"] == c and str(r.get(f"cell.{ax_x}")) == x
                     and r.get(key) is not None] for x in xs]
            pos = [i + (j - (len(ctrls) - 1) / 2) * width for i in range(len(xs))]
            bp = a.boxplot([d or [np.nan] for d in data], positions=pos, widths=width * 0.9, patch_artist=True,
                           showfliers=True)
            for b in bp["boxes"]:
                b.set_facecolor(f"C{j}")
            a.plot([], [], "s", color=f"C{j}", label=TITLES.get(c, c))
        a.set_xticks(range(len(xs)), xs)
        a.set_xlabel(ax_x)
        a.set_ylabel(unit)
        if any(r.get(key) for r in rows):
            a.set_yscale("log")
        a.grid(alpha=0.3)
    axs[0].legend(fontsize=8)
    fig.suptitle(f"sweep {spec['name']}: RMS over the tracking phase, flights that did not crash", fontsize=10)
    p2 = out / "rms_box.png"
    fig.savefig(p2, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return [p1, p2]


# ------------------------------------------------------------------------------ CLI
def add_parser(sub) -> None:
    p = sub.add_parser("sweep", help="Monte Carlo flights over a spec -> crash map, RMS box plots, summary table")
    p.add_argument("spec", help="sweep spec YAML (e.g. config/sweeps/default.yaml, or 'default')")
    p.add_argument("--out", required=True)
    p.add_argument("--jobs", type=int, default=None, help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", default=None, help="a Dask distributed scheduler address (tcp://HOST:PORT)")
    p.add_argument("--domains", default=None, help="ROS domain ids the workers may use, LO-HI "
                                                   "(default TDCQP_SWEEP_DOMAINS or ROS_DOMAIN_ID..+19)")
    p.add_argument("--engine", default="direct", choices=("direct", "graph"),
                   help="direct: the nodes without DDS (default); graph: the ROS 2 graph in one process")
    p.set_defaults(func=cmd_sweep)


def spec_path(name: str) -> Path:
    p = Path(name)
    if p.exists():
        return p
    from tdcqp_core.config import share_file
    return share_file("tdcqp_bringup", f"config/sweeps/{name}.yaml")


def cmd_sweep(a) -> int:
    try:
        spec = load_spec(spec_path(a.spec))
        domains = tuple(int(x) for x in a.domains.split("-")) if a.domains else None
    except (ValueError, FileNotFoundError, yaml.YAMLError) as e:
        print(f"tdcqp sweep: {e}", file=sys.stderr)
        return 2
    try:
        r = run_sweep(spec, Path(a.out), jobs=a.jobs, scheduler=a.scheduler, domains=domains, engine=a.engine)
    except KeyboardInterrupt:
        return 130
    print((Path(a.out) / "summary.md").read_text())
    print(f"{r['finished']}/{r['flights']} flights done ({r['flown_now']} flown now in {r['wall_s_this_run']:.0f} s "
          f"wall; other processes used {r['load'].get('others_cpu_percent', 0):.0f} % of a core meanwhile); "
          f"table {Path(a.out) / 'summary.md'}, map {Path(a.out) / 'crash_map.png'}, "
          f"flights {Path(a.out) / 'flights.csv'}")
    return 0 if r["finished"] == r["flights"] else 2
