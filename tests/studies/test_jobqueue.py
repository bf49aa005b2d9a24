"""``run --cluster slurm|pbs``: the batch jobs' script from the spec's [cluster], made without a scheduler binary."""

import sys

import pytest

from studies.cli import main
from studies.jobqueue import job_cluster
from studies.spec import ClusterSpec, load_spec

SPEC = """
name = "on_a_cluster"
[scenario]
duration = 0.2
initial_state = { q = [0.0, 0.0, -0.33623458, -0.21667097, -0.18752428, -0.588] }
[cluster]
cores = 2
memory = "4GB"
walltime = "02:30:00"
queue = "short"
account = "proj42"
job_extra = ["--qos=long"]
"""


#: The test's scheduler listens on loopback only (a real one listens where the jobs reach it).
LOOPBACK = {"host": "127.0.0.1", "dashboard_address": "127.0.0.1:0"}


def _script(kind, resources):
    cluster = job_cluster(kind, resources, LOOPBACK)  # starts a scheduler here, submits no job
    try:
        return cluster.job_script()
    finally:
        cluster.close()


def test_the_slurm_job_script_carries_the_spec_cluster_resources(tmp_path):
    (tmp_path / "s.toml").write_text(SPEC)
    resources = load_spec(tmp_path / "s.toml")[0].cluster
    script = _script("slurm", resources)
    for line in ("#SBATCH -p short", "#SBATCH -A proj42", "#SBATCH -t 02:30:00", "#SBATCH --qos=long"):
        assert line in script, script
    assert "#SBATCH --cpus-per-task=2" in script and "#SBATCH --mem=4G" in script
    # two single-threaded workers per job (a run's time limit needs its worker's main thread)
    worker = next(line for line in script.splitlines() if line.startswith(sys.executable))
    assert "--nthreads 1" in worker and "--nworkers 2" in worker and "tcp://127.0.0.1:" in worker


def test_the_pbs_job_script_carries_the_spec_cluster_resources():
    script = _script("pbs", ClusterSpec(cores=1, memory="2GB", walltime="00:30:00", queue="batch", account="p1"))
    for line in ("#PBS -q batch", "#PBS -A p1", "#PBS -l walltime=00:30:00", "#PBS -l select=1:ncpus=1:mem=1908MB"):
        assert line in script, script


@pytest.mark.parametrize(
    "line, field",
    [('memory = "4 gigs"', "cluster.memory"), ('walltime = "2h"', "cluster.walltime"), ("cores = 0", "cluster.cores")],
)
def test_bad_cluster_resources_are_refused_naming_the_field(tmp_path, capsys, line, field):
    (tmp_path / "s.toml").write_text(SPEC.split("[cluster]")[0] + "[cluster]\n" + line + "\n")
    assert main(["validate", str(tmp_path / "s.toml")]) == 2
    assert capsys.readouterr().err.startswith(f"error: {field}: ")


def test_without_dask_jobqueue_the_error_names_the_extra_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask_jobqueue", None)  # import fails as if not installed
    (tmp_path / "s.toml").write_text(SPEC)
    assert main(["run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o"), "--cluster", "slurm"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "error: --cluster slurm: needs dask-jobqueue, which is not installed; pip install 'servoreduce[cluster]'"
    )
    assert not (tmp_path / "o").exists()  # nothing ran


def test_cluster_and_scheduler_are_one_or_the_other(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(SPEC)
    args = ["run", str(tmp_path / "s.toml"), "--cluster", "pbs", "--scheduler", "tcp://127.0.0.1:1"]
    assert main(args) == 2 and "one or the other" in capsys.readouterr().err
