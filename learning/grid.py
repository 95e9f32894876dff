"""`cli.py grid`: the paper's whole comparison (every family collected, every model trained and evaluated)
on one machine or on a Ray cluster whose nodes share no disk.

Shared nothing: a job is handed bytes and hands back bytes.  A collection job returns its dataset
packed as a tar archive; each training job receives that archive through Ray's object store (never a
path on the driver's disk), unpacks it in a temporary folder of its own node, trains, evaluates on the
holdout and returns the whole run folder packed, with its figures.  The driver unpacks each run into
`OUT/runs/FAMILY/MODEL` and checks it against its manifest before it counts as done.  A finished job
leaves `OUT/runs/FAMILY/MODEL.json` (its settings and figures, written last), so a rerun with the same
`--out` skips it: an interrupted grid resumes where it stopped.

Without `--ray-address` the same jobs run in local processes (`concurrent.futures`), with the same bytes
in and out, so the two give the same tables.  docs/cluster.md says how to start a cluster.
"""
from __future__ import annotations

import io
import json
import os
import shutil
import tarfile
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

from core.errors import BadInput

GRID_FILES = ("summary.md", "summary.csv", "summary.png")
JOB_RETRIES = 2                 # a job whose process dies (a node lost, memory) is run again this often


@dataclass(frozen=True)
class GridSettings:
    """What every job of a grid shares; a finished job counts for a rerun only when these are unchanged."""
    pairs: int = 2500
    holdout: int | None = None          # None: the task's default (the paper's)
    epochs: int | None = None           # None: each model's default
    queries: int = 1000
    seed: int = 0
    cpus_per_job: int = 1               # CPUs (and torch threads) a training job declares
    gpu: str = "auto"                   # "auto": a network asks for a GPU when the cluster has one; "off"
    job_resources: dict = field(default_factory=dict)   # custom Ray resources a training job asks for

    def identity(self, family: str, model: str) -> dict:
        """What a finished run must match to be reused (the resources do not change its figures)."""
        keep = {k: v for k, v in asdict(self).items() if k not in ("cpus_per_job", "gpu", "job_resources")}
        return {"family": family, "model": model, **keep}


# -- packing folders as bytes ------------------------------------------------------------
def pack(folder: Path) -> bytes:
    """A folder as an uncompressed tar archive (PNGs are compressed already)."""
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w") as tar:
        for path in sorted(Path(folder).rglob("*")):
            if path.is_file():
                tar.add(path, arcname=path.relative_to(folder).as_posix(), recursive=False)
    return buffer.getvalue()


def unpack(data: bytes, into: Path) -> Path:
    """Extract an archive of `pack` into `into`, refusing links and paths outside it (tarfile's data filter)."""
    into = Path(into)
    into.mkdir(parents=True, exist_ok=True)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r") as tar:
        tar.extractall(into, filter="data")
    return into


