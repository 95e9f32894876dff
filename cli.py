"""Command line: `python cli.py COMMAND --help`.  Thin: parse, call one function, print.

Exit codes (`core.errors.EXIT_CODES`): 0 success, 1 internal error, 2 bad input or a refusal (one line on
stderr), 3 a plan or execution that ran and failed its verdict.
"""
from __future__ import annotations

import argparse
import atexit
import json
import os
import signal
import sys
import threading
from pathlib import Path


from core import defaults
from core.errors import BadInput, exit_code, is_path_error, verdict_exit_code


def _fail(message: str) -> None:
    raise BadInput(message)


STARTED = {     # what a command says when it is still working after STATUS_AFTER_S (its heavy imports take ~2 s)
    "render": lambda a: f"rendering {a.task} state {a.state}",
    "collect": lambda a: f"collecting {a.task} into {a.out}: planning the episodes, starting the renderers",
    "train": lambda a: f"train {a.model}: checking the dataset {a.data}, loading torch",
    "evaluate": lambda a: f"evaluate {a.run} on {a.data} ({a.split}): checking the run and the dataset",
    "benchmark": lambda a: f"benchmark {a.task} into {a.out}: checking the settings",
    "grid": lambda a: f"grid into {a.out}: checking the settings, finding finished runs",
    "execute": lambda a: f"execute {a.actions} on {a.task}: building the world",
    "plan": lambda a: "plan: reading the images and loading the model",
    "demo": lambda a: f"demo {a.task}: rendering a start and a goal, loading the model",
}
STATUS_AFTER_S = 0.5    # a bad input is refused sooner, in its one line; work says what it does by then


def _status_timer(args) -> threading.Timer:
    """A first progress line within a second of the start, unless the command is over by then."""
    say = STARTED.get(args.command)
    timer = threading.Timer(STATUS_AFTER_S, lambda: print(f"{say(args)} ...", file=sys.stderr, flush=True))
    timer.daemon = True
    if say is not None:
        timer.start()
    return timer


def _emit(args, result: dict, human: str) -> None:
    if getattr(args, "json", False):
        print(json.dumps(result))
    else:
        print(human)


# -- commands -----------------------------------------------------------------------
def cmd_tasks(args) -> None:
    from scenes.rules import TASKS
    rows = [{"name": t.name, "states": len(t.states()), "transitions": len(t.transitions()),
             "cells": t.n_cells, "views": list(t.views)} for t in TASKS.values()]
    human = "\n".join(f"{r['name']:18s} {r['states']:4d} states {r['transitions']:4d} transitions "
                      f"{r['cells']} cells  views: {', '.join(r['views'])}" for r in rows)
    _emit(args, {"tasks": rows}, human)


def cmd_render(args) -> None:
    from core.files import MADE_BY
    from scenes.images import write_png
    from scenes.rules import get_task
    rules = get_task(args.task)
    rules.check_state(args.state)
    view = args.view or rules.views[0]
    from core import checks
    checks.one_of(view, rules.views, "view", f"view of {args.task}")
    from scenes.layout import check_distractors
    check_distractors(args.task, args.distractors)
    height = args.size if args.height is None else args.height
    width = height if args.width is None else args.width
    checks.whole_between(height, 32, 4096, "height" if args.height is not None else "size", "image height in pixels")
    checks.whole_between(width, 32, 4096, "width", "image width in pixels")
    out = checks.output_file(args.out, (".png",), "out", "output image")
    from scenes.observe import Renderer, render_seeded
    rgb, factors = render_seeded(Renderer(args.task), args.state, view, args.seed, args.distractors, height, width)
    try:
        write_png(out, rgb, {**MADE_BY, "task": args.task, "state": args.state, "view": view, "seed": args.seed,
                             "distractors": args.distractors, "factors": json.dumps(factors.to_dict())})
    except OSError as e:
        _fail(f"cannot write {out}: {e.strerror or e}")
    _emit(args, {"out": str(out), "task": args.task, "state": args.state, "view": view, "seed": args.seed},
          f"wrote {out} ({args.task}, state {args.state}, view {view}, seed {args.seed})")


