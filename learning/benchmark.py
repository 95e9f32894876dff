"""`cli.py benchmark`: the paper's table for one dataset family, every model trained and evaluated.

Jobs (one a model) run in parallel: through Ray when it is installed (`pip install '.[cluster]'`;
local by default, `--ray-address` for an existing cluster), else in local worker processes.
Each job builds what it needs itself (Drake and torch objects do not travel between processes).
"""
from __future__ import annotations

import csv
import io
from pathlib import Path

from core.workers import ignore_ctrl_c
from core.errors import BadInput
from learning.config import TABLE_ROWS, TrainConfig

COLUMNS = ("nodes", "h_c", "c_c", "s_c", "edges", "c_e", "pct_all", "pct_any")
HEADER = {"nodes": r"\|V\|", "h_c": "h_c", "c_c": "c_c", "s_c": "s_c", "edges": r"\|E\|", "c_e": "c_e",
          "pct_all": "% all", "pct_any": "% any"}


def job(model: str, data: str, out: str, augment: int, seed: int, queries: int, epochs: int | None,
        threads: int = 1) -> dict:
    """Train one model on DATA/train, evaluate it on DATA/holdout; runs in a worker."""
    import torch
    torch.set_num_threads(threads)      # jobs share the machine's cores
    from learning.evaluate import evaluate_run
    from learning.train import train_run
    run = str(Path(out) / "runs" / model)
    cfg = TrainConfig(model=model, augment=augment, seed=seed, epochs=epochs, occupancy_head=False)   # tables only
    summary = train_run(data, cfg, run, force=True, progress=False)
    result = evaluate_run(run, data, queries, tsne=str(Path(out) / "runs" / f"{model}_tsne.png"), seed=seed)
    return {**result, "train_seconds": summary["train_seconds"]}


def best_marks(rows: list[dict], n_states: int, n_transitions: int) -> dict:
    """Column -> value that is best: |V| and |E| closest to the true counts, the rest highest."""
    best = {}
    for col in COLUMNS:
        values = [r[col] for r in rows if col in r]
        if not values:
            continue
        if col == "nodes":
            best[col] = min(values, key=lambda v: abs(v - n_states))
        elif col == "edges":
            best[col] = min(values, key=lambda v: abs(v - n_transitions))
        else:
            best[col] = max(values)
    return best


def _fmt(col: str, value) -> str:
    return str(int(value)) if col in ("nodes", "edges") else f"{value:.2f}" if col in ("h_c", "c_c", "s_c", "c_e") else f"{value:.1f}"


def tables(rows: list[dict], task: str) -> tuple[str, str]:
    """(Markdown with the best in bold, CSV) of the paper's table."""
    from scenes.rules import get_task
    rules = get_task(task)
    best = best_marks(rows, len(rules.states()), len(rules.transitions()))
    md = ["| model | " + " | ".join(HEADER[c] for c in COLUMNS) + " |", "|---" * (len(COLUMNS) + 1) + "|"]
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["model", *COLUMNS, "noise_share", "pct_refused", "train_seconds"])
    for r in rows:
        cells = []
        for c in COLUMNS:
            text = _fmt(c, r[c])
            cells.append(f"**{text}**" if r[c] == best.get(c) else text)
        name = "-" if r["model"] == "raw" else r["model"]
        md.append(f"| {name} | " + " | ".join(cells) + " |")
        writer.writerow([name, *[r[c] for c in COLUMNS], r.get("noise_share"), r.get("pct_refused"),
                         r.get("train_seconds")])
    return "\n".join(md) + "\n", buffer.getvalue()


def tsne_figure(out: Path, models: list[str]) -> Path | None:
    """The runs' t-SNE plots side by side."""
    import cv2
    import numpy as np
    images = [cv2.imread(str(out / "runs" / f"{m}_tsne.png")) for m in models]
    images = [im for im in images if im is not None]
    if not images:
        return None
    h = min(im.shape[0] for im in images)
    row = np.concatenate([cv2.resize(im, (int(im.shape[1] * h / im.shape[0]), h)) for im in images], axis=1)
    path = out / "tsne.png"
    cv2.imwrite(str(path), row)
    return path


