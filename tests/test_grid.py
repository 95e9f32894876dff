"""`cli.py grid`: every family x model in one command; shared-nothing jobs, resources, retries and resume."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import run_cli
from core import artefacts
from core.errors import BadInput
from learning import grid
from learning.grid import GridSettings, LocalJobs, job_resources, parse_resources, run_grid
from learning.run import RUN_FILES

SMALL = GridSettings(pairs=40, holdout=10, queries=20, seed=3)
FIGURES = ("nodes", "edges", "h_c", "c_c", "s_c", "c_e", "pct_all", "pct_any")


def _figures(out: Path, family: str, model: str) -> dict:
    doc = json.loads((out / "runs" / family / f"{model}.json").read_text())["figures"]
    return {k: doc[k] for k in FIGURES}


def _paths_in(value) -> list[str]:
    """Every str or Path inside a job's arguments that names something on this disk."""
    if isinstance(value, (str, Path)):
        return [str(value)] if len(str(value)) < 4096 and os.path.exists(value) else []
    if isinstance(value, (tuple, list)):
        return [p for v in value for p in _paths_in(v)]
    if isinstance(value, dict):
        return [p for v in value.values() for p in _paths_in(v)]
    return []


def test_grid_in_local_processes_is_shared_nothing_and_resumes(tmp_path, monkeypatch):
    submitted = []
    original = LocalJobs.submit

    def recording_submit(self, fn, args, options):
        submitted.append((fn.__name__, args))
        return original(self, fn, args, options)

    monkeypatch.setattr(LocalJobs, "submit", recording_submit)
    monkeypatch.chdir(tmp_path)            # a job given a relative path would find it: none is given any
    out = tmp_path / "grid"
    result = run_grid(out, ["bs_f", "bs_f_aug1"], ["raw", "pca"], SMALL, workers=2, progress=False)
    assert result["jobs_run"] == 4 and result["jobs_reused"] == 0
    assert [name for name, _ in submitted].count("collect_job") == 1        # one dataset for bs_f and its _aug1
    assert all(not _paths_in(args) for _, args in submitted), "a job was handed a path on the driver's disk"
    for family in ("bs_f", "bs_f_aug1"):
        for model in ("raw", "pca"):
            artefacts.check_manifest(out / "runs" / family / model, "run", RUN_FILES)   # came back whole
            assert (out / "runs" / family / f"{model}_tsne.png").stat().st_size > 0
        assert (out / "tables" / f"{family}.md").read_text().startswith("| model |")
    summary = (out / "summary.md").read_text().splitlines()
    assert summary[0] == "| family | raw | pca |" and summary[2].startswith("| bs_f |") and len(summary) == 4
    assert (out / "summary.png").stat().st_size > 0 and (out / "summary.csv").exists()
    artefacts.check_manifest(out, "grid", ("summary.md", "summary.png"))
    assert (out / "data" / "bs_f" / "train").is_dir()        # the driver keeps the dataset it was sent

    # Interrupted after three jobs (one record gone): the rerun trains only the missing one, and reuses the data.
    (out / "runs" / "bs_f_aug1" / "pca.json").unlink()
    submitted.clear()
    again = run_grid(out, ["bs_f", "bs_f_aug1"], ["raw", "pca"], SMALL, workers=2, progress=False)
    assert again["jobs_run"] == 1 and again["jobs_reused"] == 3
    assert [name for name, _ in submitted] == ["train_job"] and submitted[0][1][:2] == ("bs_f_aug1", "pca")
    assert _figures(out, "bs_f_aug1", "pca") == _figures(out, "bs_f", "pca")    # PCA never sees augmented tuples

    # A run whose files changed does not count as finished.
    (out / "runs" / "bs_f" / "raw" / "nodes.json").write_text("[]")
    assert grid.finished(out, "bs_f", "raw", SMALL) is None
    # Other settings are other runs.
    assert grid.finished(out, "bs_f", "pca", GridSettings(pairs=41, holdout=10, queries=20, seed=3)) is None
    assert grid.finished(out, "bs_f", "pca", SMALL) is not None


