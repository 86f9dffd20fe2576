"""The graph in one process, for tests: build it, add nodes of your own, step it, look inside.

    from tdcqp_bringup.testing import Flight

    with Flight("S1", inner="tdcqp", duration=10.0) as flight:
        flight.add_node(MyChecker(context=flight.context))   # before start(): your own node
        flight.start()                                       # the simulator's clock runs
        flight.step_until(8.0)                               # lockstep, to 8 s of sim time
        status = flight.latest("inner/status")               # the newest message of a topic
        p, q, v, omega = flight.truth()                      # the vehicle's true state now
        flight.step_until(lambda f: f.latest("mpc/horizon") is not None and f.sim_time > 9.0)
        m = flight.finish()                                  # metrics.json's dict, as `tdcqp run`

The graph is the one `tdcqp run --in-process` flies (the same nodes, parameters, monitor and
metrics: runner._run_in_process is this class), in lockstep by default, so a test is
repeatable.  `latest(topic)` works for every topic of the graph (tdcqp_bringup.monitor
.GRAPH_TOPICS): it is kept serialized and made a message on request.  Nodes you add share the
run's executor and context (`flight.context`, `flight.namespace_kwargs`) and see every topic.
"""
from __future__ import annotations

import time
from pathlib import Path

from tdcqp_bringup.runner import POLL_PERIOD
from tdcqp_bringup.scenario import RunConfig