def check_benchmark(out: Path, config, models: list[str] | None, augment: int, queries: int, epochs: int | None,
                    ray_address: str | None) -> list[str]:
    """Everything a benchmark needs, before it collects or trains: the models it will train."""
    from core import artefacts, checks
    models = list(models or TABLE_ROWS)
    for model in models:
        checks.one_of(model, TABLE_ROWS, "models", "model")
    checks.whole_at_least(augment, 0, "augment", "augmentation")
    checks.whole_at_least(queries, 1, "queries", "number of queries")
    checks.whole_at_least(epochs, 1, "epochs", "epochs")
    checks.whole_at_least(config.holdout, 1, "holdout", "number of holdout tuples (the table is measured on them)")
    artefacts.check_output_folder(out, "benchmark", replace=True, what="benchmark folder")
    if ray_address:
        check_ray_address(ray_address)
    return models


def write_benchmark_manifest(out: Path) -> None:
    """OUT/manifest.json of kind benchmark: its tables, figures and runs, so a rerun may continue it."""
    from core import artefacts
    out.mkdir(parents=True, exist_ok=True)
    artefacts.write_manifest(out, "benchmark", ["table.md", "table.csv", "tsne.png"])


def check_ray_address(address: str, timeout_s: float = 3.0) -> None:
    """A Ray cluster address that answers, checked in one try (Ray itself retries for a minute, loudly)."""
    import socket
    try:
        import ray  # noqa: F401
    except ImportError:
        raise BadInput("a Ray cluster address needs Ray: pip install '.[cluster]'", "ray_address") from None
    if address == "auto":
        return
    hostport = address.split("://", 1)[-1]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise BadInput(f"the Ray address {address!r} is not HOST:PORT (or ray://HOST:PORT, or auto)", "ray_address")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as e:
        raise BadInput(f"no Ray cluster answers at {address} ({e.strerror or e})", "ray_address") from None


def _job(arguments: tuple) -> tuple[str, dict]:
    return arguments[0], job(*arguments)


def run_benchmark(data: str, out: str, task: str, models: list[str] | None = None, augment: int = 0, seed: int = 0,
                  queries: int = 1000, workers: int = 2, ray_address: str | None = None, epochs: int | None = None,
                  progress: bool = True) -> dict:
    from tqdm import tqdm

    from core.files import atomic_write
    models = list(models or TABLE_ROWS)
    out_path = Path(out)
    (out_path / "runs").mkdir(parents=True, exist_ok=True)
    import os
    threads = max(1, (os.cpu_count() or 1) // max(1, min(workers, len(models))))
    args = [(m, data, out, augment, seed, queries, epochs, threads) for m in models]
    results: dict[str, dict] = {}
    bar = tqdm(total=len(models), desc="benchmark jobs", unit="job", disable=not progress)
    try:
        import ray
    except ImportError:
        ray = None
    if ray is not None:
        ray.init(address=ray_address, ignore_reinit_error=True, log_to_driver=False)
        remote = ray.remote(job)
        pending = {remote.remote(*a): a[0] for a in args}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            model = pending.pop(done[0])
            results[model] = ray.get(done[0])
            bar.set_postfix_str(f"{model} done")
            bar.update(1)
    else:
        if ray_address:
            raise BadInput("a Ray cluster address needs Ray: pip install '.[cluster]'")
        import multiprocessing as mp
        pool = mp.get_context("spawn").Pool(min(workers, len(args)), ignore_ctrl_c)
        try:
            for model, result in pool.imap_unordered(_job, args):
                results[model] = result
                bar.set_postfix_str(f"{model} done")
                bar.update(1)
        except BaseException:       # Ctrl-C: the parent says so in one line; the workers just stop
            pool.terminate()
            raise
        pool.close()
        pool.join()
    bar.close()
    rows = [results[m] for m in models]
    md, csv_text = tables(rows, task)
    atomic_write(out_path / "table.md", md.encode())
    atomic_write(out_path / "table.csv", csv_text.encode())
    figure = tsne_figure(out_path, models)
    write_benchmark_manifest(out_path)
    return {"table_md": str(out_path / "table.md"), "table_csv": str(out_path / "table.csv"),
            "tsne": str(figure) if figure else None, "rows": rows, "markdown": md}
