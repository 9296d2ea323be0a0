"""Seeds as Ray tasks: the runner's optional cluster backend (``--cluster ray``; ``pip install .[cluster]``).

Each (configuration, seed) is one task that calls the same ``run_seed`` as the local process pool, so a
seed's result does not depend on where it ran: the runner keys results by seed and writes them exactly as
it does for local seeds (``--resume`` therefore works across backends). A worker that dies mid-seed (killed,
out of memory, a lost node) has its task re-run by Ray from the start, up to ``TASK_RETRIES`` times; the
seed is kept once, when its one result arrives. An exception raised by the seed itself is not retried: it
would fail the same way again.
"""
from __future__ import annotations

import logging
import os
import time
from typing import Callable, Optional

from .runner import run_seed

TASK_RETRIES = 3


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ValueError("--cluster ray needs Ray: pip install '.[cluster]' "
                         "(or pip install -r requirements-cluster.txt)") from None
    return ray


class RayCluster:
    """A Ray session for the runner; ``with RayCluster(...) as cluster: run_experiment(..., cluster=cluster)``.

    ``address`` None starts a private local Ray with ``cpus`` CPUs (default: all of this machine's) and shuts
    it down on exit; an address (``HOST:PORT`` of ``ray start --head``, or ``auto``) joins that cluster and
    only disconnects from it. ``seed_fn`` is what a task runs (``run_seed``; tests substitute a wrapper).
    """

    def __init__(self, address: Optional[str] = None, cpus: Optional[int] = None,
                 seed_fn: Callable[[dict, int], dict] = run_seed):
        if address is not None and cpus is not None:
            raise ValueError("--ray-cpus sizes a local Ray; a cluster at --ray-address has its own CPUs")
        self.address, self.cpus, self.seed_fn = address, cpus, seed_fn
        self.ray, self.owned = None, False

    def __enter__(self) -> "RayCluster":
        ray = _import_ray()
        self.ray, self.owned = ray, not ray.is_initialized()
        if not self.owned:  # inside a program (or test) that already runs Ray: use its session, leave it up
            return self
        options = dict(log_to_driver=False, logging_level=logging.ERROR)
        if self.address is None:
            # "local" always starts a new instance: never silently join a cluster another user started here.
            # A private Ray: bound to the loopback (no port open to the network), no dashboard to serve.
            ray.init(address="local", num_cpus=self.cpus or os.cpu_count() or 1, _node_ip_address="127.0.0.1",
                     include_dashboard=False, **options)
        else:
            ray.init(address=self.address, **options)
        return self

    def __exit__(self, *exc) -> None:
        if self.owned:
            self.ray.shutdown()
        self.ray = None

    def describe(self) -> str:
        cpus = int(self.ray.cluster_resources().get("CPU", 0))
        return f"Ray ({'local' if self.address is None else self.address}, {cpus} CPU(s))"

    def run_seeds(self, config: dict, seeds: list[int], keep: Callable[[dict], None]) -> None:
        """One task per seed; ``keep`` each result as it arrives, with a line per finished seed."""
        ray = self.ray
        # A seed that runs its MLE solver in a process pool needs that many CPUs to itself.
        cpus = max(1, int(config.get("dpo", {}).get("solver_workers", 1)))
        task = ray.remote(num_cpus=cpus, max_retries=TASK_RETRIES, retry_exceptions=False)(self.seed_fn)
        start = time.perf_counter()
        pending = {task.remote(config, s): s for s in seeds}
        finished = 0
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            seed = pending.pop(ready[0])
            result = ray.get(ready[0])
            keep(result)
            finished += 1
            print(f"seed {seed:>2} done ({finished}/{len(seeds)}, {time.perf_counter() - start:7.1f} s): "
                  f"final return {result['curves']['return'][-1]:9.3f}", flush=True)