def unpack_checked(data: bytes, folder: Path, kind: str, required: tuple = ()) -> None:
    """An archive of an artefact folder unpacked beside `folder` under a temporary name, every file checked
    against its manifest, then renamed into place whole (nothing half-written is left on failure)."""
    from core import artefacts
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.partial-", dir=folder.parent))
    try:
        unpack(data, tmp)
        artefacts.check_manifest(tmp, kind, required)       # every file came back, unchanged
        artefacts.replace_folder(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


# -- the jobs (they run on a worker: everything they need comes in as values) ------------
def collect_job(family: str, settings: GridSettings) -> bytes:
    """Collect a family's dataset on this node and return it packed."""
    from learning.collect import CollectConfig, collect
    from learning.families import collect_settings
    config = CollectConfig(**collect_settings(family), pairs=settings.pairs, holdout=settings.holdout,
                           seed=settings.seed)
    with tempfile.TemporaryDirectory(prefix=f"grid-{family}-") as tmp:
        collect(config, Path(tmp) / "data", workers=1, progress=False)
        return pack(Path(tmp) / "data")


def train_job(family: str, model: str, augment: int, dataset: bytes, settings: GridSettings) -> dict:
    """Train and evaluate one model on a packed dataset, in a temporary folder of this node.

    Returns the figures, the run folder packed (`run`), its t-SNE picture (`tsne`), what Ray assigned the
    job (`assigned`, empty outside Ray) and where it worked (`worker`)."""
    import torch
    from threadpoolctl import threadpool_limits
    torch.set_num_threads(max(1, settings.cpus_per_job))
    from learning.config import TrainConfig
    from learning.evaluate import evaluate_run
    from learning.train import train_run
    # As many BLAS threads as declared CPUs, wherever the job runs (Ray sets OMP_NUM_THREADS for its workers,
    # a local process would take every core): the sums, and so the figures, are the same on both.
    with threadpool_limits(max(1, settings.cpus_per_job)), \
            tempfile.TemporaryDirectory(prefix=f"grid-{family}-{model}-") as tmp:
        data = unpack(dataset, Path(tmp) / "data")
        run, tsne = Path(tmp) / "run", Path(tmp) / "tsne.png"
        cfg = TrainConfig(model=model, augment=augment, seed=settings.seed, epochs=settings.epochs,
                          occupancy_head=False)     # the tables read the roadmap alone
        summary = train_run(str(data), cfg, str(run), progress=False)
        figures = evaluate_run(str(run), str(data), settings.queries, tsne=str(tsne), seed=settings.seed)
        figures = {**figures, "run": f"runs/{family}/{model}", "train_seconds": summary["train_seconds"]}
        return {"figures": figures, "run": pack(run), "tsne": tsne.read_bytes() if tsne.exists() else b"",
                **where_it_ran()}


def where_it_ran() -> dict:
    """What Ray assigned this job and where it worked (node, temporary folder): for the run's record."""
    worker = {"tmp": tempfile.gettempdir(), "node": None}
    assigned = {}
    try:
        import ray
        if ray.is_initialized():
            context = ray.get_runtime_context()
            assigned = {k: float(v) for k, v in context.get_assigned_resources().items()}
            worker["node"] = context.get_node_id()
    except ImportError:
        pass
    return {"assigned": assigned, "worker": worker}


def job_resources(model: str, settings: GridSettings, cluster: dict) -> dict:
    """The Ray options of one training job: its CPUs, a GPU when the cluster has one and the model is a
    network (`gpu` "auto"), and the custom resources the user named."""
    from learning.config import AUTOENCODERS, SIAMESE
    options = {"num_cpus": settings.cpus_per_job}
    if settings.gpu == "auto" and model in AUTOENCODERS + SIAMESE and cluster.get("GPU", 0) >= 1:
        options["num_gpus"] = 1
    if settings.job_resources:
        options["resources"] = dict(settings.job_resources)
    return options


# -- the output folder ------------------------------------------------------------------
def finished(out: Path, family: str, model: str, settings: GridSettings) -> dict | None:
    """The figures of a run that an earlier grid finished with these settings (its manifest checked), else None."""
    from core import artefacts
    from learning.run import RUN_FILES
    record = out / "runs" / family / f"{model}.json"
    try:
        doc = json.loads(record.read_text())
        if doc.get("identity") != settings.identity(family, model):
            return None
        artefacts.check_manifest(out / "runs" / family / model, "run", RUN_FILES)
    except (OSError, ValueError, artefacts.BadArtefact):
        return None
    return doc["figures"]


def store_run(out: Path, family: str, model: str, settings: GridSettings, result: dict) -> dict:
    """Unpack a job's run into OUT/runs/FAMILY/MODEL whole (checked against its manifest), then its record."""
    from core.files import atomic_write
    from learning.run import RUN_FILES
    folder = out / "runs" / family
    unpack_checked(result["run"], folder / model, "run", RUN_FILES)
    if result.get("tsne"):
        atomic_write(folder / f"{model}_tsne.png", result["tsne"])
    record = {"identity": settings.identity(family, model), "figures": result["figures"],
              "assigned": result.get("assigned", {}), "worker": result.get("worker", {})}
    atomic_write(folder / f"{model}.json", (json.dumps(record, indent=2) + "\n").encode())
    return result["figures"]


def summary_tables(rows: dict[tuple[str, str], dict], families: list[str], models: list[str]) -> tuple[str, str]:
    """(Markdown, CSV) of % any, family x model; the best of each family in bold."""
    md = ["| family | " + " | ".join(models) + " |", "|---" * (len(models) + 1) + "|"]
    csv = ["family," + ",".join(models)]
    for family in families:
        values = [rows.get((family, m), {}).get("pct_any") for m in models]
        best = max((v for v in values if v is not None), default=None)
        cells = ["—" if v is None else (f"**{v:.1f}**" if v == best else f"{v:.1f}") for v in values]
        md.append(f"| {family} | " + " | ".join(cells) + " |")
        csv.append(family + "," + ",".join("" if v is None else f"{v:.2f}" for v in values))
    return "\n".join(md) + "\n", "\n".join(csv) + "\n"


def heat_map(rows: dict[tuple[str, str], dict], families: list[str], models: list[str], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    values = np.array([[rows.get((f, m), {}).get("pct_any", np.nan) for m in models] for f in families], float)
    fig, ax = plt.subplots(figsize=(1.1 * len(models) + 2, 0.5 * len(families) + 1.5))
    image = ax.imshow(values, vmin=0, vmax=100, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(models)), models, rotation=30, ha="right")
    ax.set_yticks(range(len(families)), families)
    for (i, j), v in np.ndenumerate(values):
        if not np.isnan(v):
            ax.text(j, i, f"{v:.0f}", ha="center", va="center", color="white" if v < 60 else "black", fontsize=8)
    fig.colorbar(image, ax=ax, label="% any (holdout)")
    ax.set_title("% of holdout plans with a correct path")
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.partial.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    os.replace(tmp, path)


def table_figures(out: Path) -> dict:
    """Every table of a grid folder as data, the training times (which no two runs share) left out: two grids
    gave the same figures when these are equal.  Numbers count to 4 decimals (the tables print 1 or 2): a
    float32 score summed in another thread order differs in its 8th digit."""
    import csv
    tables = {"summary": (Path(out) / "summary.csv").read_text()}
    for path in sorted((Path(out) / "tables").glob("*.csv")):
        tables[path.stem] = [{k: _to_4_decimals(v) for k, v in row.items() if k != "train_seconds"}
                             for row in csv.DictReader(path.read_text().splitlines())]
    return tables


def _to_4_decimals(cell: str) -> str:
    try:
        return f"{float(cell):.4f}"
    except ValueError:
        return cell


def write_tables(out: Path, rows: dict[tuple[str, str], dict], families: list[str], models: list[str]) -> None:
    """Each family's paper table (learning.benchmark's), the summary table and its heat map."""
    from core.files import atomic_write
    from learning.benchmark import tables
    from learning.families import collect_settings, split_name
    (out / "tables").mkdir(parents=True, exist_ok=True)
    for family in families:
        done = [rows[(family, m)] for m in models if (family, m) in rows]
        if not done:
            continue
        md, csv = tables(done, collect_settings(split_name(family)[0])["task"])
        atomic_write(out / "tables" / f"{family}.md", md.encode())
        atomic_write(out / "tables" / f"{family}.csv", csv.encode())
    md, csv = summary_tables(rows, families, models)
    atomic_write(out / "summary.md", md.encode())
    atomic_write(out / "summary.csv", csv.encode())
    heat_map(rows, families, models, out / "summary.png")


# -- where the jobs run -----------------------------------------------------------------
class LocalJobs:
    """Jobs in local processes (no Ray): the same functions, with the same bytes in and out.

    A job whose process dies breaks the pool; the pool is rebuilt and the jobs it held run again (a job
    whose own run died is retried at most JOB_RETRIES times)."""

    def __init__(self, workers: int):
        self.workers = workers
        self.generation = 0
        self.pool = self._new_pool()

    def _new_pool(self):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor
        from core.workers import ignore_ctrl_c
        return ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"), initializer=ignore_ctrl_c)

    def cluster(self) -> dict:
        return {"CPU": float(os.cpu_count() or 1)}

    def put(self, value):
        return value

    def check_feasible(self, options: dict) -> None:
        pass                # one machine: its processes take every job

    def submit(self, fn, args: tuple, options: dict) -> dict:
        return {"fn": fn, "args": args, "future": self.pool.submit(fn, *args), "tries": 0,
                "generation": self.generation}

    def wait(self, handles: list) -> dict:
        from concurrent.futures import FIRST_COMPLETED, wait
        done, _ = wait([h["future"] for h in handles], return_when=FIRST_COMPLETED)
        return next(h for h in handles if h["future"] in done)

    def get(self, handle: dict):
        from concurrent.futures.process import BrokenProcessPool
        while True:
            try:
                return handle["future"].result()
            except BrokenProcessPool:
                if handle["generation"] == self.generation:      # this pool broke under this job: rebuild it
                    if handle["tries"] >= JOB_RETRIES:
                        raise
                    handle["tries"] += 1
                    self.pool.shutdown(wait=False, cancel_futures=True)
                    self.generation += 1
                    self.pool = self._new_pool()
                handle["future"] = self.pool.submit(handle["fn"], *handle["args"])
                handle["generation"] = self.generation

    def close(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)


class RayJobs:
    """Jobs on a Ray cluster (`address`; "local" starts a private one on this machine, offering the custom
    resources the jobs declare, so that a try on one machine runs what a cluster would)."""

    def __init__(self, address: str, resources: dict | None = None):
        import ray
        self.ray = ray
        if address == "local":
            ray.init(resources=resources or None, ignore_reinit_error=True, log_to_driver=False,
                     include_dashboard=False)
        else:
            ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)

    def cluster(self) -> dict:
        return dict(self.ray.cluster_resources())

    def check_feasible(self, options: dict) -> None:
        """Refuse at once a job that no node of the cluster can take (Ray would wait for one for ever)."""
        need = {"CPU": options.get("num_cpus", 1), "GPU": options.get("num_gpus", 0), **options.get("resources", {})}
        nodes = [n.get("Resources", {}) for n in self.ray.nodes() if n.get("Alive")]
        if not any(all(node.get(k, 0) >= v for k, v in need.items() if v) for node in nodes):
            wanted = ", ".join(f"{k} {v:g}" for k, v in need.items() if v)
            raise BadInput(f"no node of the Ray cluster offers what a training job declares ({wanted}): start the "
                           f"nodes with those resources (ray start --resources) or ask for less", "job_resources")

    def put(self, value):
        return self.ray.put(value)

    def submit(self, fn, args: tuple, options: dict):
        return self.ray.remote(fn).options(max_retries=JOB_RETRIES, **options).remote(*args)

    def wait(self, handles: list):
        done, _ = self.ray.wait(handles, num_returns=1)
        return done[0]

    def get(self, handle):
        return self.ray.get(handle)

    def close(self) -> None:
        pass                # the cluster stays up (and a private one stops with this process)