def cmd_collect(args) -> None:
    from learning.collect import CollectConfig, DatasetExists, collect
    from scenes.rules import get_task
    get_task(args.task)
    config = CollectConfig(task=args.task, views=tuple(v.strip() for v in args.views.split(",") if v.strip()),
                           different_views=args.different_views, pairs=args.pairs, holdout=args.holdout,
                           val=args.val, distractors=args.distractors, seed=args.seed, size=args.size)
    try:
        summary = collect(config, args.out, workers=args.workers, resume=args.resume, progress=True)
    except DatasetExists as exists:
        _fail(f"{exists} (--resume continues it)")
    lines = [f"{split}: {s['tuples']} tuples, rendered {s['images_rendered']} images at {s['images_per_s']:.1f} images/s"
             for split, s in summary["splits"].items()]
    _emit(args, {"out": str(args.out), **summary}, "\n".join(lines + [f"dataset in {args.out}"]))


def cmd_train(args) -> None:
    from learning.config import TrainConfig
    from learning.train import train_run
    settings = {k: getattr(args, k) for k in ("latent_dim", "image_size", "batch_size", "lr", "beta", "alpha", "gamma",
                                              "d_m", "tau", "warmup", "stages", "channels", "base_channels",
                                              "min_cluster_size", "min_samples", "cluster_selection",
                                              "min_edge_support", "radius_scale", "deterministic_actions",
                                              "record_labels", "jitter", "occupancy_head")
                if getattr(args, k) is not None}
    cfg = TrainConfig(model=args.model, epochs=args.epochs, seed=args.seed, augment=args.augment, device=args.device,
                      latent_relu=args.latent_relu, **settings)
    summary = train_run(args.data, cfg, args.out, force=args.force, progress=True,
                        allow_incomplete=args.allow_incomplete)      # checks everything before it works
    rm = summary["roadmap"]
    _emit(args, summary, f"trained {summary['model']} for {summary['epochs']} epochs in {summary['train_seconds']:.1f} s "
                         f"on {summary['training']} tuples ({summary['augmented']} augmented); roadmap: {rm['nodes']} "
                         f"nodes, {rm['edges']} edges, {rm['noise_share']:.0%} noise; run in {args.out}")


def cmd_evaluate(args) -> None:
    from learning.evaluate import evaluate_run
    r = evaluate_run(args.run, args.data, args.queries, args.tsne, args.seed, split=args.split, reader=args.reader)
    keys = ("nodes", "edges", "h_c", "c_c", "s_c", "c_e", "pct_all", "pct_any")
    human = "  ".join(f"{k} {r[k]:.3g}" if isinstance(r[k], float) else f"{k} {r[k]}" for k in keys)
    human += f"  (noise {r['noise_share']:.0%}, refused {r['pct_refused']:.1f} %, unreachable {r['pct_unreachable']:.1f} %)"
    _emit(args, r, f"{r['model']} on {r['task']} ({r['reader']} reader): {human}")


def cmd_benchmark(args) -> None:
    from learning.benchmark import check_benchmark, run_benchmark, write_benchmark_manifest
    from learning.collect import CollectConfig, collect, validate
    models = [m.strip() for m in args.models.split(",")] if args.models else None
    config = CollectConfig(task=args.task, views=tuple(v.strip() for v in args.views.split(",") if v.strip()),
                           different_views=args.different_views, pairs=args.pairs, holdout=args.holdout,
                           distractors=args.distractors, seed=args.seed)
    validate(config, args.workers)
    out = Path(args.out)
    models = check_benchmark(out, config, models, args.augment, args.queries, args.epochs, args.ray_address)
    data = out / "data"
    write_benchmark_manifest(out)           # the folder is a benchmark's from now on: a rerun continues it
    collect(config, data, workers=args.workers, resume=data.exists(), progress=True)   # reuses a complete dataset
    result = run_benchmark(str(data), str(out), args.task, models, args.augment, args.seed, args.queries,
                           args.workers, args.ray_address, args.epochs, progress=True)
    _emit(args, result, result["markdown"] + f"\ntables: {result['table_md']}, {result['table_csv']}; t-SNE: {result['tsne']}")