def _dies_once(marker: str) -> str:
    if not os.path.exists(marker):
        Path(marker).write_text("died")
        os._exit(1)                    # the process dies, as on a lost node or the OOM killer
    return "second try"


def test_a_local_job_that_dies_is_retried(tmp_path):
    jobs = LocalJobs(1)
    try:
        handle = jobs.submit(_dies_once, (str(tmp_path / "marker"),), {})
        assert jobs.get(jobs.wait([handle])) == "second try"
    finally:
        jobs.close()


def _dies_once_on_ray(marker: str) -> dict:
    return {"result": _dies_once(marker), **grid.where_it_ran()}


def _free_port() -> int:
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def two_node_cluster(tmp_path):
    """A head and a worker node on this machine, each with a temporary folder of its own (no shared working
    folder); only the worker offers the custom resource `trainer`.  Ray 2.61 makes its own auth token."""
    ray_cli = str(Path(sys.executable).with_name("ray"))
    port = _free_port()
    import shutil
    import tempfile
    # short folders: Ray's sockets live under them, and a socket path may not exceed 107 bytes
    nodes = {name: Path(tempfile.mkdtemp(prefix=f"ray-{name}-", dir="/tmp")) for name in ("head", "worker")}
    starts = [["--head", f"--port={port}", "--num-cpus=1", "--include-dashboard=false"],
              [f"--address=127.0.0.1:{port}", "--num-cpus=1", '--resources={"trainer": 1}']]
    try:
        for (name, folder), flags in zip(nodes.items(), starts):
            env = {**os.environ, "TMPDIR": str(folder)}
            done = subprocess.run([ray_cli, "start", *flags], env=env, capture_output=True, text=True, timeout=120)
            assert done.returncode == 0, done.stderr[-2000:]
        yield f"127.0.0.1:{port}", nodes
    finally:
        subprocess.run([ray_cli, "stop", "--force"], capture_output=True, timeout=120)
        for folder in nodes.values():
            shutil.rmtree(folder, ignore_errors=True)


def test_grid_on_a_two_node_cluster_matches_local_resumes_after_a_kill(tmp_path, two_node_cluster, monkeypatch):
    import ray
    address, nodes = two_node_cluster
    families, models = ["bs_f", "bs_f_aug1"], ["pca", "pc-siamese"]
    settings = GridSettings(pairs=40, holdout=10, queries=20, seed=3, epochs=2, job_resources={"trainer": 1.0})
    local = tmp_path / "local"
    run_grid(local, families, models, GridSettings(pairs=40, holdout=10, queries=20, seed=3, epochs=2),
             workers=2, progress=False)

    submitted = []
    original = grid.RayJobs.submit

    def recording_submit(self, fn, args, options):
        submitted.append(args)
        return original(self, fn, args, options)

    monkeypatch.setattr(grid.RayJobs, "submit", recording_submit)
    out = tmp_path / "on_ray"
    try:
        result = run_grid(out, families, models, settings, ray_address=address, progress=False)
        assert result["jobs_run"] == 4 and result["cluster"].get("trainer") == 1.0
        for args in submitted:          # bytes and settings only: nothing under --out or the data folder
            assert not _paths_in(args), args
            assert all(str(out) not in str(a) for a in args if isinstance(a, (str, Path)))
        for family in families:
            for model in models:
                record = json.loads((out / "runs" / family / f"{model}.json").read_text())
                assert record["assigned"] == {"CPU": 1.0, "trainer": 1.0}      # as declared ...
                assert record["worker"]["tmp"] == str(nodes["worker"])         # ... so only the worker took it
                artefacts.check_manifest(out / "runs" / family / model, "run", RUN_FILES)
        assert grid.table_figures(out) == grid.table_figures(local)

        sys.path.insert(0, str(Path(__file__).parent))
        ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])     # tests/ is not on the nodes' path
        jobs = grid.RayJobs(address)
        handle = jobs.submit(_dies_once_on_ray, (str(tmp_path / "marker"),), {"num_cpus": 1})
        assert jobs.get(jobs.wait([handle]))["result"] == "second try"      # its process died; Ray ran it again
        with pytest.raises(BadInput, match="no node of the Ray cluster offers"):
            jobs.check_feasible({"num_cpus": 1, "resources": {"tpu_pod": 1}})
    finally:
        ray.shutdown()

    # The driver killed once the first run is back; the rerun finishes the rest and reuses what came back.
    resumed = tmp_path / "resumed"
    command = [sys.executable, str(Path(__file__).parents[1] / "cli.py"), "grid", "--families", ",".join(families),
               "--models", ",".join(models), "--pairs", "40", "--holdout", "10", "--queries", "20", "--seed", "3",
               "--epochs", "2", "--job-resources", "trainer=1", "--ray-address", address, "--out", str(resumed)]
    driver = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 300
    while not list(resumed.glob("runs/*/*.json")) and time.monotonic() < deadline and driver.poll() is None:
        time.sleep(0.05)
    os.killpg(driver.pid, signal.SIGKILL)
    driver.wait()
    kept = len(list(resumed.glob("runs/*/*.json")))
    assert 1 <= kept < 4
    again = subprocess.run(command + ["--json"], capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-2000:]
    summary = json.loads(again.stdout)
    assert summary["jobs_reused"] == kept and summary["jobs_run"] == 4 - kept
    assert grid.table_figures(resumed) == grid.table_figures(local)


