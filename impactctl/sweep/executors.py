"""Where samples run: in this process, in a local process pool, or on a Ray cluster.

Every executor maps sample indices to :class:`~impactctl.sweep.sample.SampleResult` and returns them sorted
by index, so the sweep's result is the same for any executor and worker count (each sample seeds itself).

* ``local`` — ``workers == 1``: in this process; otherwise a :class:`concurrent.futures.ProcessPoolExecutor`
  started with ``spawn`` (no state shared with the parent), each worker holding one PyBullet DIRECT client
  at a time and the cell loaded once.
* ``ray`` — one Ray actor per worker (the job is put in the object store once); a local cluster
  (``ray.init(num_cpus=workers)``, no dashboard) or an existing one (``address``).
"""

from __future__ import annotations

import multiprocessing
import socket
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, Literal

from impactctl.errors import ImpactError
from impactctl.sweep.sample import SampleResult, SweepJob, Worker

__all__ = ["Executor", "ExecutorError", "run_local", "run_ray", "run_samples"]

Executor = Literal["local", "ray"]
#: Called after each finished sample with (done, total).
Progress = Callable[[int, int], None]


class ExecutorError(ImpactError):
    """The requested executor cannot run (Ray missing, cluster unreachable)."""

    exit_code = 2


_worker: Worker | None = None


def _init_worker(job: SweepJob) -> None:
    global _worker
    _worker = Worker(job)


def _run_in_worker(index: int) -> SampleResult:
    if _worker is None:  # pragma: no cover - the pool initializer always runs first
        raise RuntimeError("sweep worker not initialised")
    return _worker.run(index)


def _report(progress: Progress | None, done: int, total: int) -> None:
    if progress is not None:
        progress(done, total)


def run_local(job: SweepJob, indices: Sequence[int], workers: int,
              progress: Progress | None = None) -> list[SampleResult]:
    """Run the samples in this process (``workers == 1``) or in a pool of ``workers`` processes."""
    results: list[SampleResult] = []
    if workers <= 1:
        worker = Worker(job)
        for k, index in enumerate(indices):
            results.append(worker.run(index))
            _report(progress, k + 1, len(indices))
        return results
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_init_worker,
                             initargs=(job,)) as pool:
        futures = [pool.submit(_run_in_worker, index) for index in indices]
        for k, future in enumerate(as_completed(futures)):
            results.append(future.result())
            _report(progress, k + 1, len(indices))
    return sorted(results, key=lambda r: r.index)


def require_ray() -> Any:
    """The ``ray`` module, or an exit-2 error saying how to install it."""
    try:
        import ray
    except ImportError as err:
        raise ExecutorError("the ray executor needs Ray, which is not installed",
                            hint="pip install 'impactctl[ray]' (make test installs it), "
                                 "or use --executor local") from err
    return ray


def check_reachable(address: str, timeout_s: float = 3.0) -> None:
    """Fail fast (exit 2) when nothing listens at the Ray ``address`` (``host:port`` or ``ray://host:port``),
    instead of Ray's own retries (minutes). ``auto`` is left to Ray."""
    if address == "auto":
        return
    hostport = address.split("://", 1)[-1]
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit() or not host:
        raise ExecutorError(f"--address {address!r} is not host:port", hint="e.g. --address 127.0.0.1:6379")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as err:
        raise ExecutorError(f"cannot reach the Ray cluster at {address}: {err.strerror or err}",
                            hint="start one with `ray start --head` and pass its address "
                                 "(e.g. 127.0.0.1:6379), or omit --address for a local cluster") from err


def run_ray(job: SweepJob, indices: Sequence[int], workers: int, address: str | None = None,
            progress: Progress | None = None) -> list[SampleResult]:
    """Run the samples on Ray: ``workers`` actors on a local cluster, or on the cluster at ``address``."""
    ray = require_ray()
    if address is not None:
        check_reachable(address)
    started_here = not ray.is_initialized()
    if started_here:
        try:
            if address is None:
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                         configure_logging=False)
            else:
                ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False)
        except (ConnectionError, RuntimeError, ValueError) as err:
            raise ExecutorError(f"cannot connect to the Ray cluster at {address!r}: {err}",
                                hint="start one with `ray start --head` and pass its address "
                                     "(e.g. 127.0.0.1:6379), or omit --address for a local cluster") from err
    try:
        actor_class = ray.remote(num_cpus=1)(Worker)
        job_ref = ray.put(job)
        actors = [actor_class.remote(job_ref) for _ in range(max(1, workers))]
        pending = {actors[k % len(actors)].run.remote(index): index for k, index in enumerate(indices)}
        results: list[SampleResult] = []
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                pending.pop(ref)
                results.append(ray.get(ref))
                _report(progress, len(results), len(indices))
        return sorted(results, key=lambda r: r.index)
    finally:
        if started_here:
            ray.shutdown()


def run_samples(job: SweepJob, indices: Sequence[int], *, executor: Executor = "local", workers: int = 1,
                address: str | None = None, progress: Progress | None = None) -> list[SampleResult]:
    """Run the samples on ``executor`` with ``workers`` workers; results sorted by sample index."""
    if executor == "ray":
        return run_ray(job, indices, workers, address, progress)
    if address is not None:
        raise ExecutorError("--address applies to --executor ray only", hint="add --executor ray")
    return run_local(job, indices, workers, progress)
