"""The Slurm scripts (``scripts/slurm/``) parse, and with fake ``sbatch`` / ``srun`` / ``scontrol`` / ``torchrun``
on PATH (shell stubs that log their arguments) they issue the expected commands; a 20,000-host allocation does not
kill the training job with SIGPIPE; and, with an ``srun`` that runs its command, three array tasks and the merge
leave the bytes of one unsharded ``pipeline run completion``."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SLURM = REPO / "scripts" / "slurm"
SCRIPTS = sorted(p for p in SLURM.iterdir() if p.suffix in (".sh", ".sbatch"))
SEP = "\x1f"
PY = "/opt/fake/python"

# every stub appends one line to $STUB_LOG: its name, then its arguments, separated by \x1f
_LOG = 'printf "%s" "$(basename "$0")" >>"$STUB_LOG"; printf "\\x1f%s" "$@" >>"$STUB_LOG"; printf "\\n" >>"$STUB_LOG"\n'
STUBS = {
    # sbatch --parsable prints "<id>;<cluster>" (ids 1001, 1002, ...)
    "sbatch": _LOG + 'n=$(( $(cat "$STUB_DIR/ids" 2>/dev/null || echo 1000) + 1 )); echo "$n" >"$STUB_DIR/ids"\n'
                     'for a in "$@"; do [[ $a == --parsable ]] && { echo "$n;testcluster"; exit 0; }; done\n'
                     'echo "Submitted batch job $n"\n',
    # srun: log; with SRUN_EXEC=1 run the command (after the options) once per node of --nodes=K
    "srun": _LOG + '[[ ${SRUN_EXEC:-0} == 1 ]] || exit 0\nnodes=1\nwhile [[ $1 == -* ]]; do\n'
                   '  [[ $1 == --nodes=* ]] && nodes=${1#--nodes=}\n  shift\ndone\n'
                   'for ((i = 0; i < nodes; i++)); do SLURM_NODEID=$i "$@" || exit $?; done\n',
    "scontrol": _LOG + '[[ $1 == show && $2 == hostnames ]] || exit 1\ncat "$HOSTS_FILE"\n',
    "torchrun": 'printf "%s" "node$SLURM_NODEID" >>"$TORCHRUN_LOG"; printf "\\x1f%s" "$@" >>"$TORCHRUN_LOG"; '
                'printf "\\n" >>"$TORCHRUN_LOG"\n',
}


@pytest.fixture
def fake(tmp_path):
    """A PATH with the stubs first and the environment the scripts read; returns (run, calls)."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for name, body in STUBS.items():
        (bin_dir / name).write_text("#!/usr/bin/env bash\n" + body)
        (bin_dir / name).chmod(0o755)
    log, tlog = tmp_path / "stub.log", tmp_path / "torchrun.log"
    env = {"PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}", "HOME": str(tmp_path), "STUB_LOG": str(log),
           "STUB_DIR": str(tmp_path), "TORCHRUN_LOG": str(tlog), "HOSTS_FILE": str(tmp_path / "hosts"),
           "DENSELIDAR_REPO": str(REPO), "PYTHON": PY, "TORCHRUN": "torchrun"}

    def run(script: str, *args: str, **extra: str) -> subprocess.CompletedProcess:
        return subprocess.run(["bash", str(SLURM / script), *args], env={**env, **extra}, capture_output=True,
                              text=True, timeout=60)

    def calls(which: str = "stub") -> list[list[str]]:
        path = log if which == "stub" else tlog
        return [line.split(SEP) for line in path.read_text().splitlines()] if path.is_file() else []

    return run, calls


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_every_script_parses(script):
    res = subprocess.run(["bash", "-n", str(script)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "set -euo pipefail" in script.read_text() or script.name == "common.sh"


def test_no_script_pipes_into_head():
    for script in SCRIPTS:
        code = [line for line in script.read_text().splitlines() if not line.lstrip().startswith("#")]
        assert not [line for line in code if "| head" in line or "|head" in line], script


ARRAY_ENV = {"SLURM_ARRAY_TASK_COUNT": "3", "SLURM_ARRAY_TASK_MIN": "0", "SLURM_ARRAY_TASK_MAX": "2",
             "SLURM_CPUS_PER_TASK": "4"}


@pytest.mark.parametrize("task,first,shard", [("0", "0", "0/3"), ("2", "0", "2/3"), ("6", "5", "1/3")])
def test_an_array_task_runs_its_shard(fake, task, first, shard):
    run, calls = fake
    env = {**ARRAY_ENV, "SLURM_ARRAY_TASK_ID": task, "SLURM_ARRAY_TASK_MIN": first,
           "SLURM_ARRAY_TASK_MAX": str(int(first) + 2)}
    res = run("shard_array.sbatch", "run", "completion", "--split", "val", "--data", "/d", **env)
    assert res.returncode == 0, res.stderr
    assert calls() == [["srun", "--ntasks=1", PY, "-m", "pipeline.cli", "run", "completion", "--split", "val",
                        "--data", "/d", "--workers", "4", "--shard", shard]]


def test_the_users_workers_are_kept(fake):
    run, calls = fake
    res = run("shard_array.sbatch", "run", "detection", "--workers=2", SLURM_ARRAY_TASK_ID="1", **ARRAY_ENV)
    assert res.returncode == 0, res.stderr
    assert calls()[0][5:] == ["run", "detection", "--workers=2", "--shard", "1/3"]


@pytest.mark.parametrize("args,env,message", [
    (["run", "completion"], {"SLURM_ARRAY_TASK_ID": "2", **ARRAY_ENV, "SLURM_ARRAY_TASK_MAX": "4"}, "contiguous"),
    (["run", "completion"], {}, "not an array task"),
    (["run", "completion", "--shard", "0/2"], {"SLURM_ARRAY_TASK_ID": "0", **ARRAY_ENV}, "no --shard"),
    ([], {"SLURM_ARRAY_TASK_ID": "0", **ARRAY_ENV}, "usage"),
])
def test_an_array_task_refuses_what_cannot_shard_right(fake, args, env, message):
    run, calls = fake
    res = run("shard_array.sbatch", *args, **env)
    assert res.returncode == 2 and message in res.stderr
    assert calls() == []  # nothing started


def test_submit_queues_the_array_then_the_merge_after_it(fake):
    run, calls = fake
    res = run("submit.sh", "3", "run", "slam", "--seq", "00")
    assert res.returncode == 0, res.stderr
    assert calls() == [
        ["sbatch", "--parsable", "--array=0-2", str(SLURM / "shard_array.sbatch"), "run", "slam", "--seq", "00"],
        ["sbatch", "--parsable", "--dependency=afterok:1001", str(SLURM / "merge.sbatch"), "run", "slam", "--seq",
         "00"]]
    assert "array job 1001" in res.stdout and "merge job 1002" in res.stdout
    assert run("submit.sh", "0", "run", "slam").returncode == 2


def test_the_merge_runs_the_command_unsharded(fake):
    run, calls = fake
    res = run("merge.sbatch", "run", "indoor", "--protocol", "ma", SLURM_CPUS_PER_TASK="8")
    assert res.returncode == 0, res.stderr
    assert calls() == [["srun", "--ntasks=1", PY, "-m", "pipeline.cli", "run", "indoor", "--protocol", "ma",
                        "--workers", "8"]]
    assert run("merge.sbatch", "run", "indoor", "--shard", "0/2").returncode == 2


def _train_env(tmp_path: Path, hosts: list[str], **more: str) -> dict[str, str]:
    (tmp_path / "hosts").write_text("".join(h + "\n" for h in hosts))
    return {"SLURM_JOB_NODELIST": "gpu[000-999]", "SLURM_NNODES": str(len(hosts)), "SLURM_JOB_ID": "77", **more}


def test_training_starts_one_torchrun_per_node_with_one_rendezvous(fake, tmp_path):
    run, calls = fake
    hosts = ["gpu-a17", "gpu-a18", "gpu-b02"]
    res = run("train.sbatch", "completion", "--config", "c.yaml",
              **_train_env(tmp_path, hosts, SLURM_GPUS_ON_NODE="4", SRUN_EXEC="1"))
    assert res.returncode == 0, res.stderr
    assert calls()[0] == ["scontrol", "show", "hostnames", "gpu[000-999]"]
    assert calls()[1][:4] == ["srun", "--nodes=3", "--ntasks=3", "--ntasks-per-node=1"]
    expected = ["--nnodes", "3", "--nproc_per_node", "4", "--rdzv_id", "77", "--rdzv_backend", "c10d",
                "--rdzv_endpoint", "gpu-a17:29500", "-m", "pipeline.cli", "train", "completion", "--config", "c.yaml"]
    assert calls("torchrun") == [[f"node{i}", *expected] for i in range(3)]


def test_processes_per_node_and_port_can_be_set(fake, tmp_path):
    run, calls = fake
    res = run("train.sbatch", "detection", "--input", "dense",
              **_train_env(tmp_path, ["n1", "n2"], NPROC_PER_NODE="2", MASTER_PORT="31000"))
    assert res.returncode == 0, res.stderr
    srun = calls()[1]
    assert srun[srun.index("--nproc_per_node") + 1] == "2" and srun[srun.index("--rdzv_endpoint") + 1] == "n1:31000"
    assert srun[-4:] == ["train", "detection", "--input", "dense"]


def test_a_node_count_that_disagrees_with_the_host_list_is_refused(fake, tmp_path):
    run, calls = fake
    res = run("train.sbatch", "completion", **{**_train_env(tmp_path, ["n1", "n2"]), "SLURM_NNODES": "3"})
    assert res.returncode == 2 and "3" in res.stderr and "2 hosts" in res.stderr
    assert [c[0] for c in calls()] == ["scontrol"]


def test_twenty_thousand_hosts_do_not_kill_the_job_with_sigpipe(fake, tmp_path):
    run, calls = fake
    hosts = [f"gpu-node-rack{i // 40:03d}-slot{i % 40:02d}.cluster.example.org" for i in range(20000)]
    env = _train_env(tmp_path, hosts)
    # the host list is long enough that a script piping it into `head` would die (exit 141) under pipefail
    naive = subprocess.run(["bash", "-c", 'set -euo pipefail; h=$(scontrol show hostnames x | head -n 1); echo "$h"'],
                           env={**os.environ, "PATH": f"{tmp_path / 'bin'}{os.pathsep}{os.environ['PATH']}",
                                "STUB_LOG": str(tmp_path / "naive.log"), "HOSTS_FILE": str(tmp_path / "hosts")},
                           capture_output=True, text=True, timeout=60)
    assert naive.returncode == 141
    res = run("train.sbatch", "completion", **env)
    assert res.returncode == 0, res.stderr
    srun = calls()[1]
    assert srun[1:3] == ["--nodes=20000", "--ntasks=20000"]
    assert srun[srun.index("--rdzv_endpoint") + 1] == f"{hosts[0]}:29500"
    assert srun[srun.index("--nnodes") + 1] == "20000"


@pytest.mark.slow
def test_array_tasks_and_merge_through_srun_equal_one_unsharded_run(fake, depth_tree, tmp_path, one_torch_thread):
    """The scripts end to end: srun runs the real command (a Python process per task)."""
    from pipeline.completion.model import DCU
    from pipeline.torchutil import save_checkpoint

    m = DCU(width=0.05)  # a zero residual: predicts the pseudo depth
    zero_residual = tmp_path / "zero.pt"
    save_checkpoint(zero_residual, m, {**m.hparams, "rectification": True, "rectify_threshold_m": 1.0})

    run, _ = fake
    drive = depth_tree / "val" / "2011_09_26_drive_0001_sync"
    for sub in ("proj_depth/velodyne_raw/image_02", "proj_depth/groundtruth/image_02", "image_02/data"):
        (drive / sub / "0000000002.png").write_bytes((drive / sub / "0000000000.png").read_bytes())
    sharded, whole = tmp_path / "sharded", tmp_path / "whole"
    args = ["run", "completion", "--data", str(depth_tree), "--weights", str(zero_residual), "--speed-runs", "0"]
    env = {**ARRAY_ENV, "SRUN_EXEC": "1", "PYTHON": sys.executable, "OMP_NUM_THREADS": "1",
           "SLURM_CPUS_PER_TASK": "1", "PYTHONPATH": str(REPO)}
    for task in range(3):
        res = run("shard_array.sbatch", *args, "--out", str(sharded), SLURM_ARRAY_TASK_ID=str(task), **env)
        assert res.returncode == 0, res.stderr[-2000:]
    res = run("merge.sbatch", *args, "--out", str(sharded), **env)
    assert res.returncode == 0, res.stderr[-2000:]
    # the unsharded reference in a process of its own too: figures drawn in this test process would carry the
    # matplotlib style that other tests' imports left (evo's plot module sets its own on import)
    ref = subprocess.run([sys.executable, "-m", "pipeline.cli", *args, "--out", str(whole)], capture_output=True,
                         text=True, timeout=600, env={**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)})
    assert ref.returncode == 0, ref.stderr[-2000:]

    def hashes(root: Path) -> dict[str, str]:
        return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*"))
                if p.is_file() and p.name not in ("run.log", "manifest.json")}

    a, b = hashes(sharded / "completion" / "val"), hashes(whole / "completion" / "val")
    assert len([k for k in a if k.startswith("pred/dense/")]) == 3 and a == b
