"""Entry points restart once on mimalloc; the restarted process keeps its arguments, options and children's
environment, and VISUAL_TAMP_ALLOCATOR=system keeps glibc's malloc."""
import json
import os
import subprocess
import sys
from pathlib import Path

from core.allocator import CHOICE_ENV, mimalloc_library

ROOT = Path(__file__).resolve().parents[1]
PROBE = ("import os, sys; from core.allocator import use_mimalloc; use_mimalloc(); import json; "
         "print(json.dumps({'argv': sys.argv, 'utf8': sys.flags.utf8_mode, 'pid': os.getpid(), "
         "'mapped': 'libmimalloc' in open('/proc/self/maps').read(), 'preload': os.environ.get('LD_PRELOAD')}))")


def _environment(**env) -> dict:
    """This environment without a preload or an allocator choice of its own, plus `env`."""
    return {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", CHOICE_ENV)} | env


def _probe(*args, **env) -> dict:
    done = subprocess.run([sys.executable, "-X", "utf8", "-c", PROBE, *args], capture_output=True, text=True,
                          cwd=ROOT, env=_environment(**env), check=True)
    return json.loads(done.stdout)


def test_mimalloc_is_installed_with_the_project():
    assert mimalloc_library() is not None and Path(mimalloc_library()).is_file()


def test_the_restarted_process_runs_on_mimalloc_with_its_arguments_and_options():
    seen = _probe("a", "b c")
    assert seen["mapped"]
    assert seen["argv"] == ["-c", "a", "b c"] and seen["utf8"] == 1
    assert seen["preload"] is None          # its children start on the allocator the parent was started with


def test_a_preload_the_user_set_is_kept_and_handed_on():
    seen = _probe(LD_PRELOAD="libm.so.6")
    assert seen["mapped"] and seen["preload"] == "libm.so.6"


def test_the_system_allocator_on_request():
    seen = _probe(**{CHOICE_ENV: "system"})
    assert not seen["mapped"] and seen["preload"] is None


def _cli(*args, **env) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "cli.py", *args], capture_output=True, text=True, cwd=ROOT,
                          env=_environment(MIMALLOC_VERBOSE="1", **env))


def test_cli_restarts_on_mimalloc_only_for_a_command_that_simulates():
    # a bad start state is refused after the restart, at once: the restart happened or not by then
    bad = ("execute", "--task", "box_manipulation", "--start-state", "12", "--actions", "0-1")
    on, off = _cli(*bad), _cli(*bad, **{CHOICE_ENV: "system"})
    assert on.returncode == off.returncode == 2
    assert "mimalloc" in on.stderr and "mimalloc" not in off.stderr
    assert on.stderr.strip().splitlines()[-1] == off.stderr.strip().splitlines()[-1]    # the same one-line refusal
    images = ("plan", "--start", "missing.png", "--goal", "missing.png")
    simulated, roadmap_only = _cli(*images), _cli(*images, "--no-sim")
    assert simulated.returncode == roadmap_only.returncode == 2
    assert "mimalloc" in simulated.stderr and "mimalloc" not in roadmap_only.stderr
    listed = _cli("tasks", "--json")        # nothing to simulate: no restart
    assert listed.returncode == 0 and "mimalloc" not in listed.stderr and json.loads(listed.stdout)