def test_job_resources_and_their_parsing():
    assert parse_resources("trainer=1, fast_disk=0.5") == {"trainer": 1.0, "fast_disk": 0.5}
    for bad in ("trainer", "trainer=0", "=1", "GPU=1", "trainer=x"):
        with pytest.raises(BadInput):
            parse_resources(bad)
    settings = GridSettings(cpus_per_job=2, job_resources={"trainer": 1.0})
    with_gpu, cpu_only = {"CPU": 16.0, "GPU": 1.0}, {"CPU": 16.0}
    assert job_resources("ce-siamese", settings, with_gpu) == {"num_cpus": 2, "num_gpus": 1,
                                                               "resources": {"trainer": 1.0}}
    assert "num_gpus" not in job_resources("pca", settings, with_gpu)          # no network, no GPU
    assert "num_gpus" not in job_resources("ce-siamese", settings, cpu_only)
    assert "num_gpus" not in job_resources("ce-siamese", GridSettings(gpu="off"), with_gpu)


def test_pack_refuses_an_archive_that_escapes(tmp_path):
    import io
    import tarfile
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w") as tar:
        info = tarfile.TarInfo("../outside.txt")
        info.size = 2
        tar.addfile(info, io.BytesIO(b"hi"))
    with pytest.raises(tarfile.TarError):
        grid.unpack(buffer.getvalue(), tmp_path / "in")
    assert not (tmp_path / "outside.txt").exists()
    (tmp_path / "folder" / "sub").mkdir(parents=True)
    (tmp_path / "folder" / "sub" / "a.txt").write_text("a")
    assert (grid.unpack(grid.pack(tmp_path / "folder"), tmp_path / "copy") / "sub" / "a.txt").read_text() == "a"


@pytest.mark.parametrize("args, flag", [
    (["--families", "bs_x"], "--families"),
    (["--models", "resnet"], "--models"),
    (["--job-resources", "trainer=1"], "--job-resources"),      # Ray's, and no --ray-address
    (["--pairs", "0"], "--pairs"),
])
def test_grid_cli_refuses_bad_settings_in_one_line(tmp_path, args, flag):
    r = run_cli("grid", *args, "--out", tmp_path / "g")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and flag in r.stderr, r.stderr
    assert not (tmp_path / "g").exists()
