"""Typed errors and the one table that maps outcomes to exit codes.

Library code raises these with messages in plain words (no CLI flags) and
the name of the setting at fault; `cli.py` turns them into one line on
stderr that names the flag too, and the exit code below.
"""
from __future__ import annotations

import errno

EXIT_CODES = {
    "success": 0,
    "internal_error": 1,      # a bug or an environment failure: one line, the traceback with VTP_DEBUG=1
    "bad_input": 2,           # bad input or a refusal: one line saying what is wrong
    "failed_verdict": 3,      # a plan or execution that ran and failed its verdict (its files are written)
    "interrupted": 130,       # Ctrl-C or SIGTERM
}


class BadInput(ValueError):
    """Something the user gave or asked for that cannot be used (exit 2).

    `field`: the setting at fault (a config field, e.g. "lr"), so that the command line can name its flag.
    """

    def __init__(self, message: str, field: str | None = None):
        super().__init__(message)
        self.field = field


class Refused(BadInput):
    """An input the planner will not act on (exit 2): an unknown scene, an unreachable goal."""


# A path the user gave that the system will not use (too long, no permission, a full or read-only disk, a
# file where a folder should be): bad input, not a bug, wherever it is met.
PATH_ERRNOS = {errno.ENAMETOOLONG, errno.ENOENT, errno.ENOTDIR, errno.EISDIR, errno.EACCES, errno.EPERM,
               errno.EROFS, errno.ENOSPC, errno.EDQUOT, errno.ELOOP, errno.EEXIST}


def is_path_error(error: BaseException) -> bool:
    return isinstance(error, OSError) and error.errno in PATH_ERRNOS


def exit_code(error: BaseException | None) -> int:
    """The exit code of a command that ended with `error` (None: it finished)."""
    if error is None:
        return EXIT_CODES["success"]
    if isinstance(error, KeyboardInterrupt):
        return EXIT_CODES["interrupted"]
    if isinstance(error, BadInput) or is_path_error(error) or isinstance(error, MemoryError):
        return EXIT_CODES["bad_input"]
    return EXIT_CODES["internal_error"]


def verdict_exit_code(success: bool) -> int:
    """A command that ran to its verdict: 0 when it holds, 3 when it fails."""
    return EXIT_CODES["success"] if success else EXIT_CODES["failed_verdict"]
