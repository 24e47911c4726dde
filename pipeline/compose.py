"""Compose configs the way the command line does, for tests, benchmarks and notebooks."""
from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import DictConfig

from pipeline.config import Config, validate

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


def compose_config(overrides: list[str] = ()) -> DictConfig:
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="config", overrides=normalize_overrides(list(overrides)))


def load_config(overrides: list[str] = ()) -> Config:
    return validate(compose_config(overrides))