# -- the grid ---------------------------------------------------------------------------
def parse_resources(text: str | None) -> dict:
    """'trainer=1,fast_disk=0.5' -> {'trainer': 1.0, 'fast_disk': 0.5} (custom Ray resources)."""
    resources = {}
    for item in filter(None, (part.strip() for part in (text or "").split(","))):
        name, _, amount = item.partition("=")
        try:
            value = float(amount)
        except ValueError:
            value = -1.0
        if not name or value <= 0 or name in ("CPU", "GPU", "memory"):
            raise BadInput(f"a job resource is NAME=AMOUNT with a positive amount and a custom name, not {item!r}",
                           "job_resources")
        resources[name] = value
    return resources


def check_grid(out: Path, families: list[str], models: list[str], settings: GridSettings,
               ray_address: str | None, workers: int) -> None:
    """Everything a grid needs, before any work."""
    from core import artefacts, checks
    from learning.benchmark import check_ray_address
    from learning.config import TABLE_ROWS
    from learning.families import split_name
    if not families or not models:
        raise BadInput("a grid needs at least one family and one model", "families" if not families else "models")
    for name in families:
        split_name(name)
    for model in models:
        checks.one_of(model, TABLE_ROWS, "models", "model")
    checks.whole_at_least(settings.pairs, 1, "pairs", "number of training tuples")
    if settings.holdout is not None:
        checks.whole_at_least(settings.holdout, 1, "holdout", "number of holdout tuples (the tables are measured on them)")
    checks.whole_at_least(settings.queries, 1, "queries", "number of queries")
    checks.whole_at_least(settings.epochs, 1, "epochs", "epochs")
    checks.whole_at_least(settings.seed, 0, "seed", "seed")
    checks.whole_at_least(settings.cpus_per_job, 1, "cpus_per_job", "CPUs a job")
    checks.one_of(settings.gpu, ("auto", "off"), "gpu", "GPU setting")
    checks.whole_at_least(workers, 1, "workers", "number of workers")
    if settings.job_resources and not ray_address:
        raise BadInput("custom job resources are Ray's: give --ray-address (or --ray-address local)", "job_resources")
    artefacts.check_output_folder(out, "grid", replace=True, what="grid folder")
    if ray_address and ray_address != "local":
        check_ray_address(ray_address)
    elif ray_address == "local":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise BadInput("a local Ray cluster needs Ray: pip install '.[cluster]'", "ray_address") from None


