"""Animation frames and validation sweeps on Dask (``dask.distributed``).

``mi-gems animate ... --workers K`` and ``mi-gems validate ... --workers K`` spread their
work over Dask workers: with ``K = 1`` (the default) nothing here runs and Dask is never
imported; with ``K > 1`` an embedded ``LocalCluster`` of K spawned worker processes is
started for the command; ``--scheduler tcp://HOST:8786`` connects to a running cluster
instead.  Dask is an optional extra: ``pip install -e '.[dask]'`` (``make test`` installs
it).  ``import mi_gems`` does not import Dask; only :mod:`mi_gems.dist.cluster`,
:mod:`mi_gems.dist.animate` and :mod:`mi_gems.dist.validate` do.

What runs where
---------------
* **Workers** are spawned processes (never forked: a fork after an LLVM render hangs),
  one Dask thread each.  At start (:class:`~mi_gems.dist.cluster.MiGemsSetup`, a worker
  plugin) each runs ``import mi_gems`` (libLLVM discovery, plugin registration), sets
  the variant of the command (``--variant`` or the client's) and Dr.Jit's thread count
  to ``--threads`` or the host's cores divided by the workers on that host; every task
  sets the variant again where its thread has none (Python plugins fail in threads with
  no variant).
* **animate** (:mod:`mi_gems.dist.animate`): the simulations are stepped in the client,
  sequentially (they are cheap and their state is sequential).  After each frame's
  ``Sequence.apply()`` every scene parameter the tracks changed so far (curve control
  points, mesh vertices, transforms, times) is written atomically to
  ``OUT/geometry/frame_NNNN.npz``; the frame is then submitted at once, so rendering
  overlaps the rest of the stepping.  A worker loads the scene once (with the same
  overrides as the serial run), sets the frame's parameters and renders it with the
  frame's seed: the frames are bit for bit those of the serial run.
* **validate** (:mod:`mi_gems.dist.validate`): every case's reference (and its second,
  independent reference when it is noisy) and every point are tasks.  References go
  through the on-disk cache (:class:`mi_gems.refcache.ReferenceCache`: atomic entries,
  one computation per key under a lock file): two workers asking for one key render it
  once.  Points are timed on the worker that renders them (with other workers busy on
  the same host the times are those of a shared machine).  The metrics, ranking and
  report are computed in the client from the returned images, exactly as serially.
* **Progress and failures**: one bar over all frames or tasks; a failing task prints one
  line naming its frame (or case and point) and its error, the others go on, and the
  command ends with status 1 naming the failed frames.  A worker that dies (killed, out
  of memory) has its tasks run elsewhere (Dask reschedules them; after
  ``distributed.scheduler.allowed-failures`` deaths a task is reported as failed).  A
  re-run renders only the frames that are missing.

Files
-----
Workers read and write the output folder (and the reference cache, ``$MI_GEMS_CACHE``)
themselves: on a cluster, ``--out`` and the cache must be on a file system every worker
sees (the cluster's shared home or scratch), and mi_gems must be installed on every
worker (the same version: tasks name functions of the package).

Clusters: SLURM, PBS, ...
-------------------------
``dask-jobqueue`` starts the workers as batch jobs; run the scheduler in the job script or
on a login node and pass its address::

    from dask_jobqueue import SLURMCluster        # or PBSCluster, SGECluster, LSFCluster
    cluster = SLURMCluster(cores=16, processes=1, memory="32GB", walltime="02:00:00",
                           job_extra_directives=["--exclusive"],
                           job_script_prologue=["source /path/to/mi_gems/.venv/bin/activate"])
    cluster.scale(jobs=16)                       # 16 workers, one per node
    print(cluster.scheduler_address)             # tcp://10.0.0.5:8786

    mi-gems animate nalu_swim.xml --frames 1000 --out /scratch/nalu --scheduler tcp://10.0.0.5:8786

(``processes=1``: one Dask worker per node, which then uses all the node's cores through
Dr.Jit's own threads; ``--threads`` overrides it.)  The same works with
``dask-scheduler`` / ``dask-worker`` started by hand or by ``dask-mpi``.

GPUs (untested: no GPU was available where this was written)
------------------------------------------------------------
The code names no variant: workers use ``--variant`` (or the client's variant), so
``--variant cuda_ad_rgb`` renders on GPUs.  Run one worker per GPU: with ``dask-cuda``::

    from dask_cuda import LocalCUDACluster        # one worker per visible GPU, each with
    cluster = LocalCUDACluster()                  # its own CUDA_VISIBLE_DEVICES
    mi-gems animate SCENE --frames N --out OUT --variant cuda_ad_rgb --scheduler <cluster.scheduler_address>

or by hand, one ``dask-worker tcp://HOST:8786 --nworkers 1 --nthreads 1`` per GPU with
``CUDA_VISIBLE_DEVICES=i`` set for each.  Each worker then sees one device (Dr.Jit uses
device 0 of what it sees); its CPU thread count matters little.
"""
from __future__ import annotations

__all__ = ["add_options", "wanted"]


def add_options(parser) -> None:
    """``--workers K`` and ``--scheduler ADDRESS`` (animate, validate)."""
    parser.add_argument("--workers", type=int, default=1, metavar="K",
                        help="render on K Dask workers (K > 1: an embedded LocalCluster of "
                             "spawned processes; needs the 'dask' extra); default 1: no Dask")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="use a running Dask cluster (tcp://HOST:PORT, e.g. from "
                             "dask-jobqueue) instead of a local one")


def wanted(args) -> bool:
    """Whether the command's options ask for Dask (``--workers K > 1`` or ``--scheduler``)."""
    from ..errors import UserError
    k = getattr(args, "workers", 1) or 1
    if k < 1:
        raise UserError(f"--workers {k} must be >= 1")
    return k > 1 or bool(getattr(args, "scheduler", None))
