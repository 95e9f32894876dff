"""Run this process on mimalloc (the `cmeel-mimalloc` wheel) instead of glibc's malloc, where it is installed.

Drake's contact solver makes and frees small buffers at every physics step: malloc and free were ~20 % of a
shelf action's native samples (py-spy).  Preloaded, mimalloc gives the same physics, bit for bit, 1.11-1.15x
faster on fresh seed 19 (benchmarks/results/simulation_mimalloc_seed19.md).  An allocator is chosen before a
process starts, so an entry point calls `use_mimalloc()` before its heavy imports (cli.py: after parsing, and only
for a command that simulates) and the process starts again with it preloaded (`os.execv`: the same pid,
arguments and open files).  The children it starts get the environment as it was.

    VISUAL_TAMP_ALLOCATOR=system   keeps glibc's malloc (for comparisons, or where mimalloc misbehaves)
"""
from __future__ import annotations

import os
import sys

LIBRARY = os.path.join("cmeel.prefix", "lib", "libmimalloc.so.3")
CHOICE_ENV = "VISUAL_TAMP_ALLOCATOR"            # "system": do not preload
_RESTARTED_ENV = "_VISUAL_TAMP_PRELOADED"      # set for the restarted process only: restart once, never loop


def mimalloc_library() -> str | None:
    """The installed libmimalloc, or None (not Linux, or the wheel is not installed)."""
    if not sys.platform.startswith("linux"):
        return None
    for entry in sys.path:
        path = os.path.join(entry, LIBRARY)
        if entry and os.path.isfile(path):
            return path
    return None


def running_on(library: str) -> bool:
    """Whether `library` is mapped into this process."""
    try:
        with open("/proc/self/maps") as maps:
            return os.path.basename(library) in maps.read()
    except OSError:
        return False


def use_mimalloc() -> None:
    """Start this process again with mimalloc preloaded, unless it runs on it already, the user chose the
    system allocator, or mimalloc is not installed.  Returns only when no restart happens."""
    restarted = os.environ.pop(_RESTARTED_ENV, None)
    if restarted is not None:                   # the restarted process: the children start as the parent did
        _restore_preload(restarted)
        return
    library = mimalloc_library()
    if library is None or os.environ.get(CHOICE_ENV, "").lower() == "system" or running_on(library):
        return
    before = os.environ.get("LD_PRELOAD")
    env = dict(os.environ, LD_PRELOAD=f"{library} {before}" if before else library,
               **{_RESTARTED_ENV: "" if before is None else before})
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        os.execve(sys.executable, [sys.executable, *sys.orig_argv[1:]], env)     # with the interpreter's options
    except OSError:                             # cannot start again: run on as we are
        return


def _restore_preload(before: str) -> None:
    if before:
        os.environ["LD_PRELOAD"] = before
    else:
        os.environ.pop("LD_PRELOAD", None)