def _dataset_identity(family: str, settings: GridSettings) -> dict:
    return {"family": family, "pairs": settings.pairs, "holdout": settings.holdout, "seed": settings.seed}


def stored_dataset(out: Path, family: str, settings: GridSettings) -> Path | None:
    """OUT/data/FAMILY when an earlier grid collected it whole with these settings."""
    from core import artefacts
    folder = out / "data" / family
    try:
        if json.loads((out / "data" / f"{family}.json").read_text()) != _dataset_identity(family, settings):
            return None
        artefacts.check_manifest(folder, "dataset")
    except (OSError, ValueError, artefacts.BadArtefact):
        return None
    return folder


def store_dataset(out: Path, family: str, settings: GridSettings, data: bytes) -> None:
    """The collected dataset on the driver's disk too (the user's to keep; a rerun need not collect it again)."""
    from core.files import atomic_write
    unpack_checked(data, out / "data" / family, "dataset")
    atomic_write(out / "data" / f"{family}.json", json.dumps(_dataset_identity(family, settings)).encode())


def _grid_files(out: Path) -> list[str]:
    names = [n for n in GRID_FILES if (out / n).exists()]
    names += sorted(p.relative_to(out).as_posix() for p in (out / "tables").glob("*") if p.is_file())
    names += sorted(p.relative_to(out).as_posix() for p in (out / "runs").glob("*/*") if p.is_file())
    return names


