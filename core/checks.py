"""The one validation layer: small checks that every command and every config's `check()` uses.

Each raises `BadInput` in plain words with the setting's name (`field`), before any work starts;
the command line adds the flag of that setting to the message.
"""
from __future__ import annotations

import math
from pathlib import Path

from core.errors import BadInput


def whole_at_least(value, low: int, field: str, what: str) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise BadInput(f"the {what} must be a whole number of at least {low}, not {value}", field)


def whole_between(value, low: int, high: int, field: str, what: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise BadInput(f"the {what} must be a whole number from {low} to {high}, not {value}", field)


def positive(value, field: str, what: str) -> None:
    if value is None:
        return
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise BadInput(f"the {what} must be a positive number, not {value}", field)


def non_negative(value, field: str, what: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise BadInput(f"the {what} must be a number of 0 or more, not {value}", field)


def between(value, low: float, high: float, field: str, what: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and low <= value <= high):
        raise BadInput(f"the {what} must be between {low} and {high}, not {value}", field)


def one_of(value, choices, field: str, what: str) -> None:
    if value not in choices:
        raise BadInput(f"unknown {what} {value!r}; choose one of: {', '.join(map(str, choices))}", field)


def output_file(path: str | Path, suffixes: tuple, field: str, what: str) -> Path:
    """A file we are about to write: the right ending, a folder that exists and takes it, and no file of
    anyone else's in its place (one of ours, marked by `core.files.MADE_BY`, is replaced)."""
    from core.artefacts import check_writable
    from core.files import made_by_us
    path = Path(path)
    if path.suffix.lower() not in suffixes:
        raise BadInput(f"the {what} {path} must end in {' or '.join(suffixes)}", field)
    if path.is_dir():
        raise BadInput(f"the {what} {path} is a folder, not a file", field)
    if not path.parent.is_dir():
        raise BadInput(f"the folder {path.parent} for the {what} does not exist", field)
    if path.exists() and not made_by_us(path):
        raise BadInput(f"the {what} {path} exists and is not a file this tool wrote: it is left as it is; "
                       f"choose another name", field)
    check_writable(path.parent, what)
    return path


def workers(value, field: str = "workers") -> None:
    """Worker processes: at least 1, and not more than the machine can hold (each one loads its own world or
    model, about 120 MB: thousands would exhaust the memory before the first result)."""
    import os
    limit = min(64, 4 * (os.cpu_count() or 1))
    whole_between(value, 1, limit, field, f"number of worker processes (this machine: at most {limit})")
