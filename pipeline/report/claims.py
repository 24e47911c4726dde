"""The paper's findings (Results and Conclusion), each checked against our runs.

Every claim is a function `runs -> Verdict`, registered with the paper's statement and the decision
rule it applies, so `claims.md` shows what was tested and the numbers that decided it. A verdict is
"supported", "not supported" or "insufficient data" (the rule's inputs are absent).

Conventions shared by the rules:
- transfer metrics (SR, ACC, ECV, OTE, NTE) use the evaluated policies (best 3 by `er_final`);
  training metrics (ER) use every seed, as the learning-curve figure does;
- a value per action space is the mean over its runs, and a group (family, joint/Cartesian,
  position/velocity) averages its spaces' values, each space weighing the same ("on average");
- "position" spaces are the JP and CP families, "velocity" the JV and CV families; JT is neither,
  and stays out of joint-vs-Cartesian comparisons, which the paper frames by feedback loops;
- a claim about both tasks must hold in every task that has the data; the note says which did;
- SR and ECV are fractions here (the table shows percent).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.control.action_spaces import SPACES
from pipeline.report.collect import describe_space, space_label, space_sort_key, task_sort_key
from pipeline.report.tables import COLUMNS

SUPPORTED, NOT_SUPPORTED, INSUFFICIENT = "supported", "not supported", "insufficient data"
ERROR = "error"


def delta_families() -> tuple[str, ...]:
    """The base spaces that have delta variants (the registry's), whose variants the claims compare."""
    return tuple(base for base, cls in SPACES.bases.items() if len(cls.integrators) > 1)


#: Kendall's tau-b below this is "the ordering does not carry over" (without ties: fewer than
#: three in four pairs of spaces keep their order).
MAX_ORDER_AGREEMENT = 0.5
#: A rank correlation at or below this is "lower NTE goes with higher real SR".
MAX_NTE_SR_CORRELATION = -0.5
#: Groups "behave almost identically" when their gap is under this share of the spread across spaces.
ALIKE_SHARE = 0.1
#: "Loses almost all of its performance": keeps at most this share of its simulated SR.
MAX_RETENTION_LOST = 0.2
#: "Fails to solve reliably": evaluated simulated SR below this.
MAX_SR_UNRELIABLE = 0.5
#: "Varies tremendously": the largest space-mean OTE is at least this many times the smallest.
MIN_OTE_RATIO = 3.0
#: Rank correlations need this many spaces to mean anything.
MIN_SPACES_FOR_ORDER = 4


@dataclass(frozen=True)
class Verdict:
    status: str
    numbers: dict = field(default_factory=dict)
    note: str = ""


@dataclass(frozen=True)
class Claim:
    id: str
    section: str
    statement: str
    rule: str
    check: Callable[[pd.DataFrame], Verdict]
    data: str = "runs"  # "runs" (the study) or "robustness" (the velocity-limit sweep)


CLAIMS: list[Claim] = []


def claim(id: str, section: str, statement: str, rule: str, data: str = "runs"):
    """Register a check together with the finding it tests and its decision rule.

    The registered function accepts a bare runs table too (see `_prepared`).
    """

    def register(check):
        @functools.wraps(check)
        def checked(runs: pd.DataFrame) -> Verdict:
            return check(_prepared(runs))

        CLAIMS.append(Claim(id, section, statement, rule, checked, data))
        return checked

    return register


# --- shared helpers ---------------------------------------------------------------------------


def _prepared(runs: pd.DataFrame) -> pd.DataFrame:
    """Accept a bare runs table: add space descriptors and treat every run as evaluated if unmarked."""
    runs = runs.copy()
    if "evaluated" not in runs.columns:
        runs["evaluated"] = True
    for key in ("family", "variant", "domain", "order"):
        if key not in runs.columns:
            runs[key] = runs["action_space"].map(lambda s, k=key: describe_space(s)[k])
    return runs


def _tasks(runs: pd.DataFrame) -> list[str]:
    return sorted(runs["task"].unique(), key=task_sort_key)


def space_values(runs: pd.DataFrame, metric: str, task: str, evaluated: bool = True) -> pd.Series:
    """Mean of `metric` per action space in `task` (evaluated policies, or all seeds), NaNs dropped."""
    rows = runs[runs["task"] == task]
    if evaluated:
        rows = rows[rows["evaluated"]]
    if metric not in rows.columns:
        return pd.Series(dtype=float)
    means = rows.groupby("action_space")[metric].mean().dropna()
    return means.reindex(sorted(means.index, key=space_sort_key))


def group_values(values: pd.Series, key: str, keep: tuple = ()) -> pd.Series:
    """Average the space values per family/domain/order; each space weighs the same."""
    if values.empty:
        return pd.Series(dtype=float)
    labels = [describe_space(s)[key] for s in values.index]
    grouped = values.groupby(labels).mean()
    return grouped[grouped.index.isin(keep)] if keep else grouped


def _position_velocity(values: pd.Series) -> pd.Series:
    return values[[describe_space(s)["order"] in ("position", "velocity") for s in values.index]]


def _name(family: str, variant: str) -> str:
    return family if variant == "base" else f"{variant}_delta_{family}"


def _spearman(x: pd.Series, y: pd.Series) -> float:
    """Rank correlation with average ranks for ties; 0 when either side has no ordering at all."""
    rx, ry = x.rank(), y.rank()
    if rx.std() == 0 or ry.std() == 0:
        return 0.0
    return float(np.corrcoef(rx, ry)[0, 1])


def _kendall_tau_b(x: pd.Series, y: pd.Series) -> float:
    """Kendall's tau-b: agreement of the two orderings over all pairs, corrected for ties; 0 if no ordering."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    i, j = np.triu_indices(len(x), 1)
    dx, dy = np.sign(x[i] - x[j]), np.sign(y[i] - y[j])
    denominator = math.sqrt(np.count_nonzero(dx) * np.count_nonzero(dy))
    return float((dx * dy).sum() / denominator) if denominator > 0 else 0.0


def _labelled(values: pd.Series) -> dict:
    return {space_label(s): v for s, v in values.items()}


def _per_task(runs: pd.DataFrame, decide, tasks: tuple = ()) -> Verdict:
    """Run `decide(task) -> (held or None, numbers)` per task; supported when it held in all decided."""
    numbers, outcomes, undecided = {}, {}, []
    for task in tasks or _tasks(runs):
        held, found = decide(task)
        numbers.update({f"{task}: {k}": v for k, v in found.items()})
        if held is None:
            undecided.append(task)
        else:
            outcomes[task] = bool(held)
    note = "; ".join(
        filter(
            None,
            [
                f"decided on {', '.join(outcomes)}" if outcomes else "",
                f"no data for {', '.join(undecided)}" if undecided else "",
            ],
        )
    )
    if not outcomes:
        return Verdict(INSUFFICIENT, numbers, note)
    return Verdict(SUPPORTED if all(outcomes.values()) else NOT_SUPPORTED, numbers, note)


def _majority(outcomes: dict[str, bool], numbers: dict) -> Verdict:
    """Supported when the comparison holds in more than half of the cases that have data."""
    if not outcomes:
        return Verdict(INSUFFICIENT, numbers, "no comparable pairs")
    held = sum(outcomes.values())
    failed = [k for k, v in outcomes.items() if not v]
    note = f"holds in {held} of {len(outcomes)}" + (f"; fails for {', '.join(failed)}" if failed else "")
    return Verdict(SUPPORTED if held * 2 > len(outcomes) else NOT_SUPPORTED, numbers, note)


def _variant_pairs(
    runs: pd.DataFrame, metric: str, first: str, second: str, better: str, evaluated: bool = True
) -> Verdict:
    """Per (task, family): does variant `first` beat `second` on `metric` ('lower' or 'higher')?"""
    outcomes, numbers = {}, {}
    for task in _tasks(runs):
        values = space_values(runs, metric, task, evaluated)
        for family in delta_families():
            a, b = _name(family, first), _name(family, second)
            if a in values and b in values:
                key = f"{task} {family.upper()}"
                numbers[f"{key}: {space_label(a)}"] = values[a]
                numbers[f"{key}: {space_label(b)}"] = values[b]
                outcomes[key] = values[a] < values[b] if better == "lower" else values[a] > values[b]
    return _majority(outcomes, numbers)


def _family_extreme(
    runs: pd.DataFrame, metric: str, family: str, lowest: bool, evaluated: bool = True, tasks: tuple = ()
) -> Verdict:
    """Per task: is `family`'s average the lowest (or highest) of all family averages?"""

    def decide(task):
        families = group_values(space_values(runs, metric, task, evaluated), "family")
        if family not in families or len(families) < 2:
            return None, {f"family {f.upper()}": v for f, v in families.items()}
        target = families.min() if lowest else families.max()
        return families[family] == target, {f"family {f.upper()}": v for f, v in families.items()}

    return _per_task(runs, decide, tasks)


def _space_extreme(
    runs: pd.DataFrame, metric: str, space: str, highest: bool, evaluated: bool = True, tasks: tuple = ()
) -> Verdict:
    """Per task: is `space` the highest (or lowest) of all spaces on `metric`? Ties count."""

    def decide(task):
        values = space_values(runs, metric, task, evaluated)
        if space not in values or len(values) < 2:
            return None, _labelled(values)
        target = values.max() if highest else values.min()
        return values[space] == target, _labelled(values)

    return _per_task(runs, decide, tasks)


def _order_gap(runs: pd.DataFrame, metric: str, higher: str, evaluated: bool = True, tasks: tuple = ()) -> Verdict:
    """Per task: velocity spaces on average `higher` ('velocity' or 'position') on `metric`."""

    def decide(task):
        orders = group_values(space_values(runs, metric, task, evaluated), "order", ("position", "velocity"))
        found = {f"{o} spaces": v for o, v in orders.items()}
        if len(orders) < 2:
            return None, found
        lower = "position" if higher == "velocity" else "velocity"
        return orders[higher] > orders[lower], found

    return _per_task(runs, decide, tasks)


def _retention(runs: pd.DataFrame, task: str) -> pd.Series:
    """Per space, the share of simulated SR kept on the real robot (spaces with sim SR > 0)."""
    sim, real = space_values(runs, "sr_sim", task), space_values(runs, "sr_real", task)
    both = sim.index.intersection(real.index)
    sim = sim[both][sim[both] > 0]
    return (real[sim.index] / sim).reindex(sorted(sim.index, key=space_sort_key))


def _nte_metric(runs: pd.DataFrame, task: str) -> str:
    """The real tracking error where the task has it, else the simulated one."""
    real = runs[(runs["task"] == task) & runs["evaluated"]].get("nte_real")
    return "nte_real" if real is not None and real.notna().any() else "nte_sim"


# --- training in simulation (ER, every seed) ---------------------------------------------------

SIM = "Results: exploration and training in simulation"


@claim(
    "reach_joint_cartesian_alike",
    SIM,
    "In the reaching task, joint and Cartesian action spaces behave almost identically.",
    "Reach: |mean ER-AUC of Cartesian spaces - mean ER-AUC of joint spaces (JP/JV families)| "
    f"<= {ALIKE_SHARE} x the range of per-space ER-AUC over all reach spaces (ER-AUC = mean ER "
    "over training frames); needs 2+ spaces on each side.",
)
def reach_joint_cartesian_alike(runs):
    def decide(task):
        values = space_values(runs, "er_auc", task, evaluated=False)
        pv = _position_velocity(values)
        sides = group_values(pv, "domain")
        counts = pd.Series([describe_space(s)["domain"] for s in pv.index]).value_counts()
        found = {f"{d} ER-AUC": v for d, v in sides.items()}
        if counts.get("joint", 0) < 2 or counts.get("cartesian", 0) < 2:
            return None, found
        gap, spread = abs(sides["cartesian"] - sides["joint"]), values.max() - values.min()
        found.update({"gap": gap, "range over spaces": spread})
        return gap <= ALIKE_SHARE * spread, found

    return _per_task(runs, decide, ("reach",))


@claim(
    "push_cartesian_sample_efficient",
    SIM,
    "In the pushing task, Cartesian action spaces have an advantage in sample efficiency and maximum reached reward.",
    "Push: mean ER-AUC of Cartesian spaces > that of joint spaces (JP/JV families), and the same "
    "for the maximum ER reached during training.",
)
def push_cartesian_sample_efficient(runs):
    def decide(task):
        found, held = {}, True
        for metric in ("er_auc", "er_max"):
            sides = group_values(_position_velocity(space_values(runs, metric, task, False)), "domain")
            found.update({f"{d} {metric}": v for d, v in sides.items()})
            if len(sides) < 2:
                return None, found
            held &= sides["cartesian"] > sides["joint"]
        return held, found

    return _per_task(runs, decide, ("push",))


@claim(
    "jv_best_joint_in_sim",
    SIM,
    "Among joint action spaces, joint velocity and its derivatives learn best in both tasks "
    "(better sample efficiency, higher reward).",
    "Per task: the JV family's mean ER-AUC and mean final ER both exceed those of the JP family "
    "and of JT (whichever are present).",
)
def jv_best_joint_in_sim(runs):
    def decide(task):
        found, held = {}, True
        for metric in ("er_auc", "er_final"):
            families = group_values(space_values(runs, metric, task, False), "family", ("jp", "jv", "jt"))
            found.update({f"{f.upper()} {metric}": v for f, v in families.items()})
            if "jv" not in families or len(families) < 2:
                return None, found
            held &= families["jv"] > families.drop("jv").max()
        return held, found

    return _per_task(runs, decide)


@claim(
    "jp_high_reach_low_push",
    SIM,
    "JP reaches the highest reward in reaching but struggles massively in pushing.",
    "Reach: JP's mean final ER is the highest among joint spaces (JP/JV families, JT); push: JP's "
    "mean final ER is below the median of the joint spaces. Needs both tasks.",
)
def jp_high_reach_low_push(runs):
    def joint(task):
        values = space_values(runs, "er_final", task, evaluated=False)
        return values[[describe_space(s)["domain"] == "joint" for s in values.index]]

    reach, push = joint("reach"), joint("push")
    numbers = {
        **{f"reach: {k}": v for k, v in _labelled(reach).items()},
        **{f"push: {k}": v for k, v in _labelled(push).items()},
    }
    if "jp" not in reach or "jp" not in push or len(reach) < 2 or len(push) < 3:
        return Verdict(INSUFFICIENT, numbers, "needs JP and other joint spaces in both tasks")
    held = reach["jp"] == reach.max() and push["jp"] < push.median()
    numbers["push: joint median"] = push.median()
    return Verdict(SUPPORTED if held else NOT_SUPPORTED, numbers)


@claim(
    "cartesian_velocity_beats_position_in_sim",
    SIM,
    "For Cartesian action spaces, velocity spaces perform better in sample efficiency and final reward.",
    "Per task: the CV family's mean ER-AUC and mean final ER both exceed the CP family's.",
)
def cartesian_velocity_beats_position_in_sim(runs):
    def decide(task):
        found, held = {}, True
        for metric in ("er_auc", "er_final"):
            families = group_values(space_values(runs, metric, task, False), "family", ("cp", "cv"))
            found.update({f"{f.upper()} {metric}": v for f, v in families.items()})
            if len(families) < 2:
                return None, found
            held &= families["cv"] > families["cp"]
        return held, found

    return _per_task(runs, decide)


@claim(
    "velocity_more_sample_efficient",
    "Conclusion",
    "Action spaces that control a higher-order derivative have an exploration advantage.",
    "Per task: the mean ER-AUC of velocity spaces (JV/CV families) > that of position spaces (JP/CP families).",
)
def velocity_more_sample_efficient(runs):
    return _order_gap(runs, "er_auc", "velocity", evaluated=False)


@claim(
    "jt_fastest_reach",
    SIM,
    "The joint torque action space is the fastest one to converge in the reaching task.",
    "Reach: JT's mean frames-to-converge (first frame at which a run's ER covers 90% of its rise "
    "from the first to the best value) is the lowest of all spaces.",
)
def jt_fastest_reach(runs):
    return _space_extreme(runs, "frames_to_converge", "jt", highest=False, evaluated=False, tasks=("reach",))


@claim(
    "jt_fails_push",
    SIM,
    "Joint torque fails to solve the pushing task reliably within the same data budget.",
    f"Push: JT's mean simulated SR (evaluated policies) is below {MAX_SR_UNRELIABLE} and the lowest of all spaces.",
)
def jt_fails_push(runs):
    def decide(task):
        values = space_values(runs, "sr_sim", task)
        if "jt" not in values or len(values) < 2:
            return None, _labelled(values)
        return values["jt"] < MAX_SR_UNRELIABLE and values["jt"] == values.min(), _labelled(values)

    return _per_task(runs, decide, ("push",))


@claim(
    "mi_delta_worst_in_sim",
    SIM,
    "Multi-step integration delta action spaces consistently perform the worst in simulation.",
    "Per (task, family) with base, OIΔ and MIΔ present: MIΔ has the lowest mean ER-AUC of the three; "
    "supported when that holds in more than half of those cases.",
)
def mi_delta_worst_in_sim(runs):
    outcomes, numbers = {}, {}
    for task in _tasks(runs):
        values = space_values(runs, "er_auc", task, evaluated=False)
        for family in delta_families():
            trio = [_name(family, v) for v in ("base", "oi", "mi")]
            if all(s in values for s in trio):
                key = f"{task} {family.upper()}"
                numbers.update({f"{key}: {space_label(s)}": values[s] for s in trio})
                outcomes[key] = values[trio[2]] < min(values[trio[0]], values[trio[1]])
    return _majority(outcomes, numbers)


def _mean_rank(runs: pd.DataFrame, metric: str) -> pd.Series:
    """Per space, its rank by `metric` (1 = highest) averaged over the tasks it was run in."""
    ranks = [space_values(runs, metric, t, evaluated=False).rank(ascending=False, method="min") for t in _tasks(runs)]
    ranks = [r for r in ranks if len(r) >= 2]
    return pd.concat(ranks, axis=1).mean(axis=1) if ranks else pd.Series(dtype=float)


@claim(
    "cv_best_in_sim",
    SIM,
    "Cartesian velocity (CV) is the best-performing action space in simulation.",
    "Rank spaces by mean final ER per task (1 = highest), average the ranks over tasks: CV has the best average rank.",
)
def cv_best_in_sim(runs):
    ranks = _mean_rank(runs, "er_final")
    if "cv" not in ranks:
        return Verdict(INSUFFICIENT, _labelled(ranks), "needs CV and another space in a task")
    return Verdict(SUPPORTED if ranks["cv"] == ranks.min() else NOT_SUPPORTED, _labelled(ranks), "mean rank, 1 = best")


@claim(
    "mi_delta_jp_worst_in_sim",
    SIM,
    "The worst action space in simulation is the multi-step-integration joint position space (MIΔJP).",
    "Rank spaces by mean final ER per task (1 = highest), average over tasks: MIΔJP has the worst average rank.",
)
def mi_delta_jp_worst_in_sim(runs):
    ranks = _mean_rank(runs, "er_final")
    if "mi_delta_jp" not in ranks:
        return Verdict(INSUFFICIENT, _labelled(ranks), "needs MIΔJP and another space in a task")
    worst = ranks["mi_delta_jp"] == ranks.max()
    return Verdict(SUPPORTED if worst else NOT_SUPPORTED, _labelled(ranks), "mean rank, 1 = best")


# --- emerging properties (ECV, evaluated policies) ---------------------------------------------

EMERGING = "Results: emerging properties"


@claim(
    "jv_lowest_ecv",
    EMERGING,
    "JV and its derivatives (OIΔJV, MIΔJV) have on average the lowest ECV in both tasks.",
    "Per task: the JV family's mean ECV (simulated, as in the table) is the lowest of the family means (JP, JV, JT, CP, CV).",
)
def jv_lowest_ecv(runs):
    return _family_extreme(runs, "ecv_sim", "jv", lowest=True)


@claim(
    "jp_highest_ecv",
    EMERGING,
    "Nominal JP results in the highest possible ECV.",
    "Per task: JP's mean ECV is at least every other space's.",
)
def jp_highest_ecv(runs):
    return _space_extreme(runs, "ecv_sim", "jp", highest=True)


@claim(
    "mi_delta_jp_lowest_ecv",
    EMERGING,
    "MIΔJP seems to have the lowest ECV.",
    "Per task: MIΔJP's mean ECV is at most every other space's.",
)
def mi_delta_jp_lowest_ecv(runs):
    return _space_extreme(runs, "ecv_sim", "mi_delta_jp", highest=False)


# --- the sim-to-real gap (OTE, evaluated policies) ---------------------------------------------

GAP = "Results: the sim-to-real gap"


@claim(
    "ote_varies_across_spaces",
    GAP,
    "The OTE varies tremendously from one action space to another: the action space contributes to the sim-to-real gap.",
    f"Per task with OTE: the largest space-mean OTE is >= {MIN_OTE_RATIO:g}x the smallest, and the range "
    "of space means exceeds twice the average within-space std (where spaces have 2+ policies); needs 3+ spaces.",
)
def ote_varies_across_spaces(runs):
    def decide(task):
        values = space_values(runs, "ote_rad", task)
        if len(values) < 3:
            return None, _labelled(values)
        rows = runs[(runs["task"] == task) & runs["evaluated"]]
        within = rows.groupby("action_space")["ote_rad"].std().dropna().mean()
        spread = values.max() - values.min()
        ratio = values.max() / values.min() if values.min() > 0 else (math.inf if values.max() > 0 else 1.0)
        found = {"max/min": ratio, "range": spread, "mean within-space std": within}
        return ratio >= MIN_OTE_RATIO and (math.isnan(within) or spread > 2 * within), found

    return _per_task(runs, decide)


@claim(
    "jt_highest_ote",
    GAP,
    "JT exhibits the highest OTE.",
    "Per task with OTE: JT's mean OTE is the highest of all spaces.",
)
def jt_highest_ote(runs):
    return _space_extreme(runs, "ote_rad", "jt", highest=True)


@claim(
    "cartesian_higher_ote",
    GAP,
    "Cartesian action spaces have a higher OTE on average than joint action spaces.",
    "Per task with OTE: the mean OTE of Cartesian spaces (CP/CV families) > that of joint spaces (JP/JV families).",
)
def cartesian_higher_ote(runs):
    def decide(task):
        sides = group_values(_position_velocity(space_values(runs, "ote_rad", task)), "domain")
        found = {f"{d} OTE": v for d, v in sides.items()}
        return (sides["cartesian"] > sides["joint"] if len(sides) == 2 else None), found

    return _per_task(runs, decide)


@claim(
    "mi_lower_ote_than_oi",
    GAP,
    "Comparing OIΔ and MIΔ action spaces, the latter consistently have a smaller OTE.",
    "Per (task, family) with both: MIΔ's mean OTE < OIΔ's; supported when that holds in more than half.",
)
def mi_lower_ote_than_oi(runs):
    return _variant_pairs(runs, "ote_rad", "mi", "oi", better="lower")


@claim(
    "mi_ote_below_base",
    GAP,
    "The OTE of MIΔ spaces is even smaller than that of the corresponding base action spaces.",
    "Per (task, family) with both: MIΔ's mean OTE <= the base space's (ties count: the paper's "
    "JV rows are equal at print precision); supported when that holds in more than half.",
)
def mi_ote_below_base(runs):
    outcomes, numbers = {}, {}
    for task in _tasks(runs):
        values = space_values(runs, "ote_rad", task)
        for family in delta_families():
            mi = _name(family, "mi")
            if mi in values and family in values:
                key = f"{task} {family.upper()}"
                numbers.update({f"{key}: {space_label(mi)}": values[mi], f"{key}: {family.upper()}": values[family]})
                outcomes[key] = values[mi] <= values[family]
    return _majority(outcomes, numbers)


# --- transfer (real SR, ACC, NTE; evaluated policies) ------------------------------------------

TRANSFER = "Results: characteristics good for sim-to-real transfer"


@claim(
    "sim_sr_does_not_predict_real",
    TRANSFER,
    "The success rate in simulation is not directly reflected in the real world (the orderings differ).",
    f"Per task: Kendall's tau-b between the space-mean simulated and real SR orderings is below "
    f"{MAX_ORDER_AGREEMENT} (0 when simulated SR ties everywhere); needs {MIN_SPACES_FOR_ORDER}+ spaces with both.",
)
def sim_sr_does_not_predict_real(runs):
    def decide(task):
        sim, real = space_values(runs, "sr_sim", task), space_values(runs, "sr_real", task)
        both = sim.index.intersection(real.index)
        if len(both) < MIN_SPACES_FOR_ORDER:
            return None, {"spaces with both": len(both)}
        tau = _kendall_tau_b(sim[both], real[both])
        return tau < MAX_ORDER_AGREEMENT, {"kendall tau-b": tau, "spaces": len(both)}

    return _per_task(runs, decide)


@claim(
    "velocity_keeps_sr",
    TRANSFER,
    "Velocity-based action spaces tend to keep a high success rate when transferred; position-based ones do not.",
    "Per task: the mean retention (real SR / sim SR per space) of velocity spaces > that of position spaces.",
)
def velocity_keeps_sr(runs):
    def decide(task):
        orders = group_values(_retention(runs, task), "order", ("position", "velocity"))
        found = {f"{o} retention": v for o, v in orders.items()}
        return (orders["velocity"] > orders["position"] if len(orders) == 2 else None), found

    return _per_task(runs, decide)


@claim(
    "jp_loses_sr",
    TRANSFER,
    "JP loses almost all of its performance when transferred, in both tasks.",
    f"Per task: JP's retention (real SR / sim SR) is <= {MAX_RETENTION_LOST} and the lowest of all spaces.",
)
def jp_loses_sr(runs):
    def decide(task):
        retention = _retention(runs, task)
        if "jp" not in retention or len(retention) < 2:
            return None, _labelled(retention)
        held = retention["jp"] <= MAX_RETENTION_LOST and retention["jp"] == retention.min()
        return held, _labelled(retention)

    return _per_task(runs, decide)


@claim(
    "velocity_more_accurate",
    TRANSFER,
    "Velocity-based action spaces are on average more accurate in fulfilling the task (ACC).",
    "Per task: the mean real ACC (cm) of velocity spaces < that of position spaces.",
)
def velocity_more_accurate(runs):
    return _order_gap(runs, "acc_real_cm", "position")


@claim(
    "delta_transfers_better",
    TRANSFER,
    "Delta action spaces transfer better than their corresponding base spaces.",
    "Per (task, family, OIΔ or MIΔ) with both: the delta space's mean real SR > the base space's; "
    "supported when that holds in more than half of the pairs.",
)
def delta_transfers_better(runs):
    outcomes, numbers = {}, {}
    for task in _tasks(runs):
        values = space_values(runs, "sr_real", task)
        for family in delta_families():
            for variant in ("oi", "mi"):
                delta = _name(family, variant)
                if delta in values and family in values:
                    delta_key, base_key = f"{task} {space_label(delta)}", f"{task} {family.upper()}"
                    numbers.update({delta_key: values[delta], base_key: values[family]})
                    outcomes[f"{delta_key} vs {family.upper()}"] = values[delta] > values[family]
    return _majority(outcomes, numbers)


@claim(
    "higher_order_transfers_better",
    "Results: summary",
    "An action space that controls a higher-order derivative transfers better.",
    "Per task: the mean real SR of velocity spaces (JV/CV families) > that of position spaces (JP/CP families).",
)
def higher_order_transfers_better(runs):
    return _order_gap(runs, "sr_real", "velocity")


@claim(
    "jv_over_cv_and_cp_over_jp",
    TRANSFER,
    "Joint velocity spaces transfer better than Cartesian velocity ones, while the opposite is true for position-based spaces.",
    "Per task: the JV family's mean real SR > the CV family's, and the CP family's > the JP family's.",
)
def jv_over_cv_and_cp_over_jp(runs):
    def decide(task):
        named = ("jp", "jv", "cp", "cv")  # the four families the claim compares
        families = group_values(space_values(runs, "sr_real", task), "family", named)
        found = {f"{f.upper()} family": v for f, v in families.items()}
        if not all(f in families for f in named):
            return None, found
        return families["jv"] > families["cv"] and families["cp"] > families["jp"], found

    return _per_task(runs, decide)


@claim(
    "low_nte_transfers_better",
    "Results: summary",
    "An action space which yields or naturally limits the tracking error transfers better.",
    f"Per task: the Spearman rank correlation between space-mean NTE (real where measured, else sim) "
    f"and real SR is <= {MAX_NTE_SR_CORRELATION}; needs {MIN_SPACES_FOR_ORDER}+ spaces with both.",
)
def low_nte_transfers_better(runs):
    def decide(task):
        nte_key = _nte_metric(runs, task)
        nte, real = space_values(runs, nte_key, task), space_values(runs, "sr_real", task)
        both = nte.index.intersection(real.index)
        if len(both) < MIN_SPACES_FOR_ORDER:
            return None, {"spaces with both": len(both)}
        rho = _spearman(nte[both], real[both])
        return rho <= MAX_NTE_SR_CORRELATION, {f"spearman({nte_key}, sr_real)": rho, "spaces": len(both)}

    return _per_task(runs, decide)


@claim(
    "oi_lower_nte_than_mi",
    TRANSFER,
    "OIΔ action spaces naturally lead to a lower tracking error than MIΔ ones.",
    "Per (task, family) with both: OIΔ's mean NTE (real where measured, else sim) < MIΔ's; "
    "supported when that holds in more than half.",
)
def oi_lower_nte_than_mi(runs):
    outcomes, numbers = {}, {}
    for task in _tasks(runs):
        nte_key = _nte_metric(runs, task)
        values = space_values(runs, nte_key, task)
        for family in delta_families():
            oi, mi = _name(family, "oi"), _name(family, "mi")
            if oi in values and mi in values:
                key = f"{task} {family.upper()} ({nte_key})"
                numbers.update({f"{key}: OIΔ": values[oi], f"{key}: MIΔ": values[mi]})
                outcomes[key] = values[oi] < values[mi]
    return _majority(outcomes, numbers)


@claim(
    "jv_best_transfer",
    "Results: best action space; Conclusion",
    "Joint velocity action spaces show the best sim-to-real transfer.",
    "Per task: the JV family's mean real SR is the highest of the family means (JP, JV, JT, CP, CV).",
)
def jv_best_transfer(runs):
    return _family_extreme(runs, "sr_real", "jv", lowest=False)


@claim(
    "jv_lowest_ote_acc_ecv",
    "Results: best action space",
    "Joint velocity action spaces have on average the lowest OTE, ACC and ECV.",
    "Per task: the JV family's mean is the lowest family mean for each of OTE (where measured), real ACC and ECV.",
)
def jv_lowest_ote_acc_ecv(runs):
    def decide(task):
        found, held, checked = {}, True, 0
        for metric in ("ote_rad", "acc_real_cm", "ecv_sim"):
            families = group_values(space_values(runs, metric, task), "family")
            if "jv" not in families or len(families) < 2:
                continue
            found.update({f"{metric} {f.upper()}": v for f, v in families.items()})
            held &= families["jv"] == families.min()
            checked += 1
        return (held if checked else None), found

    return _per_task(runs, decide)


# --- robustness to the velocity limit (the sweep's runs) ----------------------------------------

ROBUST = "Results: robustness of delta spaces (figure fig:OIMIrobustness)"


def _sweep(runs: pd.DataFrame, metric: str, task: str) -> pd.DataFrame:
    """Mean of `metric` per velocity fraction (rows) for OIΔJV and MIΔJV (columns), shared fractions only."""
    rows = runs[(runs["task"] == task) & runs["evaluated"] & runs["action_space"].isin(["oi_delta_jv", "mi_delta_jv"])]
    if metric not in rows.columns or rows.empty:
        return pd.DataFrame()
    table = rows.groupby(["velocity_fraction", "action_space"])[metric].mean().unstack()
    return table.dropna() if {"oi_delta_jv", "mi_delta_jv"} <= set(table.columns) else pd.DataFrame()


@claim(
    "oi_delta_jv_more_robust",
    ROBUST,
    "When varying the velocity limit, OIΔJV is less sensitive to the chosen value than MIΔJV.",
    "Per task in the sweep: over the velocity fractions both were run at (2+ needed), the range "
    "(max - min) of OIΔJV's mean real SR < MIΔJV's.",
    data="robustness",
)
def oi_delta_jv_more_robust(runs):
    def decide(task):
        sweep = _sweep(runs, "sr_real", task)
        if len(sweep) < 2:
            return None, {"shared velocity fractions": len(sweep)}
        spread = sweep.max() - sweep.min()
        found = {
            "OIΔJV SR range": spread["oi_delta_jv"],
            "MIΔJV SR range": spread["mi_delta_jv"],
            "velocity fractions": len(sweep),
        }
        return spread["oi_delta_jv"] < spread["mi_delta_jv"], found

    return _per_task(runs, decide)


@claim(
    "oi_delta_jv_lower_nte_in_sweep",
    ROBUST,
    "OIΔJV's lower sensitivity comes with a lower tracking error than MIΔJV (bottom plot of the figure).",
    "Per task in the sweep: over the shared velocity fractions, OIΔJV's mean NTE (real where measured, "
    "else sim) < MIΔJV's.",
    data="robustness",
)
def oi_delta_jv_lower_nte_in_sweep(runs):
    def decide(task):
        nte_key = _nte_metric(runs, task)
        sweep = _sweep(runs, nte_key, task)
        if sweep.empty:
            return None, {}
        mean = sweep.mean()
        return mean["oi_delta_jv"] < mean["mi_delta_jv"], {
            f"OIΔJV {nte_key}": mean["oi_delta_jv"],
            f"MIΔJV {nte_key}": mean["mi_delta_jv"],
        }

    return _per_task(runs, decide)


# --- evaluation and the report ------------------------------------------------------------------


def evaluate_claims(runs: pd.DataFrame, robustness_runs: pd.DataFrame | None = None) -> pd.DataFrame:
    """Every registered claim's verdict on the given tables, one row per claim."""
    data = {"runs": runs, "robustness": robustness_runs}
    rows = []
    for c in CLAIMS:
        table = data[c.data]
        if table is None or table.empty:
            verdict = Verdict(INSUFFICIENT, {}, f"no {c.data} data")
        else:
            try:
                verdict = c.check(table)
            except Exception as error:  # one broken rule must not cost the rest of the report
                verdict = Verdict(ERROR, {}, f"{type(error).__name__}: {error}")
        rows.append(
            {
                "id": c.id,
                "section": c.section,
                "statement": c.statement,
                "rule": c.rule,
                "status": verdict.status,
                "numbers": verdict.numbers,
                "note": verdict.note,
            }
        )
    return pd.DataFrame(rows)


def paper_as_runs(paper: pd.DataFrame) -> pd.DataFrame:
    """The paper's table as a runs table: 3 pseudo-policies per cell, mean - std, mean, mean + std.

    Those three have exactly the paper's mean and (sample) std, so the table-based rules can be
    applied to the paper's own numbers; rules needing ER or NTE find no data there.
    """
    rows = []
    for _, ref in paper.iterrows():
        for seed, offset in enumerate((-1.0, 0.0, 1.0)):
            row = {"task": ref["task"], "action_space": ref["action_space"], "seed": seed, "evaluated": True}
            for column in COLUMNS:
                mean, std = ref.get(f"{column.key}_mean"), ref.get(f"{column.key}_std")
                row[column.metric] = (mean + offset * std) / column.scale
            rows.append(row)
    return _prepared(pd.DataFrame(rows))


def _format_number(value) -> str:
    if isinstance(value, (int, np.integer)):
        return str(value)
    if isinstance(value, float) and math.isnan(value):
        return "n/a"
    return f"{value:.3g}" if isinstance(value, (float, np.floating)) else str(value)


def _format_numbers(numbers: dict) -> str:
    return "; ".join(f"{k} = {_format_number(v)}" for k, v in numbers.items()) or "none"


def to_markdown(ours: pd.DataFrame, paper: pd.DataFrame | None = None, header: list[str] = ()) -> str:
    """claims.md: a summary table, then each claim with its rule and deciding numbers."""
    lines = ["# The paper's claims, checked", "", *header, ""]
    lines += ["| claim | ours | on the paper's own table |", "|---|---|---|"]
    paper_status = dict(zip(paper["id"], paper["status"])) if paper is not None else {}
    for _, row in ours.iterrows():
        lines.append(f"| `{row['id']}` | {row['status']} | {paper_status.get(row['id'], '–')} |")
    lines.append("")
    paper_rows = {r["id"]: r for _, r in paper.iterrows()} if paper is not None else {}
    for _, row in ours.iterrows():
        lines += [
            f"## `{row['id']}`: {row['status']}",
            "",
            f"> {row['statement']} ({row['section']})",
            "",
            f"- Rule: {row['rule']}",
            f"- Ours: **{row['status']}**" + (f" ({row['note']})" if row["note"] else ""),
            f"  - numbers: {_format_numbers(row['numbers'])}",
        ]
        if row["id"] in paper_rows:
            p = paper_rows[row["id"]]
            lines += [
                f"- Paper's table: {p['status']}" + (f" ({p['note']})" if p["note"] else ""),
                f"  - numbers: {_format_numbers(p['numbers'])}",
            ]
        lines.append("")
    return "\n".join(lines)


def write_claims(ours: pd.DataFrame, paper: pd.DataFrame | None, out_dir: Path, header: list[str] = ()) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "claims.md"
    path.write_text(to_markdown(ours, paper, header))
    return path
