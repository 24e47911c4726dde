"""Compose configs the way the command line does, for the CLI, tests, benchmarks and notebooks."""

from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import DictConfig

from pipeline.config import Config, ConfigError, unknown_key_message, validate
from pipeline.errors import one_line

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
#: Config groups that the defaults list already sets: `+group=x` means `group=x` for them.
DEFAULT_GROUPS = ("task", "action_space", "controller", "sim", "dr", "real", "tracking")


def normalize_overrides(overrides: list[str]) -> list[str]:
    """Accept `+action_space=X` as well as `action_space=X` (Hydra refuses `+` for a group the
    defaults list already sets, and users type both)."""
    result = []
    for override in overrides:
        if override.startswith("+") and not override.startswith("++"):
            key = override[1:].split("=", 1)[0]
            if key in DEFAULT_GROUPS:
                override = override[1:]
        result.append(override)
    return result


def compose_config(overrides: list[str] = (), hydra_config: bool = False) -> DictConfig:
    """The composed config (with Hydra's own settings if asked); Hydra's errors as they are."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(
            config_name="config", overrides=normalize_overrides(list(overrides)), return_hydra_config=hydra_config
        )


def compose_checked(overrides: list[str], hydra_config: bool = False) -> DictConfig:
    """compose_config with Hydra's errors as one-line ConfigErrors."""
    from hydra.errors import HydraException

    try:
        return compose_config(overrides, hydra_config)
    except HydraException as error:
        raise ConfigError(describe_hydra_error(error, list(overrides))) from error


def load_config(overrides: list[str] = ()) -> Config:
    return validate(compose_config(overrides))


def describe_hydra_error(error: Exception, overrides: list[str]) -> str:
    """One line for an error Hydra raised while composing the config from `overrides`."""
    from hydra.errors import MissingConfigException, OverrideParseException

    if isinstance(error, MissingConfigException) and error.missing_cfg_file and error.options:
        group, _, option = error.missing_cfg_file.rpartition("/")
        options = [o for o in error.options if not o.startswith("_")]  # _base.yaml and the like are not choices
        return f"{group}={option} is unknown; valid: {', '.join(options)}"
    if isinstance(error, OverrideParseException):
        bad = _unparsable(overrides)
        reason = one_line(str(error)).split(" See https://")[0]
        if not bad:
            return reason
        return (
            f"cannot parse the override {bad!r}: {reason} (write key=value, lists as key=[a,b]; "
            "grammar: https://hydra.cc/docs/advanced/override_grammar/basic)"
        )
    cause = error.__cause__
    full_key = getattr(cause, "full_key", None)
    if full_key and "not in struct" in str(cause):
        return unknown_key_message(full_key)
    text = one_line(str(error))
    return text.replace("Set the environment variable HYDRA_FULL_ERROR=1 for a complete stack trace.", "").strip()


def _unparsable(overrides: list[str]) -> str | None:
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()
    for override in overrides:
        try:
            parser.parse_override(override)
        except Exception:
            return override
    return None
