"""A small grid on a local two-node Ray cluster against the same grid in local processes, and a resume.

Starts two Ray nodes on this machine (`ray start --head`, `ray start --address`), each with a temporary
folder of its own (TMPDIR) and `--cpus-per-node` CPUs, and runs `cli.py grid` three ways with the same
seeds and per-job threads: in `--workers` local processes, on the cluster, and on the cluster with the
driver killed (SIGKILL) as soon as its first run is back, then run again on the same --out.  Prints the
wall time of each, whether every table's figures are identical (training time aside), and what the
rerun reused.

    .venv/bin/python benchmarks/grid_cluster.py [--families bs_f,sa_0d,bm_t] [--models pca,pc-siamese,ce-siamese]
        [--pairs 300] [--holdout 100] [--queries 200] [--out DIR]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from learning.grid import table_figures     # noqa: E402

RAY = str(Path(sys.executable).with_name("ray"))


def grid(args, out: Path, extra: list[str]) -> list[str]:
    return [sys.executable, str(ROOT / "cli.py"), "grid", "--families", args.families, "--models", args.models,
            "--pairs", str(args.pairs), "--holdout", str(args.holdout), "--queries", str(args.queries),
            "--seed", str(args.seed), "--out", str(out), "--json", *extra]


def timed(command: list[str]) -> tuple[float, dict]:
    t0 = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"grid failed: {done.stderr[-2000:]}")
    return time.perf_counter() - t0, json.loads(done.stdout)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--families", default="bs_f,sa_0d,bm_t")
    p.add_argument("--models", default="pca,pc-siamese,ce-siamese")
    p.add_argument("--pairs", type=int, default=300)
    p.add_argument("--holdout", type=int, default=100)
    p.add_argument("--queries", type=int, default=200)
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--cpus-per-node", type=int, default=1)
    p.add_argument("--out", default=None, help="where the three grids go (default: a temporary folder)")
    args = p.parse_args()
    base = Path(args.out or tempfile.mkdtemp(prefix="grid-cluster-"))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    nodes = [Path(tempfile.mkdtemp(prefix=f"ray-node{k}-", dir="/tmp")) for k in range(2)]
    starts = [["--head", f"--port={port}", "--include-dashboard=false"], [f"--address=127.0.0.1:{port}"]]
    workers = 2 * args.cpus_per_node
    print(f"grid {args.families} x {args.models}, {args.pairs} tuples, holdout {args.holdout}, {args.queries} "
          f"queries, seed {args.seed}; local: {workers} processes; cluster: 2 nodes x {args.cpus_per_node} CPU; "
          f"one thread a job", flush=True)
    t_local, local = timed(grid(args, base / "local", ["--workers", str(workers)]))
    print(f"local processes: {t_local:.1f} s, {local['jobs_run']} jobs", flush=True)
    try:
        for folder, flags in zip(nodes, starts):
            subprocess.run([RAY, "start", *flags, f"--num-cpus={args.cpus_per_node}"], check=True,
                           env={**os.environ, "TMPDIR": str(folder)}, capture_output=True)
        address = ["--ray-address", f"127.0.0.1:{port}"]
        t_ray, on_ray = timed(grid(args, base / "ray", address))
        print(f"two-node Ray cluster: {t_ray:.1f} s, {on_ray['jobs_run']} jobs; tables identical to local: "
              f"{table_figures(base / 'ray') == table_figures(base / 'local')}", flush=True)
        resumed = base / "resumed"
        t0 = time.perf_counter()
        driver = subprocess.Popen(grid(args, resumed, address), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  start_new_session=True)
        while not list(resumed.glob("runs/*/*.json")) and driver.poll() is None:
            time.sleep(0.05)
        os.killpg(driver.pid, signal.SIGKILL)
        driver.wait()
        t_kill = time.perf_counter() - t0
        kept = len(list(resumed.glob("runs/*/*.json")))
        t_rerun, rerun = timed(grid(args, resumed, address))
        print(f"killed after {t_kill:.1f} s with {kept} run(s) back; the rerun took {t_rerun:.1f} s: "
              f"{rerun['jobs_reused']} reused, {rerun['jobs_run']} run; tables identical to local: "
              f"{table_figures(resumed) == table_figures(base / 'local')}", flush=True)
    finally:
        subprocess.run([RAY, "stop", "--force"], capture_output=True)
        for folder in nodes:
            shutil.rmtree(folder, ignore_errors=True)
    print()
    print((base / "local" / "summary.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
