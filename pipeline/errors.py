"""Errors a user can cause and fix, and their one-line form on the command line.

`UserError` (and `pipeline.config.ConfigError`, one of them) names the bad value or file and says
what would be valid or what to do; the CLI prints it as one line and exits 2. Hydra's composition
errors (an unknown group option or key, an override that does not parse) are turned into the same
form by `describe_hydra_error`.
"""
from __future__ import annotations

import dataclasses
import re

EXIT_BAD_INPUT = 2


class UserError(ValueError):
    """Bad input: a value, a file or a folder that the user can fix."""

    label = "error"


def one_line(text: str) -> str:
    """The message on one line: its lines joined, runs of blanks collapsed."""
    return re.sub(r"\s+", " ", " ".join(part.strip() for part in str(text).splitlines() if part.strip())).strip()


def schema_keys(path: str) -> list[str] | None:
    """The keys the config schema allows under `path` ('' for the top level); None where any key may
    go (a free-form dict) or `path` is not a section of the schema."""
    from pipeline.config import Config

    node = Config
    for part in [p for p in path.split(".") if p]:
        fields = {f.name: f for f in dataclasses.fields(node)}
        if part not in fields:
            return None
        node = _dataclass_of(fields[part])
        if node is None:
            return None
    return [f.name for f in dataclasses.fields(node)]


def _dataclass_of(field: dataclasses.Field):
    factory = field.default_factory
    return factory if dataclasses.is_dataclass(factory) else None


def unknown_key_message(full_key: str) -> str:
    """`full_key` is not in the schema: say so, with the keys its section has."""
    parent, _, _ = full_key.rpartition(".")
    keys = schema_keys(parent)
    where = f"keys of {parent}" if parent else "top-level keys"
    text = f"{full_key} is not a config key"
    if keys:
        text += f"; {where}: {', '.join(keys)}"
    return text


def describe_hydra_error(error: Exception, overrides: list[str]) -> str:
    """One line for an error Hydra raised while composing the config from `overrides`."""
    from hydra.errors import MissingConfigException, OverrideParseException

    if isinstance(error, MissingConfigException) and error.missing_cfg_file and error.options:
        group, _, option = error.missing_cfg_file.rpartition("/")
        return f"{group}={option} is unknown; valid: {', '.join(error.options)}"
    if isinstance(error, OverrideParseException):
        bad = _unparsable(overrides)
        reason = one_line(str(error)).split(" See https://")[0]
        return (f"cannot parse the override {bad!r}: {reason} (write key=value, lists as key=[a,b]; "
                "grammar: https://hydra.cc/docs/advanced/override_grammar/basic)") if bad else reason
    cause = error.__cause__
    full_key = getattr(cause, "full_key", None)
    if full_key and "not in struct" in str(cause):
        return unknown_key_message(full_key)
    return one_line(str(error)).replace("Set the environment variable HYDRA_FULL_ERROR=1 for a complete stack trace.", "").strip()


def _unparsable(overrides: list[str]) -> str | None:
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()
    for override in overrides:
        try:
            parser.parse_override(override)
        except Exception:
            return override
    return None


def schema_type(full_key: str) -> str | None:
    """The schema's type of a key, as written in pipeline/config.py (e.g. 'list[float]'); list
    indices are dropped (`task.goal_low[0]` -> the list's type)."""
    from pipeline.config import Config

    parts = [p for p in re.sub(r"\[\d+\]", "", full_key).split(".") if p]
    node = Config
    for i, part in enumerate(parts):
        fields = {f.name: f for f in dataclasses.fields(node)}
        if part not in fields:
            return None
        if i == len(parts) - 1:
            return re.sub(r"Optional\[(.*)\]", r"\1 or null", str(fields[part].type))
        node = _dataclass_of(fields[part])
        if node is None:
            return None
    return None
