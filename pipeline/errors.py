"""Errors a user can cause and fix, and their one-line form on the command line.

`UserError` names the bad value or file and says what would be valid or what to do; the CLI prints
it as one line and exits 2 (`exit_with`). `ConfigError` is the one for config values.
"""

from __future__ import annotations

import os
import re
import sys

EXIT_BAD_INPUT = 2


class UserError(ValueError):
    """Bad input: a value, a file or a folder that the user can fix."""

    label = "error"


class ConfigError(UserError):
    """A config value that is not valid (raised by the config sections' checks)."""

    label = "config error"


def one_line(text: str) -> str:
    """The message on one line: its lines joined, runs of blanks collapsed."""
    return re.sub(r"\s+", " ", " ".join(part.strip() for part in str(text).splitlines() if part.strip())).strip()


def exit_with(error: UserError) -> None:
    """Bad input: one line on stderr, exit status 2 (the traceback with HYDRA_FULL_ERROR=1)."""
    if os.environ.get("HYDRA_FULL_ERROR") == "1":
        raise error
    print(f"{error.label}: {one_line(str(error))}", file=sys.stderr)
    sys.exit(EXIT_BAD_INPUT)
