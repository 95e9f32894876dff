"""Worker processes: work handed to another core without sharing this process's GIL."""
from __future__ import annotations


def ignore_ctrl_c() -> None:
    """In a worker: Ctrl-C reaches the whole process group; only the parent answers it."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def one_worker(start_method: str):
    """A ProcessPoolExecutor of one worker started by `start_method`, or None where the platform lacks it.

    "fork" copies this process (cheap to start; for work that touches no threads' state, such as formatting
    numbers); "spawn" starts a fresh interpreter (for work that builds its own renderers)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    if start_method not in multiprocessing.get_all_start_methods():
        return None
    return ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context(start_method),
                               initializer=ignore_ctrl_c)
