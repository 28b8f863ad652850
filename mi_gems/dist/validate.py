"""``mi-gems validate --workers K``: every case's references and points as Dask tasks
(see :mod:`mi_gems.dist`); metrics, ranking and report computed in the client by
:func:`mi_gems.validate.run_case` from the returned images, exactly as serially.

Tasks carry their case, pickled (``cloudpickle``: its closures travel by value); a case
that cannot be pickled is named instead, and the worker builds it (``discover_cases``).
"""
from __future__ import annotations

import os

__all__ = ["reference_task", "point_task", "run_cases"]

_CASES: dict = {}


def _case(case_or_name, quick: bool):
    from ..validate import discover_cases
    if not isinstance(case_or_name, str):
        return case_or_name
    if case_or_name not in _CASES:
        cases, _ = discover_cases([case_or_name])
        _CASES[case_or_name] = cases[0]
    return _CASES[case_or_name]


def reference_task(case, quick: bool, seed_offset: int, variant: str, cache: str | None = None):
    """Task: (image, metadata) of a case's reference (seed offset 0 or 1) through the
    on-disk cache shared by every worker (one render per key)."""
    from .cluster import ensure_runtime
    ensure_runtime(variant)
    from ..refcache import ReferenceCache
    from ..validate import reference_image
    ref, _ = _case(case, quick).select(quick)
    return reference_image(ref, seed_offset=seed_offset, log=lambda *a: None,
                           cache=ReferenceCache(cache) if cache else None)


def point_task(case, quick: bool, index: int, variant: str):
    """Task: (image, timing) of one point of a case (warm-up and timing on the worker)."""
    from .cluster import ensure_runtime
    ensure_runtime(variant)
    from ..validate import _job_image
    c = _case(case, quick)
    _, points = c.select(quick)
    img, timing = _job_image(points[index].job, c.repeats)
    timing["worker_pid"] = os.getpid()
    return img, timing


def _picklable(case) -> bool:
    import cloudpickle
    try:
        cloudpickle.dumps(case)
        return True
    except Exception:
        return False


def run_cases(names=None, quick: bool = False, out="report", log=print, workers: int = 2,
              scheduler: str | None = None, threads: int | None = None, client=None,
              progress: bool = True) -> dict:
    """:func:`mi_gems.validate.run_cases` with the cases' images computed on Dask."""
    import mitsuba as mi
    from .. import validate
    from .cluster import Tracker, connect
    variant = mi.variant()
    cache = os.environ.get("MI_GEMS_CACHE")
    with connect(workers, scheduler, variant=variant, threads=threads, client=client) as c:
        futures: dict = {}
        box = {}

        def compute(cases, quick_):
            tasks = []
            for case in cases:
                ref, points = case.select(quick_)
                handle = case if _picklable(case) else case.name
                offs = [0, 1] if validate.is_noisy(ref) else [0]
                for o in offs:
                    tasks.append((case.name, ("refs", o), c.submit(
                        reference_task, handle, quick_, o, variant, cache, pure=False)))
                for i in range(len(points)):
                    tasks.append((case.name, ("points", i), c.submit(
                        point_task, handle, quick_, i, variant, pure=False)))
            tr = Tracker(len(tasks), "validate", "task", progress)
            for name, slot, fut in tasks:
                futures.setdefault(name, {})[slot] = None
                what = "reference" if slot[0] == "refs" else "point"
                tr.add(fut, (name, slot), f"case {name} {what} {slot[1]}")

            def store(label, value):
                futures[label[0]][label[1]] = value
            tr.finish(store)
            box["failures"] = {lab[0]: msg for lab, msg in tr.failures}
            return fetch

        def fetch(case):
            if case.name in box["failures"]:
                raise RuntimeError(box["failures"][case.name])
            got = futures[case.name]
            refs = [got[s] for s in sorted(k for k in got if k[0] == "refs")]
            pts = [got[s] for s in sorted(k for k in got if k[0] == "points")]
            return {"refs": refs, "points": pts}

        return validate.run_cases(names, quick=quick, out=out, log=log, compute=compute)
