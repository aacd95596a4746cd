"""The Ray backend of ``uvs sweep`` (``pip install "uvs[ray]"``).

One Ray task per batch of runs; the driver draws and checks every draw (as the local backend
does) and writes each finished batch, so the Parquet parts hold every batch that finished. A task
whose worker dies is retried by Ray (``max_retries``); a batch that still fails becomes rows with
status ``"error"``. The cluster: ``ray_address`` / ``RAY_ADDRESS`` if given (every node needs
uvs installed), else a local cluster bound to 127.0.0.1 that is shut down at the end.
"""

from __future__ import annotations

import os

from uvs.sweep.run import _execute, _Runner

#: Ray retries of a batch whose worker process died.
MAX_RETRIES = 3


def _task(jobs, duration, plant, fault):
    # Fault injection for the tests: the first attempt's worker dies (as if killed), the retry
    # runs normally.
    if fault is not None and not os.path.exists(fault):
        with open(fault, "w") as f:
            f.write("crashed once\n")
        os._exit(1)
    return _execute(jobs, duration, plant, 1)


def _ray():
    try:
        import ray
    except ImportError as exc:
        raise ValueError('backend: the Ray backend needs Ray: pip install "uvs[ray]"') from exc
    return ray


def start_local(num_cpus: int | None = None) -> None:
    """A local Ray cluster bound to 127.0.0.1 only, without the dashboard.

    Ray replaces a loopback ``_node_ip_address`` by the machine's routable address on Linux
    (so that other nodes could join) unless clusters are disabled: this disables them for this
    process and the Ray processes it starts, so every Ray server listens on 127.0.0.1."""
    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    ray = _ray()
    from ray._private import ray_constants

    ray_constants.ENABLE_RAY_CLUSTER = False
    ray.init(
        address="local",
        num_cpus=num_cpus,
        include_dashboard=False,
        _node_ip_address="127.0.0.1",
        log_to_driver=False,
        configure_logging=False,
    )


class RayRunner(_Runner):
    def __init__(self, env, plant: str, address: str | None, fault: str | None):
        super().__init__(env)
        ray = _ray()
        self.ray = ray
        self.plant = plant
        self.fault = fault
        self.started = False
        if not ray.is_initialized():
            addr = address or os.environ.get("RAY_ADDRESS")
            if addr:
                ray.init(address=addr, log_to_driver=False)
            else:
                start_local()
                self.started = True
        self.remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)(_task)
        self.slots = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
        self.inflight: dict = {}

    def run(self, pending, gen):
        ray = self.ray
        inflight = self.inflight

        def submit(batch):
            jobs = [(j, None) for j, _ in self.jobs(batch)]
            ref = self.remote.remote(jobs, self.env.duration_s, self.plant, self.fault)
            inflight[ref] = batch

        for b in pending:
            submit(b)
        exhausted = False
        while inflight or not exhausted:
            while not exhausted and len(inflight) < self.slots:
                b = next(gen, None)
                if b is None:
                    exhausted = True
                    break
                submit(b)
            if not inflight:
                break
            done, _ = ray.wait(list(inflight), num_returns=1, timeout=0.5)
            for ref in done:
                batch = inflight.pop(ref)
                try:
                    res = ray.get(ref)
                except Exception as exc:  # retries exhausted: the runs are errors, not a crash
                    res = [f"ray task failed: {type(exc).__name__}: {exc}"] * len(batch)
                yield self.rows(batch, res)

    def close(self):
        for ref in list(self.inflight):
            try:
                self.ray.cancel(ref, force=True)
            except Exception:  # noqa: BLE001 - best effort on shutdown
                pass
        self.inflight.clear()
        if self.started:
            self.ray.shutdown()
