"""The gap budget: how much of the sim-to-real gap each twin factor explains (pure functions).

From the twin's factors (`pipeline.real.twin.FACTORS`, declared once) come the variants one run is
evaluated on: the twin as configured, the twin with each factor turned off alone (`without_<f>`), the
ideal twin with every factor off (`ideal`), and the ideal twin with each factor alone turned on
(`only_<f>`). Each variant is one TwinParams per twin draw; a variant whose effective parameters equal
another's (e.g. every draw once the link errors are off) is evaluated once (`plan`). `budget` then
says, per factor, the success it costs in the full twin (`sr_removed`: SR without it minus SR of the
twin) and alone (`sr_alone`: SR of the ideal twin minus SR with only it).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from pipeline.metrics import TABLE_METRICS
from pipeline.real.twin import Factor, TwinParams, factors_for, without

TWIN, IDEAL = "twin", "ideal"
#: The metrics of every variant (per draw, then their mean over draws).
METRICS = TABLE_METRICS


@dataclass(frozen=True)
class Variant:
    name: str
    kind: str  # "twin", "without", "ideal" or "only"
    factor: str | None
    params: tuple[TwinParams, ...]  # one per twin draw


def variants(draws: list[TwinParams], scene: str) -> list[Variant]:
    """Every variant of the gap budget for the twin draws `draws` on `scene`."""
    factors = factors_for(scene)
    ideal = lambda p: without(p, *factors)  # noqa: E731
    out = [Variant(TWIN, TWIN, None, tuple(draws))]
    out += [Variant(f"without_{f.name}", "without", f.name, tuple(without(p, f) for p in draws)) for f in factors]
    out.append(Variant(IDEAL, IDEAL, None, tuple(ideal(p) for p in draws)))
    out += [Variant(f"only_{f.name}", "only", f.name, tuple(_only(p, ideal(p), f) for p in draws)) for f in factors]
    return out


def _only(configured: TwinParams, ideal: TwinParams, factor: Factor) -> TwinParams:
    """The ideal twin with `factor` as configured."""
    return dataclasses.replace(ideal, **{k: getattr(configured, k) for k in factor.off})


def plan(all_variants: list[Variant], scene: str, torque_mode: bool) -> dict[TwinParams, list[tuple[str, int]]]:
    """The distinct twins to evaluate (effective parameters) -> the (variant, draw seed) each stands for."""
    todo: dict[TwinParams, list[tuple[str, int]]] = {}
    for variant in all_variants:
        for params in variant.params:
            todo.setdefault(params.effective(scene, torque_mode), []).append((variant.name, params.seed))
    return todo


def summarise(rows: list[dict]) -> dict:
    """Per variant: each metric's mean and std over the draws (rows: variant, twin_seed, METRICS)."""
    out: dict = {}
    for row in rows:
        out.setdefault(row["variant"], []).append(row)
    summary = {}
    for name, draws in out.items():
        entry = {"kind": draws[0]["kind"], "factor": draws[0]["factor"]}
        for metric in METRICS:
            values = np.array([np.nan if d[metric] is None else d[metric] for d in draws], dtype=float)
            finite = values[np.isfinite(values)]
            entry[metric] = float(finite.mean()) if len(finite) else None
            entry[f"{metric}_std"] = float(finite.std(ddof=1)) if len(finite) > 1 else None
        entry["by_draw"] = {str(d["twin_seed"]): {m: d[m] for m in METRICS} for d in draws}
        summary[name] = entry
    return summary


def budget(summary: dict, scene: str, sr_sim: float | None = None, factors: tuple[Factor, ...] | None = None) -> dict:
    """Per factor: `sr_removed` = SR(twin without it) - SR(twin), `sr_alone` = SR(ideal) - SR(only it);
    and the totals: `sr_twin_gap` = SR(ideal) - SR(twin) (what the factors cost together, interactions
    included) and `sr_ideal_gap` = SR(sim) - SR(ideal) (what the twin's own structure costs: its 1 kHz
    controller, its nominal-model gravity). Success in fractions; positive = the factor costs success.
    `factors`: those of `scene` by default."""
    sr = lambda name: summary[name]["sr"]  # noqa: E731
    factors = {
        f.name: {
            "label": f.label,
            "sr_removed": _minus(sr(f"without_{f.name}"), sr(TWIN)),
            "sr_alone": _minus(sr(IDEAL), sr(f"only_{f.name}")),
        }
        for f in factors or factors_for(scene)
    }
    return {"factors": factors, "sr_twin_gap": _minus(sr(IDEAL), sr(TWIN)), "sr_ideal_gap": _minus(sr_sim, sr(IDEAL))}


def _minus(a, b):
    return None if a is None or b is None else float(a - b)