def cmd_grid(args) -> None:
    from learning.config import TABLE_ROWS
    from learning.families import AUGMENTED, FAMILIES
    from learning.grid import GridSettings, parse_resources, run_grid
    families = _names(args.families) or list(FAMILIES) + [f + AUGMENTED for f in FAMILIES]
    models = _names(args.models) or list(TABLE_ROWS)
    settings = GridSettings(pairs=args.pairs, holdout=args.holdout, epochs=args.epochs, queries=args.queries,
                            seed=args.seed, cpus_per_job=args.cpus_per_job, gpu=args.gpu,
                            job_resources=parse_resources(args.job_resources))
    result = run_grid(args.out, families, models, settings, args.ray_address, args.workers, progress=True)
    _emit(args, result, result["markdown"] + f"\n{result['jobs_run']} jobs run, {result['jobs_reused']} finished "
                        f"runs reused; summary: {result['summary_md']}, heat map: {result['summary_png']}")


def _names(text: str | None) -> list[str]:
    return [name.strip() for name in (text or "").split(",") if name.strip()]


FAULTS = ("none", "fingers-stay-open", "low-friction", "slip")


def cmd_execute(args) -> None:
    from scenes.rules import get_task, parse_actions
    from tamp.execute import execute
    from tamp.simulate import Faults
    rules = get_task(args.task)
    rules.check_state(args.start_state)
    actions = parse_actions(args.actions)
    if not actions:
        _fail("--actions is empty: give PICK-PLACE pairs, e.g. 3-4,0-1")
    out = Path(args.out)
    faults = {"none": None, "fingers-stay-open": Faults(fingers_stay_open=True),
              "low-friction": Faults(friction=0.01), "slip": Faults(open_early_s=1.0)}[args.fault]
    result = execute(args.task, args.start_state, actions, out, html=not args.no_html, faults=faults,
                     robot=args.robot)
    d = result.as_dict()
    lines = []
    for n, a in enumerate(result.actions):
        m = result.motions[n] if n < len(result.motions) else None
        v = result.verdicts[n] if n < len(result.verdicts) else None
        if m is None:
            lines.append(f"{a}: not run")
        elif not m.ok:
            lines.append(f"{a}: motion failed: {m.reason}")
        else:
            verdict = "ok" if v and v["success"] else f"FAILED ({v['reason']})" if v else "not simulated"
            lines.append(f"{a}: {m.grasp} grasp, {m.duration_s:.1f} s trajectory, planned in {m.planning_s:.2f} s; "
                         f"simulated: {verdict}")
    sim = d["simulation"]
    lines.append(f"final state {sim['final_state']} ({'success' if result.success else 'FAILURE'}), "
                 f"real-time factor {sim['real_time_factor']}")
    lines.append(f"trajectory for the {args.robot}: {result.trajectory_file} (+ .csv, {len(result.ros_files) // 2} "
                 f"ROS 2 goal file(s) in ros2/); replay: {result.html_file or result.html_note or 'off'}")
    _emit(args, d, "\n".join(lines))
    return verdict_exit_code(result.success)


