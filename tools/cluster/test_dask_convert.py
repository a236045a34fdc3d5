"""Tests of dask_convert.py on a real LocalCluster, with the real pointao binary
($POINTAO, default target/release/pointao): the result equals a single-machine
conversion, and a worker killed mid-subset is retried to the same result."""

import os
import stat
import subprocess
import sys

import pytest

sys.path.insert(0, os.path.dirname(__file__))
import dask_convert  # noqa: E402

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
POINTAO = os.environ.get("POINTAO", os.path.join(ROOT, "target", "release", "pointao"))
SETTINGS = ["--max-chunk-points", "20000", "--max-leaf-points", "2000"]


def pointao(*args):
    subprocess.run([POINTAO, *args], check=True, stdout=subprocess.DEVNULL)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    d = tmp_path_factory.mktemp("scene")
    las = str(d / "scene.las")
    pointao("synth", "-q", "--points", "300000", "-o", las)
    single = str(d / "single")
    pointao("convert", "-q", las, "-o", single, *SETTINGS)
    exported = str(d / "single.las")
    pointao("export", single, "-o", exported)
    with open(exported, "rb") as f:
        return las, f.read()


def exported(dataset, tmp_path):
    out = str(tmp_path / "merged.las")
    pointao("export", dataset, "-o", out)
    with open(out, "rb") as f:
        return f.read()


def test_arguments_pass_unknown_settings_to_the_plan():
    a = dask_convert.parse_args(["in.las", "-o", "out", "--subsets", "4", "--memory-limit", "1G"])
    assert a.settings == ["--memory-limit", "1G"]
    assert a.local_workers == 2 and a.scheduler is None
    assert a.work == os.path.abspath("out.work") and a.inputs == [os.path.abspath("in.las")]
    cmd = dask_convert.subset_command("pointao", "p.json", 3, "w", threads=2)
    assert cmd[cmd.index("--subset") + 1] == "3" and cmd[cmd.index("--threads") + 1] == "2"
    assert cmd[-2:] == ["-o", os.path.join("w", "part-00003")], "the part last: the fault test's wrapper finds it"
    with pytest.raises(SystemExit):
        dask_convert.parse_args(["in.las", "-o", "out", "--subsets", "0"])


def test_local_cluster_result_equals_single_machine_convert(scene, tmp_path):
    las, single = scene
    out = str(tmp_path / "ds")
    args = [las, "-o", out, "--subsets", "4", "--local-workers", "2", "--pointao", POINTAO, "--threads", "1"]
    assert dask_convert.main(args + SETTINGS) == 0
    assert exported(out, tmp_path) == single
    assert not os.path.exists(out + ".work"), "plan and parts go once merged"


def test_a_worker_killed_mid_subset_is_retried_to_the_same_result(scene, tmp_path):
    las, single = scene
    # The first time subset 2 runs, its pointao is SIGKILLed once its staging holds chunk files, then the worker
    # process running the task is SIGKILLed too: Dask's nanny restarts it and the scheduler reruns the task.
    marker = tmp_path / "killed"
    wrapper = tmp_path / "pointao-killed-once"
    wrapper.write_text(
        f"""#!/bin/bash
if [[ " $* " == *" --subset 2 "* && ! -e {marker} ]]; then
    touch {marker}
    "{POINTAO}" "$@" &
    child=$!
    for i in $(seq 1 4000); do
        ls -d "$(dirname "${{@: -1}}")"/.part-00002.pointao-tmp-*/new/chunks >/dev/null 2>&1 && break
        sleep 0.005
    done
    kill -9 $child
    wait $child  # reaped here: a container without an init would keep it a zombie, which looks alive
    kill -9 $PPID
    exit 1
fi
exec "{POINTAO}" "$@"
"""
    )
    wrapper.chmod(wrapper.stat().st_mode | stat.S_IEXEC)
    out = str(tmp_path / "ds")
    work = str(tmp_path / "work")
    args = [las, "-o", out, "--subsets", "4", "--local-workers", "2", "--pointao", str(wrapper), "--work", work]
    assert dask_convert.main(args + ["--keep-parts", "--threads", "1"] + SETTINGS) == 0
    assert marker.exists(), "subset 2 was killed once"
    leftovers = [n for n in os.listdir(work) if "pointao-tmp" in n]
    assert leftovers == [], f"the retry swept the killed run's staging: {leftovers}"
    assert exported(out, tmp_path) == single


def test_the_slurm_script_runs_each_array_task_then_the_merge(scene, tmp_path):
    # Slurm is not here: the script runs as sbatch would run it, one array index at a time, then as the merge job.
    las, single = scene
    work = tmp_path / "work"
    work.mkdir()
    pointao("plan", "-q", las, "-o", str(work / "plan.json"), "--subsets", "3", *SETTINGS)
    script = os.path.join(os.path.dirname(__file__), "slurm_convert.sbatch")
    env = dict(os.environ, WORK=str(work), POINTAO=POINTAO, SLURM_CPUS_PER_TASK="1")
    for i in range(3):
        subprocess.run(["bash", script], check=True, env=dict(env, SLURM_ARRAY_TASK_ID=str(i)))
    out = str(tmp_path / "ds")
    subprocess.run(["bash", script], check=True, env=dict(env, MERGE="1", OUT=out))
    assert exported(out, tmp_path) == single


def test_the_kubernetes_jobs_are_an_indexed_job_between_plan_and_merge():
    import yaml

    with open(os.path.join(os.path.dirname(__file__), "k8s_convert.yaml")) as f:
        plan, subsets, merge = list(yaml.safe_load_all(f))
    assert [d["metadata"]["labels"]["step"] for d in (plan, subsets, merge)] == ["plan", "subsets", "merge"]
    n = int(plan["spec"]["template"]["spec"]["containers"][0]["command"][-1])
    assert subsets["spec"]["completionMode"] == "Indexed" and subsets["spec"]["completions"] == n
    assert "$JOB_COMPLETION_INDEX" in subsets["spec"]["template"]["spec"]["containers"][0]["args"][0]
    assert f"-lt {n} ]" in merge["spec"]["template"]["spec"]["containers"][0]["args"][0]
