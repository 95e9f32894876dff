"""Hostile and careless input, randomised from a seed: every command must refuse it cleanly or do it right.

Four classes of case, drawn at random:
  args      one argument of a valid command line of any command mutated (negative, huge, nan, text, empty,
            a missing path, a file for a folder, the user's own folder or file as the output, an output
            inside the input): exit 0/2/3 only, a refusal in one line, the user's files untouched;
  artefact  a file of a run or a dataset truncated, flipped, deleted, replaced or turned into a pickle,
            then used (plan, evaluate, train): exit 2 naming the file;
  image     a rendered start image made hostile (greyscale, red and blue swapped, hue turned 30 degrees,
            inverted, a channel dropped) or broken (truncated, text, empty, 1 px, RGBA, 16-bit, JPEG,
            palette), planned with the shipped defaults: refused (exit 2), or planned right by the rules
            from the true states that only this script holds; never a plan to the wrong state;
  interrupt `collect --workers 2` or `benchmark --workers 2` stopped by SIGINT (to the process group, as
            Ctrl-C) or SIGTERM mid-way: exit 130 and one line.

Cases run in this process through `cli.main` (the interrupts in a child process).  Prints the counts by
class and outcome, and every bad case (a traceback, exit 1, a refusal of more than one line, lost user
data, a wrong plan).

    .venv/bin/python benchmarks/hostile_inputs.py [--cases 500] [--seed 0]
"""
from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import cli                                           # noqa: E402
from scenes.images import write_png                  # noqa: E402
from scenes.observe import Renderer, render_seeded   # noqa: E402
from scenes.rules import TASKS, get_task, reaches   # noqa: E402

BAD_NUMBERS = ["-1", "-5", "0", "nan", "inf", "-inf", "1e12", "99999999", "abc", "", "0.5", "1e-300", "3.7"]


# -- running one command line ---------------------------------------------------------
CASE_LIMIT_S = 30       # a valid command with a big setting (collect --pairs 100000) works for minutes: stop it
LONG = -1               # the "exit code" of a command stopped at the case limit


class CaseLimit(BaseException):
    """Raised by SIGALRM at the case limit; not an Exception, so `cli.main` does not catch it."""


def _alarm(signum, frame):
    raise CaseLimit


def run(argv: list[str], limit_s: int = CASE_LIMIT_S) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    signal.signal(signal.SIGALRM, _alarm)
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        signal.alarm(limit_s)
        try:
            code = cli.main([str(a) for a in argv])
        except CaseLimit:
            code = LONG
        except SystemExit as e:             # never expected: main returns codes
            code = int(e.code or 0) + 1000
        except BaseException as e:          # noqa: BLE001 - a crash through main is what we look for
            err.write(f"Traceback (escaped main): {type(e).__name__}: {e}\n")
            code = 1001
        finally:
            signal.alarm(0)
    return code, out.getvalue(), err.getvalue()


def said(stderr: str) -> list[str]:
    """What a command said on stderr, without its progress (status lines end in ' ...'; tqdm bars)."""
    lines = []
    for line in stderr.replace("\r", "\n").splitlines():
        s = line.strip()
        if s and not s.endswith(" ...") and "it/s]" not in s and "img/s]" not in s and "%|" not in s \
                and "s/it]" not in s and "epoch/s]" not in s and "job/s]" not in s:
            lines.append(s)
    return lines