def run_grid(out: str | Path, families: list[str], models: list[str], settings: GridSettings,
             ray_address: str | None = None, workers: int = 2, progress: bool = True) -> dict:
    """Collect every family, train and evaluate every model on each, write the tables; returns a summary."""
    from core import artefacts
    from learning.families import split_name
    from tqdm import tqdm
    out = Path(out)
    check_grid(out, families, models, settings, ray_address, workers)
    out.mkdir(parents=True, exist_ok=True)
    artefacts.write_manifest(out, "grid", _grid_files(out))     # a grid's folder from now on: a rerun resumes it
    rows, todo = {}, {}
    for name in families:
        base, augment = split_name(name)
        for model in models:
            figures = finished(out, name, model, settings)
            if figures is not None:
                rows[(name, model)] = figures
            else:
                todo.setdefault(base, []).append((name, model, augment))
    reused = len(rows)
    jobs = RayJobs(ray_address, settings.job_resources) if ray_address else LocalJobs(workers)
    cluster = jobs.cluster()
    for model in {model for work in todo.values() for _, model, _ in work}:
        jobs.check_feasible(job_resources(model, settings, cluster))
    pending = {}
    n_jobs = sum(len(v) for v in todo.values())
    bar = tqdm(total=n_jobs, desc="grid jobs", unit="job", disable=not progress, dynamic_ncols=True)

    def submit_training(base: str, dataset) -> None:
        for name, model, augment in todo[base]:
            handle = jobs.submit(train_job, (name, model, augment, dataset, settings),
                                 job_resources(model, settings, cluster))
            pending[_key(handle)] = (handle, ("train", name, model))

    try:
        for base in todo:
            stored = stored_dataset(out, base, settings)
            if stored is not None:
                submit_training(base, jobs.put(pack(stored)))
            else:
                handle = jobs.submit(collect_job, (base, settings), {"num_cpus": 1})
                pending[_key(handle)] = (handle, ("collect", base))
        while pending:
            handle = jobs.wait([h for h, _ in pending.values()])
            _, what = pending.pop(_key(handle))
            result = jobs.get(handle)
            if what[0] == "collect":
                store_dataset(out, what[1], settings, result)
                submit_training(what[1], jobs.put(result))
                bar.set_postfix_str(f"{what[1]} collected")
            else:
                rows[what[1:]] = store_run(out, what[1], what[2], settings, result)
                bar.update(1)
                bar.set_postfix_str(f"{what[1]} {what[2]} done")
    finally:
        bar.close()
        jobs.close()
    write_tables(out, rows, families, models)
    artefacts.write_manifest(out, "grid", _grid_files(out))
    return {"out": str(out), "jobs_run": n_jobs, "jobs_reused": reused, "cluster": cluster,
            "summary_md": str(out / "summary.md"), "summary_png": str(out / "summary.png"),
            "markdown": (out / "summary.md").read_text()}


def _key(handle) -> int:
    """A dict key for a job handle (a local job's handle is a dict, a Ray one an ObjectRef)."""
    return id(handle) if isinstance(handle, dict) else hash(handle)
