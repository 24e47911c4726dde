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
    return to_numpy(torch.load(Path(path), map_location="cpu", weights_only=True))