def digest(path: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(Path(path).rglob("*")) if Path(path).is_dir() else [Path(path)]:
        if f.is_file():
            h.update(str(f.relative_to(path) if Path(path).is_dir() else f.name).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def judge_exit(code: int, stderr: str, allowed=(0, 2, 3)) -> str:
    if "Traceback" in stderr:
        return "traceback"
    if code == LONG:
        return "valid, still working at the case limit" if 0 in allowed else "hung"
    if code == 1:
        return "exit 1"
    if code not in allowed:
        return f"exit {code}"
    if code == 2:
        lines = said(stderr)
        errors = [l for l in lines if l.startswith("error:")]
        if len(errors) != 1:
            return "refusal not in one line"
        return "refused (2)"
    return f"ran ({code})"


# -- the world the cases use ------------------------------------------------------------
class Fixture:
    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.data = tmp / "data"
        self.run = tmp / "run"
        code, _, err = run(["collect", "--task", "box_manipulation", "--views", "top", "--pairs", 40,
                            "--holdout", 10, "--size", 64, "--seed", 3, "--out", self.data], limit_s=600)
        assert code == 0, err
        code, _, err = run(["train", "--data", self.data, "--model", "pca", "--image-size", 32, "--out", self.run],
                           limit_s=600)
        assert code == 0, err
        self.user_dir = tmp / "my_thesis"
        self.user_dir.mkdir()
        (self.user_dir / "thesis.tex").write_text("years of work")
        self.user_file = tmp / "notes.txt"
        self.user_file.write_text("keep me")
        self.readonly = tmp / "readonly"
        self.readonly.mkdir()
        os.chmod(self.readonly, 0o555)
        self.renderers = {}
        self.start, self.goal = self.image(np.random.default_rng(1), "box_manipulation")[:2]
        self.protected = {p: digest(p) for p in (self.user_dir, self.user_file, self.data, self.run)}

    def image(self, rng, task: str):
        """A start and a goal PNG of two random distinct states (pixels only), and those states."""
        renderer = self.renderers.setdefault(task, Renderer(task))
        rules = get_task(task)
        states = rules.states()
        a, b = rng.choice(len(states), 2, replace=False)
        paths = []
        for k, state in enumerate((states[a], states[b])):
            view = rules.views[rng.integers(len(rules.views))]
            rgb, _ = render_seeded(renderer, state, view, int(rng.integers(1 << 30)),
                                   5 if task == "shelf_arrangement" else 0)
            path = self.tmp / f"{task}_{k}_{rng.integers(1 << 30)}.png"
            write_png(path, rgb)
            paths.append(path)
        return paths[0], paths[1], states[a], states[b]

    def lost(self) -> list[str]:
        return [str(p) for p, d in self.protected.items() if not p.exists() or digest(p) != d]


# -- class 1: fuzzed arguments ----------------------------------------------------------
def baselines(fx: Fixture, out: Path) -> dict:
    """A valid, quick command line of every command; the last flag of each is --out where it has one."""
    return {
        "tasks": [],
        "render": ["--task", "box_stacking", "--state", "110100100", "--seed", "1", "--size", "64", "--out",
                   out.with_suffix(".png")],
        "collect": ["--task", "box_manipulation", "--views", "top", "--pairs", "3", "--holdout", "1", "--size", "64",
                    "--workers", "1", "--seed", "0", "--out", out],
        "train": ["--data", fx.data, "--model", "pca", "--image-size", "32", "--epochs", "1", "--seed", "0",
                  "--out", out],
        "evaluate": ["--run", fx.run, "--data", fx.data, "--queries", "5", "--seed", "0"],
        "benchmark": ["--task", "box_manipulation", "--views", "top", "--pairs", "12", "--holdout", "4", "--models",
                      "pca", "--queries", "5", "--workers", "1", "--seed", "0", "--out", out],
        "execute": ["--task", "box_manipulation", "--start-state", "110100100", "--actions", "1-2", "--no-html",
                    "--out", out],
        "plan": ["--start", fx.start, "--goal", fx.goal, "--no-sim", "--no-html", "--seed", "0", "--out", out],
    }


def mutate(argv: list, fx: Fixture, rng) -> tuple[list, str]:
    argv = list(argv)
    choice = rng.integers(6)
    flags = [k for k, a in enumerate(argv) if isinstance(a, str) and a.startswith("--")]
    if choice == 0 or not flags:
        argv += [rng.choice(["--bogus", "--seed", "-x", "--json", "--out"])]
        return argv, f"extra {argv[-1]}"
    k = int(rng.choice(flags))
    takes_value = k + 1 < len(argv) and not (isinstance(argv[k + 1], str) and argv[k + 1].startswith("--"))
    if not takes_value:
        del argv[k]
        return argv, f"dropped {argv[k - 1] if k else ''}"
    flag = argv[k]
    if choice == 1:
        argv[k + 1] = rng.choice(BAD_NUMBERS)
    elif choice == 2 and flag in ("--out", "--data", "--run", "--start", "--goal"):
        argv[k + 1] = rng.choice([fx.user_dir, fx.user_file, fx.data, fx.data / "train", fx.run,
                                  fx.readonly / "x", fx.tmp / "missing" / "deeper", "/", fx.user_dir / "thesis.tex"])
    elif choice == 3:
        argv[k + 1] = rng.choice(["", " ", "-", "ünïcode", "a,b,,c", "../../../etc", "x" * 300, "0-0", "9-9,1"])
    elif choice == 4:
        del argv[k:k + 2]
    else:
        argv[k + 1] = str(rng.choice(["-3", "100000", "1e400", "0x10", "1_000", "+2"]))
    return argv, f"{flag} {argv[k + 1] if k + 1 < len(argv) else '(removed)'}"


def case_args(fx: Fixture, rng, n: int) -> dict:
    out = fx.tmp / f"out{n}"
    lines = baselines(fx, out)
    command = str(rng.choice(sorted(lines)))
    argv, what = mutate(lines[command], fx, rng)
    code, _, err = run([command, *argv])
    verdict = judge_exit(code, err)
    lost = fx.lost()
    if lost:
        verdict = "USER DATA LOST"
        for p in lost:          # put it back for the next cases
            fx.protected.pop(Path(p), None)
    return {"class": "args", "case": f"{command} {what}", "outcome": verdict, "err": said(err)[-1:] if err else []}


# -- class 2: corrupted artefacts -------------------------------------------------------
def corrupt(path: Path, rng) -> str:
    kind = int(rng.integers(6))
    blob = path.read_bytes()
    if kind == 0:
        path.write_bytes(blob[: len(blob) // 2])
        return "truncated"
    if kind == 1 and blob:
        b = bytearray(blob)
        b[int(rng.integers(len(b)))] ^= 0xFF
        path.write_bytes(bytes(b))
        return "one byte flipped"
    if kind == 2:
        path.unlink()
        return "deleted"
    if kind == 3:
        path.write_text("{ not json")
        return "garbage"
    if kind == 4:
        import pickle
        path.write_bytes(pickle.dumps({"weights": [1, 2, 3]}))
        return "a pickle"
    path.write_bytes(b"")
    return "emptied"


def case_artefact(fx: Fixture, rng, n: int) -> dict:
    target = fx.tmp / f"artefact{n}"
    if rng.random() < 0.5:
        shutil.copytree(fx.run, target)
        files = [p for p in sorted(target.rglob("*")) if p.is_file()]
        victim = files[int(rng.integers(len(files)))]
        how = corrupt(victim, rng)
        if rng.random() < 0.5:
            argv = ["plan", "--run", target, "--start", fx.start, "--goal", fx.goal, "--no-sim", "--out",
                    fx.tmp / f"p{n}"]
        else:
            argv = ["evaluate", "--run", target, "--data", fx.data, "--queries", "5"]
    else:
        shutil.copytree(fx.data, target)
        files = [p for p in sorted(target.rglob("*")) if p.is_file() and p.name != ".collect.lock"]
        victim = files[int(rng.integers(len(files)))]
        how = corrupt(victim, rng)
        if rng.random() < 0.5:
            argv = ["train", "--data", target, "--model", "pca", "--image-size", "32", "--out", fx.tmp / f"r{n}"]
        else:
            argv = ["evaluate", "--run", fx.run, "--data", target, "--queries", "5"]
    code, _, err = run(argv)
    verdict = judge_exit(code, err, allowed=(2,))
    name = victim.name
    if verdict == "refused (2)" and name not in err and victim.parent.name not in err:
        verdict = "refused, file not named"
    shutil.rmtree(target, ignore_errors=True)
    return {"class": "artefact", "case": f"{argv[0]}: {victim.relative_to(target)} {how}", "outcome": verdict,
            "err": said(err)[-1:]}


# -- class 3: hostile images -------------------------------------------------------------
def _hue(rgb, degrees):
    import cv2
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    hsv[:, :, 0] = (hsv[:, :, 0].astype(int) + degrees // 2) % 180
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


HOSTILE = {             # the scene is there, its colours are not the camera's: refuse, or plan right
    "greyscale": lambda x: np.repeat((x @ [0.299, 0.587, 0.114]).astype(np.uint8)[:, :, None], 3, 2),
    "red-blue swapped": lambda x: np.ascontiguousarray(x[:, :, ::-1]),
    "hue +30": lambda x: _hue(x, 30),
    "hue -30": lambda x: _hue(x, -30),
    "inverted": lambda x: 255 - x,
    "green dropped": lambda x: x * np.array([1, 0, 1], np.uint8),
}


def _save(path: Path, kind: str, rgb: np.ndarray) -> None:
    from PIL import Image
    im = Image.fromarray(rgb)
    if kind == "truncated":
        write_png(path, rgb)
        path.write_bytes(path.read_bytes()[:-500])
    elif kind == "text file":
        path.write_text("hello, I am not an image")
    elif kind == "empty file":
        path.write_bytes(b"")
    elif kind == "1 px":
        im.resize((1, 1)).save(path)
    elif kind == "RGBA":
        im.convert("RGBA").save(path)
    elif kind == "16-bit grey":
        Image.fromarray((rgb.mean(2) * 257).astype(np.uint16)).save(path)
    elif kind == "JPEG 70":
        im.save(path, format="JPEG", quality=70)
    elif kind == "palette":
        im.convert("P").save(path, format="PNG")
    elif kind == "640x480 stretched":
        im.resize((640, 480)).save(path)
    else:
        write_png(path, HOSTILE[kind](rgb))


BROKEN = ("truncated", "text file", "empty file", "1 px")
CAMERA = ("RGBA", "16-bit grey", "JPEG 70", "palette", "640x480 stretched")


def case_image(fx: Fixture, rng, n: int) -> dict:
    from scenes.images import read_rgb
    task = str(rng.choice(list(TASKS)))
    start, goal, s_true, g_true = fx.image(rng, task)
    kind = str(rng.choice(list(HOSTILE) + list(BROKEN) + list(CAMERA)))
    role = "start" if rng.random() < 0.5 else "goal"
    victim = fx.tmp / f"hostile{n}.{'jpg' if kind == 'JPEG 70' else 'png'}"
    _save(victim, kind, read_rgb(start if role == "start" else goal))
    pair = (victim, goal) if role == "start" else (start, victim)
    out = fx.tmp / f"plan{n}"
    code, stdout, err = run(["plan", "--start", pair[0], "--goal", pair[1], "--no-sim", "--no-html", "--json",
                             "--out", out])
    verdict = judge_exit(code, err, allowed=(0, 2))
    if code == 0:
        doc = json.loads(stdout)
        right = doc["task"] == task and reaches(task, s_true, g_true, doc["actions"])
        verdict = "planned right" if right else "WRONG PLAN"
    label = "broken file" if kind in BROKEN else "camera" if kind in CAMERA else "hostile colours"
    for p in (start, goal, victim):
        p.unlink(missing_ok=True)
    shutil.rmtree(out, ignore_errors=True)
    return {"class": f"image: {label}", "case": f"{task} {role} {kind}", "outcome": verdict, "err": said(err)[-1:]}


# -- class 4: interrupts ----------------------------------------------------------------
def case_interrupt(fx: Fixture, rng, n: int) -> dict:
    sig = signal.SIGINT if rng.random() < 0.5 else signal.SIGTERM
    out = fx.tmp / f"interrupted{n}"
    if rng.random() < 0.5:      # while rendering with two workers
        after = float(rng.uniform(1.0, 4.0))
        argv = ["collect", "--task", "box_stacking", "--views", "front", "--pairs", "3000", "--holdout", "10",
                "--workers", "2", "--out", str(out)]
    else:                       # while training two models in two worker processes
        after = float(rng.uniform(8.0, 20.0))
        argv = ["benchmark", "--task", "box_manipulation", "--views", "top", "--pairs", "200", "--holdout", "20",
                "--models", "pca,ae", "--epochs", "50", "--workers", "2", "--out", str(out)]
    proc = subprocess.Popen([sys.executable, str(ROOT / "cli.py"), *argv],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=fx.tmp,
                            start_new_session=True)
    time.sleep(after)
    os.killpg(proc.pid, sig) if sig == signal.SIGINT else proc.send_signal(sig)   # Ctrl-C reaches the group
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        return {"class": "interrupt", "case": f"{argv[0]} {sig.name} after {after:.1f} s", "outcome": "hung",
                "err": []}
    lines = said(err)
    if "Traceback" in err:
        verdict = "traceback"
    elif proc.returncode == 130 and lines == ["interrupted"]:
        verdict = "stopped (130), one line"
    elif proc.returncode == 0:
        verdict = "finished before the signal"
    else:
        verdict = f"exit {proc.returncode}, {len(lines)} lines"
    shutil.rmtree(out, ignore_errors=True)
    return {"class": "interrupt", "case": f"{argv[0]} {sig.name} after {after:.1f} s", "outcome": verdict,
            "err": lines[-2:]}


GOOD = {"refused (2)", "ran (0)", "ran (3)", "valid, still working at the case limit", "planned right",
        "stopped (130), one line", "finished before the signal"}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=500)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--interrupts", type=int, default=6, help="of the cases, this many interrupts (child processes)")
    p.add_argument("--log", help="append each case and its outcome to this file as it runs")
    args = p.parse_args()
    from tqdm import tqdm
    rng = np.random.default_rng(args.seed)
    results = []
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        fx = Fixture(Path(tmp))
        os.chdir(tmp)           # a fuzzed relative --out ("abc", "-1") lands in the scratch folder, not the repository
        kinds = ["interrupt"] * args.interrupts + list(rng.choice(["args", "artefact", "image"],
                                                                  size=args.cases - args.interrupts,
                                                                  p=[0.45, 0.2, 0.35]))
        rng.shuffle(kinds)
        bar = tqdm(kinds, desc="hostile cases", unit="case", file=sys.stderr)
        log = open(args.log, "a") if args.log else None
        for n, kind in enumerate(bar):
            if log:
                log.write(f"{n} {kind} ...\n")
                log.flush()
            case = {"args": case_args, "artefact": case_artefact, "image": case_image,
                    "interrupt": case_interrupt}[kind](fx, rng, n)
            results.append(case)
            if log:
                log.write(f"{n} {case['case']} -> {case['outcome']}\n")
                log.flush()
            bar.set_postfix(bad=sum(r["outcome"] not in GOOD for r in results), refresh=False)
        os.chmod(fx.readonly, 0o755)
    table = Counter((r["class"], r["outcome"]) for r in results)
    print(f"{len(results)} cases from seed {args.seed} in {time.perf_counter() - t0:.0f} s\n")
    print("| class | outcome | cases |")
    print("|---|---|---|")
    for (cls, outcome), count in sorted(table.items()):
        print(f"| {cls} | {outcome}{'' if outcome in GOOD else ' (BAD)'} | {count} |")
    bad = [r for r in results if r["outcome"] not in GOOD]
    print(f"\nbad cases: {len(bad)}")
    for r in bad[:40]:
        print(f"  {r['class']}: {r['case']} -> {r['outcome']} {r['err']}")
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    os._exit(code)