class Flight:
    """One run of the graph in one executor, stepped by the caller (see the module docstring).

    `scenario`, `inner`, `seed`, `duration`, `faults`, `clock`: as `tdcqp run`; or `cfg`, a
    RunConfig.  `out`: where metrics.json and timeseries.npz go at `finish()` (none: a
    temporary directory).  `record`: a bag of every topic in OUT/bag.  `watch`: the topics
    whose newest message `latest` keeps (True: every topic of the graph; False: none)."""

    def __init__(self, scenario: str = "S1", inner: str = "tdcqp", seed: int = 0, duration: float | None = None,
                 faults=(), clock: str = "lockstep", cfg: RunConfig | None = None, out=None, record: bool = False,
                 executor: str | None = None, wall_timeout: float | None = None, stop=None, watch=True,
                 log=lambda line: None):
        self.cfg = cfg or RunConfig(scenario, inner=inner, seed=seed, duration=duration, faults=tuple(faults),
                                    clock=clock)
        if out is None:
            import tempfile
            out = tempfile.mkdtemp(prefix="tdcqp-flight-")
        self.out = Path(out)
        self.record = record
        self.executor_kind = executor
        self.wall_timeout = wall_timeout or max(120.0, 20.0 * self.cfg.sim_duration() + 60.0)
        self._stop = stop
        self.log = log
        self.result = None
        self._next_poll = 0.0   # time.monotonic() of the monitor's next poll
        from tdcqp_bringup.monitor import GRAPH_TOPICS
        self.latest_topics = tuple(GRAPH_TOPICS) if watch is True else tuple(watch or ())
        unknown = [t for t in self.latest_topics if t not in GRAPH_TOPICS]
        if unknown:
            raise KeyError(f"{unknown} are not topics of the graph; allowed: {', '.join(GRAPH_TOPICS)}")
        self.context = None
        self.executor = None
        self.nodes = []
        self._own = []
        self._latest: dict = {}
        self.started = False
        self.interrupted = False
        self.metrics = None

    # --- building ------------------------------------------------------------------
    def __enter__(self) -> "Flight":
        import rclpy
        from rclpy.context import Context
        from tdcqp_core.ros.node_util import make_executor
        from hexa_sim.sim_node import SimNode
        from tdcqp_inner.inner_node import InnerNode
        from tdcqp_nmpc.nmpc_node import NmpcNode
        from tdcqp_bringup.faults import check_faults
        from tdcqp_bringup.runner import RunFailed, _ros_args, _start_monitor, write_run_params

        cfg = self.cfg
        self.out.mkdir(parents=True, exist_ok=True)
        self.bag = self.out / "bag" if self.record else None
        if self.bag is not None and self.bag.exists():
            raise RunFailed(f"{self.bag} exists already; choose another out directory")
        check_faults(cfg.faults, cfg.sim_duration(), True, cfg.inner)
        overrides = write_run_params(cfg, self.out, self.record)
        self.context = Context()
        rclpy.init(args=["tdcqp"] + _ros_args(cfg, overrides), context=self.context)
        self.cpu_start = time.process_time()
        try:
            self.monitor, self.namespace_kwargs = _start_monitor(cfg, self.bag, self.context)
            self.nmpc, self.inner, self.sim = (NmpcNode(**self.namespace_kwargs), InnerNode(**self.namespace_kwargs),
                                               SimNode(**self.namespace_kwargs))
            self.nodes = [self.monitor, self.nmpc, self.inner, self.sim]
            self.executor = make_executor(self.executor_kind, self.context)
            for n in self.nodes:
                self.executor.add_node(n)
        except BaseException:
            self._teardown()
            raise
        return self

    def add_node(self, node) -> None:
        """A node of yours, built with context=flight.context, spun with the graph's; before start()."""
        if self.started:
            raise RuntimeError("add_node before start(): the run's first tick must find every subscriber")
        self._own.append(node)
        self.executor.add_node(node)

    # --- stepping ------------------------------------------------------------------
    @property
    def sim_time(self) -> float:
        """s of sim time: the tick the simulator last stepped to."""
        return self.sim.k * self.sim.dt

    @property
    def ended(self) -> bool:
        """The run ended by itself (finished, crashed, failed) or was stopped."""
        return self.monitor.done or self.sim.exit_code is not None or self.interrupted

    def start(self, timeout: float = 60.0) -> None:
        """Wait until every publisher has matched the monitor, then start the simulator's clock."""
        from tdcqp_bringup.runner import RunFailed, _Starter
        if self.started:
            return
        self._watch()
        self.starter = _Starter(self.monitor, self.log)
        t_end = time.monotonic() + timeout
        while not self.starter.started:
            self._spin()
            if time.monotonic() > t_end:
                raise RunFailed(f"the graph did not start in {timeout:g} s")
        self.started = True

    def step_until(self, until) -> bool:
        """Spin the graph until sim time `until` (s) or until `until(flight)` is true, or the
        run ends; True if the condition holds (False: the run ended first)."""
        if not self.started:
            self.start()
        done = (lambda: self.sim_time >= until - 0.5 * self.sim.dt) if isinstance(until, (int, float)) else \
            (lambda: bool(until(self)))
        t_end = time.monotonic() + self.wall_timeout
        while not done():
            if self.ended or not self.context.ok() or time.monotonic() >= t_end:
                return done()
            self._spin()
        return True

    def run_to_end(self) -> None:
        """Spin until the run ends by itself (its duration, a crash), a stop, or the wall timeout."""
        self.step_until(lambda f: f.ended)

    def _spin(self) -> None:
        try:
            self.executor.spin_once(timeout_sec=POLL_PERIOD)   # one event (the graph's), or POLL_PERIOD idle
            now = time.monotonic()
            if now >= self._next_poll:
                self._next_poll = now + POLL_PERIOD   # the monitor only every POLL_PERIOD s
                self.monitor.poll()
                if not self.started or not self.starter.started:
                    self.starter.poll()
                if self._stop is not None and self._stop.stop:
                    self.interrupted = True
        except KeyboardInterrupt:
            self.interrupted = True

    # --- looking -------------------------------------------------------------------
    def _watch(self) -> None:
        """Keep the newest message of each watched topic (serialized, on a node of this flight)."""
        from tdcqp_bringup.monitor import GRAPH_TOPICS, _qos
        import rclpy
        if not self.latest_topics:
            return
        self._watcher = rclpy.create_node("tdcqp_testing", **self.namespace_kwargs)
        for name in self.latest_topics:
            self._watcher.create_subscription(GRAPH_TOPICS[name][0], name,
                                              (lambda name: lambda raw: self._latest.__setitem__(name, raw))(name),
                                              _qos(), raw=True)
        self.executor.add_node(self._watcher)
        self.nodes.append(self._watcher)

    def latest(self, topic: str):
        """The newest message of `topic` (a name of the graph: "inner/status", "imu", ...) the
        flight has seen, as a message object; None if none yet."""
        from rclpy.serialization import deserialize_message
        from tdcqp_bringup.monitor import GRAPH_TOPICS
        if topic not in GRAPH_TOPICS:
            raise KeyError(f"{topic!r} is not a topic of the graph; allowed: {', '.join(GRAPH_TOPICS)}")
        if topic not in self.latest_topics:
            raise KeyError(f"{topic!r} is not watched by this flight (Flight(watch=...))")
        raw = self._latest.get(topic)
        return None if raw is None else deserialize_message(raw, GRAPH_TOPICS[topic][0])

    def truth(self):
        """The vehicle's true state now (the simulator's): position [m], quaternion [w, x, y, z],
        velocity [m/s] (world), angular velocity [rad/s] (body)."""
        return self.sim.sim.state()

    # --- ending --------------------------------------------------------------------
    def finish(self) -> dict:
        """End the run (if it has not ended), write metrics.json and timeseries.npz to `out`;
        the metrics (run_metrics.make_metrics: the dict `tdcqp run` writes)."""
        from tdcqp_bringup.run_metrics import make_metrics, write_outputs
        if self.metrics is None:
            self.metrics = make_metrics(self.cfg, self.end(), self.bag)
            write_outputs(self.out, self.metrics, self.monitor)
        return self.metrics

    def end(self) -> dict:
        """Stop stepping, let every message of the run reach the monitor, close the bag; the
        run's result (what run_metrics.make_metrics takes)."""
        from tdcqp_bringup.runner import _drain
        if self.result is not None:
            return self.result
        n_diagnostics = self.monitor.data.counts["/diagnostics"] + 1
        self.inner.publish_diagnostics()   # the inner loop's final counts, in the bag too (tdcqp report)

        def published() -> dict:
            out = {"/diagnostics": n_diagnostics}
            for n in (self.nmpc, self.inner, self.sim):
                out.update(n.published)
            return out
        _drain(self.executor, self.context, self.monitor, expected=published)
        self.result = {"monitor": self.monitor, "sim": self.sim.summary(), "interrupted": self.interrupted,
                       "cpu_start": self.cpu_start,
                       "node_summaries": {"inner_node": self.inner.summary(), "nmpc_node": self.nmpc.summary()},
                       "failed_nodes": []}
        self.monitor.close()
        return self.result

    def __exit__(self, exc_type, exc, tb):
        """The graph torn down (the bag closed); metrics.json is written by finish() only."""
        try:
            if exc_type is None and self.started:
                self.end()
        finally:
            self._teardown()
        return False

    def _teardown(self) -> None:
        import rclpy
        if self.nodes:
            self.monitor.close()
        if self.executor is not None:
            self.executor.shutdown()
        for n in self._own + self.nodes:
            n.destroy_node()
        self.nodes, self._own, self.executor = [], [], None
        if self.context is not None and self.context.ok():
            rclpy.shutdown(context=self.context)
