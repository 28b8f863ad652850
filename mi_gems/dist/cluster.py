"""The Dask side of :mod:`mi_gems.dist`: clients, the worker set-up, progress and failures."""
from __future__ import annotations

import contextlib
import os
import sys

from ..errors import UserError, one_line

try:                                   # this module is imported only when Dask is asked for
    from distributed import WorkerPlugin as _WorkerPlugin
except ImportError:                    # pragma: no cover  (connect() says what to install)
    _WorkerPlugin = object

__all__ = ["connect", "MiGemsSetup", "ensure_runtime", "Tracker", "host_cores"]


def _dask():
    try:
        import distributed
    except ImportError:
        raise UserError("--workers/--scheduler need Dask: pip install -e '.[dask]' "
                        "(dask[distributed])") from None
    return distributed


def host_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:          # pragma: no cover  (macOS, Windows)
        return os.cpu_count() or 1


def ensure_runtime(variant: str) -> None:
    """In a task: mi_gems imported and ``variant`` active in this thread."""
    import mitsuba as mi
    import mi_gems
    if mi.variant() != variant:
        mi_gems.set_variant(variant)


class MiGemsSetup(_WorkerPlugin):
    """Worker plugin: at a worker's start, ``import mi_gems`` (libLLVM discovery, plugin
    registration), the variant, and Dr.Jit's thread count (``threads``, else the host's
    cores divided by ``per_host[host]`` workers, else by 1)."""

    name = "mi-gems-setup"

    def __init__(self, variant: str, threads: int | None = None, per_host: dict | None = None,
                 cache: str | None = None):
        self.variant, self.threads = variant, threads
        self.per_host = dict(per_host or {})
        self.cache = cache

    def setup(self, worker=None):
        if self.cache:
            os.environ["MI_GEMS_CACHE"] = self.cache
        import drjit as dr
        ensure_runtime(self.variant)
        host = getattr(worker, "address", "") or ""
        host = host.split("://")[-1].rsplit(":", 1)[0]
        n = self.threads or max(1, host_cores() // max(1, int(self.per_host.get(host, 1))))
        dr.set_thread_count(int(n))

    def teardown(self, worker=None):
        pass


@contextlib.contextmanager
def connect(workers: int = 2, scheduler: str | None = None, variant: str | None = None,
            threads: int | None = None, client=None):
    """A Dask client whose workers are set up for mi_gems: ``client`` itself when given
    (tests), a client of the cluster at ``scheduler``, or of an embedded ``LocalCluster``
    of ``workers`` spawned processes (closed on exit)."""
    import mitsuba as mi
    distributed = _dask()
    import dask
    variant = variant or mi.variant()
    cache = os.environ.get("MI_GEMS_CACHE")
    if client is not None:
        _setup(client, variant, threads, cache, local=None)
        yield client
        return
    with dask.config.set({"distributed.worker.multiprocessing-method": "spawn",
                          "distributed.worker.daemon": False}):
        if scheduler:
            try:
                c = distributed.Client(scheduler, timeout="30s")
            except OSError as e:
                raise UserError(f"--scheduler {scheduler}: cannot connect ({one_line(e)})") from None
            with c:
                _setup(c, variant, threads, cache, local=None)
                yield c
            return
        cluster = distributed.LocalCluster(n_workers=int(workers), threads_per_worker=1,
                                           processes=True, dashboard_address=None,
                                           silence_logs=40)
        with cluster, distributed.Client(cluster) as c:
            _setup(c, variant, threads, cache, local=int(workers))
            yield c


def _setup(client, variant, threads, cache, local):
    per_host: dict = {}
    for addr in client.scheduler_info().get("workers", {}):
        h = addr.split("://")[-1].rsplit(":", 1)[0]
        per_host[h] = per_host.get(h, 0) + 1
    client.register_plugin(MiGemsSetup(variant, threads, per_host, cache), name=MiGemsSetup.name)


class Tracker:
    """One progress bar over tasks; a failed task prints one line (``what``: its label)."""

    def __init__(self, total: int, desc: str, unit: str, progress: bool = True):
        distributed = _dask()
        self._ac = distributed.as_completed()
        self.labels: dict = {}
        self.failures: list[tuple] = []
        self.desc = desc
        self.bar = None
        if progress:
            from tqdm import tqdm
            self.bar = tqdm(total=total, unit=unit, desc=desc)

    def add(self, future, label, text: str | None = None):
        """Track ``future``; ``label`` is handed back with its result, ``text`` (default
        ``str(label)``) names it in a failure line."""
        self.labels[future.key] = (label, text or str(label))
        self._ac.add(future)

    def _one(self, fut, on_result):
        label, text = self.labels[fut.key]
        if fut.status == "finished":
            on_result(label, fut.result())
        else:
            exc = fut.exception()
            msg = f"{self.desc}: {text} failed: {type(exc).__name__}: {one_line(exc)}"
            self.failures.append((label, msg))
            (self.bar.write if self.bar is not None else print)(msg, file=sys.stderr)
        if self.bar is not None:
            self.bar.update(1)
        fut.release()

    def poll(self, on_result):
        """Handle the tasks finished so far (does not wait)."""
        for fut in self._ac.next_batch(block=False):
            self._one(fut, on_result)

    def finish(self, on_result):
        """Wait for every task."""
        try:
            for fut in self._ac:
                self._one(fut, on_result)
        finally:
            if self.bar is not None:
                self.bar.close()
