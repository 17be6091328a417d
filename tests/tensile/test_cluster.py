"""Sweeps on a real Dask LocalCluster of two worker processes: the distributed sweep equals
the in-process one (1e-12), a worker killed mid-task is survived with equal results, and
`jaxdem sweep --cluster local:2` works; cluster specs. The first two share one cluster: the
kill test first, on cold workers (tasks long enough to be killed mid-way), the equality
test then on warm ones."""

import csv
import os
import signal
import threading
import time

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from jaxdem import io, sweep  # noqa: E402
from jaxdem.cli.app import apply_config, build_parser, main  # noqa: E402
from jaxdem.cli.common import CLIError  # noqa: E402
from jaxdem.engine.state import BeamParams  # noqa: E402
from jaxdem.sample import triangular_lattice  # noqa: E402
from jaxdem.tensile import cluster  # noqa: E402
from jaxdem.tensile.sweeps import read_sweep  # noqa: E402

LAT = triangular_lattice(24, 20)
RATES = [1e6, 1e7]  # two batches (step limits 10x apart), two members each
BEAMS = [BeamParams(strength=3e9), BeamParams(strength=4e9)]
KW = dict(protocol="heterogeneous", max_strain=2.5e-3, beams=BEAMS)
TIMING = {"wall_time_s"}


@pytest.fixture(scope="module")
def reference():
    return sweep(LAT, RATES, **KW)  # in-process, no Dask, no sweep file


@pytest.fixture(scope="module")
def client():
    with cluster.connect("local:2") as c:
        yield c


def assert_same(ref_table, table, ref_runs=None, runs=None, rtol=1e-12):
    assert len(table) == len(ref_table)
    for a, b in zip(ref_table, table):
        for k, v in a.items():
            if k in TIMING:
                continue
            if isinstance(v, float):
                if np.isnan(v):
                    assert np.isnan(b[k]), k
                else:
                    assert b[k] == pytest.approx(v, rel=rtol, abs=0), k
            else:
                assert b[k] == v, k
    for ra, rb in zip(ref_runs or [], runs or []):
        for k, v in ra.history.items():
            np.testing.assert_allclose(rb.history[k], v, rtol=rtol, atol=0, err_msg=k)
        np.testing.assert_array_equal(np.asarray(rb.state.intact), np.asarray(ra.state.intact))


def test_parse_spec():
    assert cluster.parse_spec("local") == cluster.ClusterSpec("local")
    assert cluster.parse_spec("local:3").workers == 3
    assert cluster.parse_spec("tcp://10.0.0.5:8786").address == "tcp://10.0.0.5:8786"
    assert cluster.parse_spec("slurm").kind == "slurm" and cluster.parse_spec("pbs").kind == "pbs"
    for bad in ("local:0", "lokal", "tcp://host", "slurm:4"):
        with pytest.raises(ValueError):
            cluster.parse_spec(bad)


def test_slurm_options_come_from_the_toml_config(tmp_path):
    pytest.importorskip("dask_jobqueue")
    conf = tmp_path / "sweep.toml"
    conf.write_text('cluster = "slurm"\nrates = "1e6,1e7"\nretries = 3\n\n[slurm]\nqueue = "normal"\n'
                    'account = "dem"\ncores = 1\nprocesses = 1\njob_cpu = 8\nmemory = "16GB"\n'
                    'walltime = "01:00:00"\njobs = 4\n')
    parser, subs = build_parser()
    args = apply_config(parser, subs["sweep"], ["sweep", "--config", str(conf)])
    assert args.cluster == "slurm" and args.rates == "1e6,1e7" and args.retries == 3
    assert args.slurm["jobs"] == 4
    opts = {k: v for k, v in args.slurm.items() if k != "jobs"}
    jq = cluster.jobqueue_cluster("slurm", opts, scale=False)
    try:
        script = jq.job_script()
    finally:
        jq.close()
    assert "#SBATCH -p normal" in script and "#SBATCH -A dem" in script
    assert "#SBATCH --cpus-per-task=8" in script and "#SBATCH -t 01:00:00" in script
    with pytest.raises(CLIError, match="unknown option"):
        conf.write_text('[bogus]\nx = 1\n')
        apply_config(parser, subs["sweep"], ["sweep", "--config", str(conf)])


def test_killed_worker_mid_task_still_completes_equal(reference, client, tmp_path):
    client.wait_for_workers(2, timeout=60)
    before = client.run(os.getpid)
    killed = {}

    def executing(dask_worker):  # runs on each worker (pickled by value)
        return [str(ts.key) for ts in dask_worker.state.executing]

    def killer():  # SIGKILL the process of a worker while it runs a batch task
        t_end = time.monotonic() + 120
        while time.monotonic() < t_end and not killed:
            try:
                busy = client.run(executing)
            except Exception:  # noqa: BLE001
                busy = {}
            for addr, keys in busy.items():
                if any(k.startswith("jaxdem-batch") for k in keys):
                    time.sleep(0.1)
                    os.kill(before[addr], signal.SIGKILL)
                    killed[addr] = keys
                    return
            time.sleep(0.05)

    th = threading.Thread(target=killer, daemon=True)
    th.start()
    r = sweep(LAT, RATES, **KW, out=tmp_path / "k.h5", client=client, retries=1)
    th.join(timeout=5)
    assert killed, "no worker was caught running a batch task"
    (addr,) = killed
    assert before[addr] not in {t["pid"] for t in r.tasks}  # the killed task ran again
    client.wait_for_workers(2, timeout=60)  # the nanny restarted the worker
    assert not r.failed and len(r.table) == 4
    assert_same(reference.table, r.table, reference.runs, r.runs)
    assert read_sweep(tmp_path / "k.h5")["attrs"]["complete"]


def test_distributed_sweep_equals_in_process(reference, client, tmp_path):
    client.wait_for_workers(2, timeout=60)
    assert len(client.scheduler_info()["workers"]) == 2
    # a running scheduler named by its address (tcp://HOST:PORT) is a spec too
    r = sweep(LAT, RATES, **KW, out=tmp_path / "d.h5", client=client.scheduler.address)
    assert len(r.tasks) == 2 and not r.failed
    assert_same(reference.table, r.table, reference.runs, r.runs)
    data = read_sweep(tmp_path / "d.h5")
    assert data["attrs"]["complete"] and len(data["runs"]) == 4
    for run, ref in zip(data["runs"], reference.runs):
        np.testing.assert_allclose(run["history"]["stress"], ref.history["stress"], rtol=1e-12, atol=0)
    assert not (tmp_path / "d.h5.parts").exists()  # parts removed once complete


def test_cli_sweep_cluster_local_2(reference, tmp_path, capsys):
    path = tmp_path / "lat.h5"
    io.write_sample(LAT, path)
    out = tmp_path / "cli.h5"
    rc = main(["sweep", str(path), "--rates", "1e6,1e7", "--protocol", "heterogeneous",
                   "--max-strain", "2.5e-3", "--beam-strength", "4e9", "--cluster", "local:2",
                   "--out", str(out), "--quiet", "--json"])
    assert rc == 0, capsys.readouterr().err
    with open(tmp_path / "cli.csv") as f:
        rows = list(csv.DictReader(f))
    ref = [row for row in reference.table if row["beam_strength"] == 4e9]
    assert len(rows) == 2
    for a, b in zip(ref, rows):
        for k in ("uts", "strain_at_uts", "apparent_modulus", "broken_final"):
            assert float(b[k]) == pytest.approx(a[k], rel=1e-12, abs=0), k
        assert int(b["n_steps"]) == a["n_steps"] and b["stop_reason"] == a["stop_reason"]
