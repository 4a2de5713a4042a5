"""Errors a user can fix; CLIs print them without a traceback and exit non-zero."""

from __future__ import annotations

import os
from pathlib import Path


class UserError(Exception):
    """Bad input from the user (a path, a config value, a file format): the message says what."""


def check_output_file(path: str | Path) -> None:
    """A UserError saying why, unless a file can be written at ``path``.

    For commands that write their result only after a long run, so that a bad ``--out`` fails
    at the start instead of losing the work.
    """
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{path}: is a directory, expected a file to write")
    if not path.parent.is_dir():
        raise UserError(f"{path}: its folder {path.parent} does not exist")
    if not os.access(path.parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise UserError(f"{path}: not writable")
