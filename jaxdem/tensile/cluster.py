"""Sweeps on a Dask cluster: the cluster spec, the client, and the executor of the tasks.

A spec names where the tasks run (`jaxdem sweep --cluster SPEC`, `jaxdem.sweep(client=SPEC)`):

* ``local`` / ``local:N``: a `distributed.LocalCluster` of N worker processes on this
  machine (default: one per core), one task at a time per worker, each worker's compiled
  CPU kernel on cores/N threads (`$JAXDEM_NATIVE_THREADS`);
* ``tcp://HOST:PORT``: a running Dask scheduler (`dask scheduler`, `dask worker ...`);
* ``slurm`` / ``pbs``: `dask_jobqueue.SLURMCluster` / `PBSCluster`, with the options of the
  TOML config's ``[slurm]`` / ``[pbs]`` table (queue, account, cores, memory, walltime,
  job_extra_directives, ... as dask-jobqueue names them; the Dask config's ``jobqueue``
  section supplies what the table does not) plus ``jobs`` (batch jobs to start, default 1)
  or ``adapt_maximum_jobs`` (scale with the work up to this many).

The executor (`run_tasks`) submits one Dask task per heterogeneous field (the VH
preliminary run of a sample, beam set and density) and one per batch of members
(`jaxdem.tensile.sweepfile.run_group`, the in-process batch code), the batches depending
on the fields they need, and yields the batches' results as they complete
(`as_completed`). A task that raises is retried `retries` times (Dask's `retries`); a task
whose worker dies is rescheduled on another by the scheduler (up to
``distributed.scheduler.allowed-failures`` deaths, 3 by default; local clusters started
here allow max(3, retries)). Samples travel as tasks of their own (recomputable if the
worker holding one dies).

Dask is the optional extra ``cluster`` (``pip install -e '.[cluster]'``): it is imported
only when a cluster is asked for, and its absence is one line then; without it only the
in-process executor exists.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import os
import re
import uuid

from jaxdem import defaults
from jaxdem.sample.base import fingerprint
from jaxdem.tensile import sweepfile, sweeps


@dataclasses.dataclass(frozen=True)
class ClusterSpec:
    kind: str  # local | tcp | slurm | pbs
    workers: int | None = None  # local: worker processes
    address: str | None = None  # tcp: the scheduler


def parse_spec(spec: str) -> ClusterSpec:
    """local[:N] | tcp://HOST:PORT (or tls://) | slurm | pbs."""
    text = str(spec).strip()
    m = re.fullmatch(r"local(?::(\d+))?", text)
    if m:
        n = int(m.group(1)) if m.group(1) else None
        if n is not None and n < 1:
            raise ValueError(f"--cluster {text}: at least one worker")
        return ClusterSpec("local", workers=n)
    if re.fullmatch(r"(tcp|tls)://[^\s:/]+:\d+", text):
        return ClusterSpec("tcp", address=text)
    if text in ("slurm", "pbs"):
        return ClusterSpec(text)
    raise ValueError(f"--cluster {spec!r}: expected local, local:N, tcp://HOST:PORT, slurm or pbs")


def _dask():
    """The `dask` and `distributed` packages, or one line saying how to install them."""
    try:
        import dask
        import distributed
    except ImportError:
        raise ValueError("the cluster executor needs Dask: pip install 'jaxdem[cluster]' "
                         "(dask[distributed], dask-jobqueue)") from None
    return dask, distributed


