"""Checkpoints as plain state dicts, loadable with torch.load(weights_only=True).

numpy arrays (the worlds' state) are stored as tensors and converted back on load; files are
written to a temporary name and renamed, so a run killed while saving keeps its last checkpoint.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pipeline.errors import UserError, one_line

#: What every checkpoint of stages/train.py holds (a policy and what identifies its setup).
KEYS = ("actor", "critic", "fingerprint", "iteration")


def to_torch(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return {"__ndarray__": torch.from_numpy(np.ascontiguousarray(value)).clone()}
    if isinstance(value, dict):
        return {k: to_torch(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_torch(v) for v in value]
    return value


def to_numpy(value: Any) -> Any:
    if isinstance(value, dict):
        if set(value) == {"__ndarray__"}:
            return value["__ndarray__"].numpy().copy()
        return {k: to_numpy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [to_numpy(v) for v in value]
    return value


def save(path: Path, payload: dict) -> None:
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(to_torch(payload), tmp)
    os.replace(tmp, path)


def load(path: Path) -> dict:
    """The checkpoint at `path`; UserError if it is missing, cut short or not one of this pipeline's."""
    path = Path(path)
    if not path.is_file():
        raise UserError(
            f"no checkpoint at {path}: run the train stage first (python -m pipeline stages=[train] with the same overrides)"
        )
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises RuntimeError, UnpicklingError, EOFError, ... by what is wrong
        reason = one_line(str(error)).split(". ")[0][:160]
        raise UserError(
            f"checkpoint {path} cannot be read ({reason}): it was cut short or is not a checkpoint; "
            f"delete it and rerun the train stage"
        ) from error
    missing = [key for key in KEYS if not isinstance(state, dict) or key not in state]
    if missing:
        raise UserError(
            f"checkpoint {path} is not one of this pipeline's (it lacks {', '.join(missing)}); "
            f"delete it and rerun the train stage"
        )
    return to_numpy(state)