def _plan_summary(doc: dict, out) -> str:
    sim = doc["simulation"]
    actions = ", ".join(f"{a['pick']}-{a['place']}" for a in doc["actions"]) or \
        "none: start and goal show the same state (a valid plan of zero actions)"
    lines = [f"task {doc['task']}: nodes {doc['start_node']} -> {doc['goal_node']} via {doc['nodes']}",
             f"actions: {actions}",
             f"start state {doc['start_state']['state']} ({doc['start_state']['source']}), "
             f"goal state {doc['goal_state']['state']} ({doc['goal_state']['source']})"]
    if sim["ran"]:
        final = doc.get("final_observation") or {}
        lines.append(f"simulation: {'SUCCESS' if sim['success'] else 'FAILED'}, final state {sim['final_state']}; "
                     f"final image in goal node: {final.get('in_goal_node')}")
        if doc.get("closed_loop"):
            lines.append(f"closed loop: {doc['replans']} replan(s), observed nodes {doc['observed_nodes']}"
                         + (f"; stopped: {doc['stop_reason']}" if doc.get("stop_reason") else ""))
        for p in doc.get("perturbations", []):
            lines.append(f"  perturbation: the object in cell {p['from']} was moved to cell {p['to']}")
        lines.append(f"confidence {doc['confidence']['score']}")
        for n, tried in enumerate(doc["paths_tried"], 1):
            if not tried["ok"]:
                lines.append(f"  path {n} failed: {tried['why']}")
    else:
        lines.append("simulation: not run (--no-sim)")
    t = doc["timings"]
    lines.append("timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in t.items() if not k.startswith("execute_")))
    inside = (lambda name: str(Path(out) / name) if name else "none")      # plan.json names files in its folder
    lines.append(f"storyboard: {inside(doc['storyboard_file'])}; replay: {inside(doc['html_file'])}; "
                 f"trajectory for the {doc['robot']}: {inside(doc['trajectory_file'])}"
                 + (f" (+ {len(doc['ros2_files']) // 2} ROS 2 goal file(s) in ros2/)" if doc.get("ros2_files") else ""))
    lines += [f"note: {n}" for n in doc["notes"]]
    return "\n".join(lines)


def _plan_options(args, **where):
    """PlanOptions from the loop flags (PlanOptions.check says what is wrong, the flag is added to it)."""
    from pipeline.plan import PlanOptions
    from tamp.episode import Disturbances
    options = PlanOptions(closed_loop=args.closed_loop, max_replans=args.max_replans, save_repairs=args.save_repairs,
                          disturbances=Disturbances(args.perturb, args.perturb_max, args.slip),
                          html=not args.no_html, robot=args.robot, **where)
    options.check()
    return options


def _plan_exit(doc: dict) -> int:
    """3 when the plan was simulated and its verdict failed."""
    return verdict_exit_code(doc["verdict"] != "failed")


def _add_loop_flags(s) -> None:
    s.add_argument("--closed-loop", action="store_true",
                   help="re-observe after every action and replan when the world is not what the plan expected")
    s.add_argument("--perturb", type=float, default=0.0,
                   help="fault injection: after each action, with this probability someone moves an object")
    s.add_argument("--perturb-max", type=int, default=defaults.PERTURB_MAX,
                   help=f"at most this many perturbations an episode ({defaults.PERTURB_MAX})")
    s.add_argument("--slip", type=float, default=0.0, help="fault injection: probability that a grasp loses its object")
    s.add_argument("--max-replans", type=int, default=defaults.MAX_REPLANS, help=f"({defaults.MAX_REPLANS})")
    s.add_argument("--save-repairs", action="store_true",
                   help="save the edges that failed (with counts) beside the run, in RUN.repairs.json; later plans "
                        "avoid them")


def cmd_plan(args) -> None:
    from pipeline.plan import plan
    out = Path(args.out)
    options = _plan_options(args, task=args.task, run=args.run, out=out, sim=not args.no_sim, seed=args.seed)
    doc = plan(args.start, args.goal, options).as_dict()
    _emit(args, doc, _plan_summary(doc, out))
    return _plan_exit(doc)


def cmd_demo(args) -> None:
    from pipeline.demo import demo
    from scenes.rules import get_task
    get_task(args.task)
    doc = demo(args.task, args.seed, _plan_options(args, out=args.out))
    _emit(args, doc, f"demo: rendered {doc['demo']['start_png']} (state {doc['demo']['true_start']}) and "
                     f"{doc['demo']['goal_png']} (state {doc['demo']['true_goal']})\n" + _plan_summary(doc, args.out))
    return _plan_exit(doc)


def cmd_check_trajectory(args) -> None:
    from scenes.robots import get_robot
    from tamp.trajectory_check import check_file, report_table
    report = check_file(args.file, get_robot(args.robot))
    d = report.as_dict()
    ends = report.start_end
    human = [f"{args.file}: {report.motions} motion(s), {report.samples} samples at 1 kHz, checked against the "
             f"{args.robot}'s limits less libfranka's epsilon", report_table(report),
             f"start/end: |v| at most {ends['velocity_rad_s']:.3g} rad/s, |a| at most {ends['acceleration_rad_s2']:.3g} "
             f"rad/s^2; nearest position limit {report.min_position_margin_rad:.3f} rad away",
             *[f"VIOLATION: {p}" for p in report.problems[:20]],
             f"verdict: {'ok' if report.ok else 'FAILED'}"]
    _emit(args, d, "\n".join(human))
    return verdict_exit_code(report.ok)


def _add_robot_flag(s) -> None:
    from scenes.robots import DEFAULT_ROBOT, ROBOTS
    s.add_argument("--robot", choices=list(ROBOTS), default=DEFAULT_ROBOT,
                   help=f"the arm the trajectories are timed for, named for and checked against ({DEFAULT_ROBOT})")


# -- parser -------------------------------------------------------------------------
def _seed(value: str) -> int:
    """A seed: a whole number from 0 (numpy's generators take no negative seeds)."""
    seed = int(value)
    if seed < 0:
        raise ValueError(value)
    return seed


def _on_off(value: str) -> bool:
    if value not in ("on", "off"):
        raise ValueError(value)
    return value == "on"


def _training_help(name: str) -> str:
    ours, paper, what = defaults.TRAINING[name]
    text = f"{what}: {ours}" + ("" if paper is None or paper == ours else f" (paper: {paper})")
    return text.replace("%", "%%")      # argparse formats help with %



class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line and exit 2 like every other bad input."""

    def error(self, message):
        print(f"error: {self.prog}: {message}", file=sys.stderr)
        sys.exit(2)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="cli.py", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("tasks", help="the three tasks: states, transitions, cells, views")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_tasks)

    s = sub.add_parser("render", help="render one observation of a state to a PNG")
    s.add_argument("--task", required=True)
    s.add_argument("--state", required=True, help="a 0/1 string, one character a cell")
    s.add_argument("--view", help="camera (default: the task's first view)")
    s.add_argument("--seed", type=_seed, default=0, help="draws every task-irrelevant factor")
    s.add_argument("--distractors", type=int, default=0, help="shelf distractors that may appear (0-5)")
    s.add_argument("--size", type=int, default=defaults.IMAGE_PX, help=f"image side in pixels ({defaults.IMAGE_PX})")
    s.add_argument("--width", type=int, help="frame width in pixels (default: the height); the vertical field of "
                                             "view stays the view's, so a wider frame shows more at the sides")
    s.add_argument("--height", type=int, help="frame height in pixels (default: --size)")
    s.add_argument("--out", required=True, help="FILE.png")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_render)

    s = sub.add_parser("collect", help="collect a train + holdout dataset of image pairs")
    s.add_argument("--task", required=True)
    s.add_argument("--views", required=True, help="comma-separated views; each observation takes one at random")
    s.add_argument("--different-views", action="store_true", help="the two images of a tuple differ in view")
    s.add_argument("--pairs", type=int, default=defaults.PAIRS, help=f"training tuples ({defaults.PAIRS}, as the paper)")
    s.add_argument("--holdout", type=int, default=None,
                   help="holdout tuples (default as the paper: " + ", ".join(f"{n} {t}" for t, n in defaults.HOLDOUT.items()) + ")")
    s.add_argument("--val", type=int, default=0,
                   help="validation tuples, a split of their own (DIR/val): choose every setting on it, report on the holdout")
    s.add_argument("--distractors", type=int, default=0)
    s.add_argument("--seed", type=_seed, default=0)
    s.add_argument("--size", type=int, default=defaults.IMAGE_PX)
    s.add_argument("--workers", type=int, default=defaults.COLLECT_WORKERS, help="rendering processes, each with its own Drake world")
    s.add_argument("--resume", action="store_true", help="continue a stopped collection in --out")
    s.add_argument("--out", required=True, help="dataset folder (DIR/train, DIR/holdout)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_collect)

    s = sub.add_parser("train", help="train an encoder on a dataset; writes a run folder")
    s.add_argument("--data", required=True, help="dataset folder (DIR or DIR/train)")
    s.add_argument("--model", required=True, help="pca, ae, beta-vae, pc-ae, pc-vae, pc-siamese or ce-siamese")
    s.add_argument("--augment", type=int, default=0, help="n random dissimilar tuples per similar pair (paper: 1)")
    s.add_argument("--epochs", type=int, help=f"{_training_help('epochs_autoencoder')}; {_training_help('epochs_siamese')}")
    s.add_argument("--seed", type=_seed, default=0)
    s.add_argument("--device", default="auto", help="auto (CUDA when present), cpu or cuda")
    s.add_argument("--out", required=True, help="run folder to write")
    s.add_argument("--force", action="store_true", help="replace an existing run folder (only a run folder)")
    s.add_argument("--allow-incomplete", action="store_true",
                   help="train on a dataset whose collection stopped before the end")
    g = s.add_argument_group("hyperparameters (defaults and the paper's values: core/defaults.py)")
    for flag, name, kind in (("--latent-dim", "latent_dim", int), ("--image-size", "image_size", int),
                             ("--batch-size", "batch_size", int), ("--lr", "lr", float), ("--beta", "beta", float),
                             ("--alpha", "alpha", float), ("--gamma", "gamma", float), ("--d-m", "d_m_siamese", float),
                             ("--tau", "tau", float), ("--warmup", "warmup", float), ("--stages", "stages_box", int),
                             ("--base-channels", "base_channels", int), ("--channels", "channels", int),
                             ("--min-cluster-size", "min_cluster_size", int)):
        g.add_argument(flag, type=kind, help=_training_help(name))
    r = s.add_argument_group("the roadmap")
    r.add_argument("--min-samples", type=int, help="HDBSCAN min_samples (default: = the min cluster size)")
    r.add_argument("--cluster-selection", choices=("eom", "leaf", "records"),
                   help=_training_help("cluster_selection"))
    r.add_argument("--min-edge-support", type=int, help=_training_help("min_edge_support"))
    r.add_argument("--radius-scale", type=float, help=_training_help("radius_scale"))
    r.add_argument("--deterministic-actions", type=_on_off, metavar="on|off", help=_training_help("deterministic_actions"))
    g.add_argument("--record-labels", type=_on_off, metavar="on|off", help=_training_help("record_labels"))
    g.add_argument("--jitter", type=_on_off, metavar="on|off", help=_training_help("jitter"))
    g.add_argument("--occupancy-head", type=_on_off, metavar="on|off", help=_training_help("occupancy_head"))
    g.add_argument("--latent-relu", action="store_true", help="the paper's ReLU on the Siamese latent (off: it collapses NT-Xent)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_train)

    s = sub.add_parser("evaluate", help="the paper's clustering and planning metrics of a run on a holdout set")
    s.add_argument("--run", required=True)
    s.add_argument("--data", required=True, help="dataset folder (its --split is used) or one split's folder")
    s.add_argument("--split", default="holdout", choices=("train", "val", "holdout"),
                   help="which split of the dataset folder to measure on (holdout)")
    s.add_argument("--queries", type=int, default=defaults.QUERIES, help=f"random start/goal holdout pairs ({defaults.QUERIES}, as the paper)")
    s.add_argument("--tsne", help="FILE.png: 2-D t-SNE of the training encodings, coloured by true state")
    s.add_argument("--seed", type=_seed, default=0)
    s.add_argument("--reader", default="roadmap", choices=("roadmap", "head"),
                   help="a query image's node: its nearest (roadmap, the paper's), or as plan reads it, with the "
                        "run's occupancy head (head)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_evaluate)

    s = sub.add_parser("benchmark", help="the paper's table for one dataset family: collect, train all, evaluate")
    s.add_argument("--task", required=True)
    s.add_argument("--views", required=True)
    s.add_argument("--different-views", action="store_true")
    s.add_argument("--distractors", type=int, default=0)
    s.add_argument("--models", help="comma-separated (default: raw and all seven)")
    s.add_argument("--augment", type=int, default=0)
    s.add_argument("--pairs", type=int, default=defaults.PAIRS)
    s.add_argument("--holdout", type=int, default=None)
    s.add_argument("--epochs", type=int, default=None, help="override every model's epochs (default: each model's)")
    s.add_argument("--queries", type=int, default=defaults.QUERIES)
    s.add_argument("--seed", type=_seed, default=0)
    s.add_argument("--workers", type=int, default=defaults.BENCHMARK_WORKERS, help="parallel jobs without Ray, and collection workers")
    s.add_argument("--ray-address", help="an existing Ray cluster (needs pip install '.[cluster]')")
    s.add_argument("--out", default="benchmark_out")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_benchmark)

    s = sub.add_parser("grid", help="the paper's whole comparison: every family collected, every model trained "
                                    "and evaluated, one summary table (on Ray when --ray-address is given)")
    s.add_argument("--families", help="comma-separated: bm_t,bm_s,bm_st,bs_f,bs_d,sa_0d,sa_5d and each with _aug1 "
                                      "(default: all fourteen)")
    s.add_argument("--models", help="comma-separated (default: raw and all seven)")
    s.add_argument("--pairs", type=int, default=defaults.PAIRS, help="training tuples a family")
    s.add_argument("--holdout", type=int, default=None, help="holdout tuples (default: the task's, as the paper)")
    s.add_argument("--epochs", type=int, default=None, help="override every model's epochs (default: each model's)")
    s.add_argument("--queries", type=int, default=defaults.QUERIES)
    s.add_argument("--seed", type=_seed, default=0)
    s.add_argument("--workers", type=int, default=defaults.BENCHMARK_WORKERS, help="local processes without Ray")
    s.add_argument("--ray-address", help="a Ray cluster (HOST:PORT, ray://HOST:PORT, auto), or 'local' to start "
                                         "one on this machine; docs/cluster.md")
    s.add_argument("--cpus-per-job", type=int, default=1, help="CPUs (and torch threads) each training job declares")
    s.add_argument("--gpu", default="auto", choices=("auto", "off"),
                   help="auto: a network's job asks Ray for a GPU when the cluster has one")
    s.add_argument("--job-resources", help="custom Ray resources each training job asks for, NAME=AMOUNT,...")
    s.add_argument("--out", default="grid_out")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_grid)

    s = sub.add_parser("execute", help="lower and simulate given pick-and-place actions from a start state")
    s.add_argument("--task", required=True)
    s.add_argument("--start-state", required=True, help="e.g. 110100100")
    s.add_argument("--actions", required=True, help="PICK-PLACE cell pairs in order, e.g. 3-4,0-1")
    s.add_argument("--out", default="execute_out", help="folder for trajectory.json/.csv and replay.html")
    s.add_argument("--no-html", action="store_true", help="skip the meshcat replay")
    s.add_argument("--fault", choices=FAULTS, default="none",
                   help="inject a fault into the simulation (the verdict must catch it)")
    _add_robot_flag(s)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_execute)

    s = sub.add_parser("plan", help="from a start and a goal image to a simulated, verified execution")
    s.add_argument("--start", required=True, help="start image (PNG or JPEG)")
    s.add_argument("--goal", required=True, help="goal image (PNG or JPEG)")
    s.add_argument("--task", help="use the shipped default model of this task")
    s.add_argument("--run", help="use this run folder (from train)")
    s.add_argument("--out", default="plan_out", help="folder for plan.json, trajectories, replay, storyboard")
    s.add_argument("--no-sim", action="store_true", help="stop after the roadmap (no lowering, no simulation)")
    s.add_argument("--no-html", action="store_true", help="skip the meshcat replay")
    s.add_argument("--seed", type=_seed, default=0, help="seeds the camera of the checks and the injected faults")
    _add_loop_flags(s)
    _add_robot_flag(s)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_plan)

    s = sub.add_parser("demo", help="render a random start and goal, plan and execute on the shipped default")
    s.add_argument("--task", default="box_manipulation")
    s.add_argument("--seed", type=_seed, default=0)
    s.add_argument("--out", default="demo_out")
    s.add_argument("--no-html", action="store_true", help="skip the meshcat replay")
    _add_loop_flags(s)
    _add_robot_flag(s)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_demo)

    s = sub.add_parser("check-trajectory", help="replay an exported trajectory at 1 kHz against a robot's limits "
                                                "(libfranka's rules); exit 3 when one is broken")
    s.add_argument("file", help="trajectory.json, or ros2/action_NN.yaml|.json of a plan or execution")
    _add_robot_flag(s)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_check_trajectory)
    return p


def _flag_of(parser: argparse.ArgumentParser, command: str, field: str | None) -> str | None:
    """The command-line flag of a setting (`BadInput.field`), so that an error names what to change."""
    if field is None:
        return None
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[command]
    return next((a.option_strings[0] for a in sub._actions if a.dest == field and a.option_strings), None)


def _uses_drake(args) -> bool:
    """Whether the command may load Drake (~0.1 s): a plan without simulation and the checker do not."""
    return not (args.command == "check-trajectory" or (args.command == "plan" and args.no_sim))


def _simulates(args) -> bool:
    """Whether the command runs the physics, which mimalloc makes 1.11-1.15x faster; the restart costs the others
    ~0.09 s (`plan --no-sim` 0.42 -> 0.51 s), so they stay on glibc's malloc."""
    return args.command in ("execute", "demo") or (args.command == "plan" and not args.no_sim)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv: list[str] | None = None, *, restart_on_mimalloc: bool = False) -> int:
    """`restart_on_mimalloc`: as the process's entry point, start again on mimalloc before a command that
    simulates (core/allocator.py; the restart repeats the interpreter's start and the parsing, nothing heavier)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as done:              # --help (0) or a usage error, already said in one line (2)
        return int(done.code or 0)
    if restart_on_mimalloc and _simulates(args):
        from core.allocator import use_mimalloc
        use_mimalloc()
    if _uses_drake(args):
        import logging
        import pydrake.common  # noqa: F401  (sets up Drake's "drake" Python logger first)
        logging.getLogger("drake").setLevel(logging.WARNING)   # its INFO lines (meshcat port, contexts) are noise here
    signal.signal(signal.SIGTERM, _interrupt)   # a kill stops as cleanly as Ctrl-C
    # After Ctrl-C stops worker processes, multiprocessing's resource tracker cleans their semaphores up and
    # warns about each; the tracker inherits this filter, so "interrupted" stays the one line said.
    os.environ.setdefault("PYTHONWARNINGS", "ignore:resource_tracker:UserWarning")
    status = _status_timer(args)
    try:
        try:
            return args.func(args) or exit_code(None)
        finally:
            status.cancel()         # before anything below is said: no status line after the outcome
    except BadInput as e:           # bad input or a refusal, from any layer
        flag = _flag_of(parser, args.command, e.field)
        print(f"error: {e}" + (f" ({flag})" if flag and flag not in str(e) else ""), file=sys.stderr)
        return exit_code(e)
    except KeyboardInterrupt as e:
        print("\ninterrupted", file=sys.stderr)      # on a line of its own, after a progress bar
        return exit_code(e)
    except Exception as e:  # an internal failure: one line, the traceback on request
        if os.environ.get("VTP_DEBUG"):
            raise
        if isinstance(e, MemoryError):      # settings bigger than this machine: say so, exit 2
            print(f"error: out of memory ({e}): choose smaller settings", file=sys.stderr)
            return exit_code(e)
        if is_path_error(e):    # a path the system will not use (too long, no permission, disk full): exit 2
            where = f"{str(e.filename)[:120]}: " if e.filename else ""
            print(f"error: cannot use {where}{e.strerror or e}", file=sys.stderr)
            return exit_code(e)
        print(f"internal error: {type(e).__name__}: {e} (set VTP_DEBUG=1 for the traceback)", file=sys.stderr)
        return exit_code(e)


if __name__ == "__main__":
    code = main(restart_on_mimalloc=True)
    # Every file is closed by now (each written to a temporary file and renamed).  Run the exit handlers (Ray's
    # shutdown among them) and leave without the interpreter's teardown: it freed Drake's worlds and renderers
    # object by object, ~0.17 s of a simulated plan (0.05-0.06 s from main's return to the process's end without
    # it, 0.20-0.27 s with it), and OMPL's nanobind bindings report reference "leaks" in it.
    sys.stdout.flush()
    sys.stderr.flush()
    atexit._run_exitfuncs()
    os._exit(code)