def local_cluster(workers: int | None = None, *, retries: int = defaults.SWEEP_RETRIES, **kwargs):
    """A LocalCluster of worker processes for sweeps (see the module docstring); kwargs
    go to `distributed.LocalCluster` (the config's ``[local]`` table)."""
    dask, distributed = _dask()
    n = workers or os.cpu_count() or 1
    threads = max(1, (os.cpu_count() or 1) // n)
    env = {"JAXDEM_NATIVE_THREADS": os.environ.get("JAXDEM_NATIVE_THREADS", str(threads))}
    kw = dict(n_workers=n, threads_per_worker=1, processes=True, env=env,
              dashboard_address=":0")  # any free port: no clash with another cluster here
    kw.update(kwargs)
    failures = max(defaults.ALLOWED_FAILURES, int(retries))
    with dask.config.set({"distributed.scheduler.allowed-failures": failures}):
        return distributed.LocalCluster(**kw)


def jobqueue_cluster(kind: str, options: dict | None = None, *, scale: bool = True):
    """A dask-jobqueue cluster (SLURM or PBS) scaled as the options say (scale=False: not
    yet; `.job_script()` shows what each job will run)."""
    _dask()
    try:
        import dask_jobqueue
    except ImportError:
        raise ValueError("--cluster slurm|pbs needs dask-jobqueue: pip install 'jaxdem[cluster]'") from None
    opts = dict(options or {})
    jobs = int(opts.pop("jobs", 1))
    adapt = opts.pop("adapt_maximum_jobs", None)
    cls = dask_jobqueue.SLURMCluster if kind == "slurm" else dask_jobqueue.PBSCluster
    try:
        cluster = cls(**opts)
    except (TypeError, ValueError) as e:
        raise ValueError(f"--cluster {kind}: {e} (options come from the TOML config's "
                         f"[{kind}] table and Dask's jobqueue config)") from None
    if not scale:
        return cluster
    if adapt:
        cluster.adapt(minimum_jobs=0, maximum_jobs=int(adapt))
    else:
        cluster.scale(jobs=jobs)
    return cluster


@contextlib.contextmanager
def connect(spec, options: dict | None = None, *, retries: int = defaults.SWEEP_RETRIES):
    """A `distributed.Client` for `spec` (a string, a ClusterSpec, a Client or a cluster
    object); options: the cluster's (`local_cluster`, `jobqueue_cluster`). What was
    started here is closed on exit."""
    _, distributed = _dask()
    if isinstance(spec, distributed.Client):
        yield spec
        return
    if not isinstance(spec, (str, ClusterSpec)):  # a cluster object (LocalCluster, SLURMCluster)
        with distributed.Client(spec) as client:
            yield client
        return
    s = parse_spec(spec) if isinstance(spec, str) else spec
    if s.kind == "tcp":
        with distributed.Client(s.address) as client:
            yield client
        return
    if s.kind == "local":
        cluster = local_cluster(s.workers, retries=retries, **(options or {}))
    else:
        cluster = jobqueue_cluster(s.kind, options)
    try:
        with distributed.Client(cluster) as client:
            yield client
    finally:
        cluster.close()


def run_tasks(client, tasks: list[dict], samples: dict, *, retries: int = defaults.SWEEP_RETRIES):
    """Submit the batches (and the fields they need) to `client`; yield (task, result) as
    they complete, result an exception where the task failed beyond its retries."""
    _, distributed = _dask()
    token = uuid.uuid4().hex[:8]
    needed = sorted({m["sample"] for t in tasks for m in t["members"]})
    sample_f = {si: client.submit(_identity, samples[si], pure=False, retries=retries,
                                  key=f"jaxdem-sample-{si}-{fingerprint(samples[si])[:10]}-{token}")
                for si in needed}
    field_f: dict = {}
    futures = {}
    try:
        for t in tasks:
            fields = []
            for p in sweepfile.field_params(t):
                si, beam = p[0], p[1]
                key = repr((si, beam["young"], beam["poisson"], beam["radius_ratio"]) + p[2:])
                if key not in field_f:
                    field_f[key] = client.submit(sweepfile.compute_field, sample_f[si], *p[1:],
                                                 pure=False, retries=retries,
                                                 key=f"jaxdem-field-{len(field_f)}-{token}")
                fields.append([list(p), field_f[key]])
            mine = {si: sample_f[si] for si in {m["sample"] for m in t["members"]}}
            fut = client.submit(sweepfile.run_group, t, mine, fields, pure=False,
                                retries=retries, key=f"jaxdem-batch-{t['group']}-{token}")
            futures[fut] = t
        for fut in distributed.as_completed(list(futures)):
            t = futures.pop(fut)
            try:
                res = fut.result()
            except Exception as e:  # noqa: BLE001  (KilledWorker, a bug: members stay unfinished)
                res = e
            fut.release()
            yield t, res
    finally:
        for fut in list(futures):
            fut.cancel()
        for fut in list(field_f.values()) + list(sample_f.values()):
            fut.release()


def _identity(x):
    return x


def sweep(client, samples=None, rates=sweeps.DEFAULT_RATES, protocol: str = "heterogeneous", *,
          retries: int = defaults.SWEEP_RETRIES, **kwargs) -> sweepfile.FileSweepResult:
    """`jaxdem.sweep(..., client=client)`: the sweep (`sweepfile.run_sweep`, its kwargs)
    with its batches run as tasks on `client` (a Client, a cluster object or a spec:
    `connect`; a cluster started here is closed after the sweep)."""
    with connect(client, retries=retries) as c:
        executor = functools.partial(run_tasks, c, retries=retries)
        return sweepfile.run_sweep(samples, rates, protocol, executor=executor, **kwargs)
