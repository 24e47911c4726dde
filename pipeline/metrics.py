"""Metrics of the action-space study (the paper's "Metrics" section; README: What a run writes), as pure functions.

Two kinds of input:

* ``constraint_violations`` works on raw controller-rate arrays during a rollout and produces the
  per-step ``viol_<constraint>`` flags that end up in the trajectory table.
* The other functions work on trajectory tables in the trajectory schema (pipeline/trajectories.py) (one row per policy step) or,
  for ``er_final``, on a run's ``train.csv``.

Conventions shared by the table functions:

* An episode's outcome (success, final distance) is its last row, the one with the largest ``step``.
* Boolean columns (``success``, ``violation``, ``viol_*``) may be bool or 0/1 numbers; anything else,
  missing values included, is malformed.
* Malformed input raises ``ValueError`` naming the missing column or the bad shape; a non-DataFrame
  raises ``TypeError``.
* A table with zero rows gives NaN (``final_distances``: an empty Series; ``ecv_breakdown``: NaN per
  constraint). Its columns are still checked, except for a table with no columns at all
  (``pd.DataFrame()``), which is simply empty.
* NaN in a numeric column (positions, targets, rewards) propagates into the result rather than being
  skipped, so a diverged rollout cannot hide behind a plausible mean.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

from pipeline.robot.limits import CONSTRAINTS, JOINT, N_JOINTS

__all__ = [
    "constraint_violations",
    "window_means",
    "success_rate",
    "final_distances",
    "accuracy_cm",
    "ecv",
    "ecv_breakdown",
    "nte",
    "ote",
    "er_final",
]

#: The metrics of one trajectory table that the stages report per world (besides ECV's breakdown):
#: SR, ACC over successful and over all episodes, ECV, NTE.
TABLE_METRICS = ("sr", "acc_cm", "acc_all_cm", "ecv", "nte")
#: The real-robot metrics of metrics.json that are kept per twin draw (`real_draws`).
REAL_KEYS = ("sr_real", "acc_real_cm", "acc_real_all_cm", "ecv_real", "nte_real", "ote_rad", "ote_m")

#: Torque counts as "at the limit" from this fraction of tau_max on: the simulator clamps the applied
#: torque to exactly tau_max, and the clamp may land a rounding error below it.
TORQUE_LIMIT_FRACTION = 1.0 - 1e-6

_KEYS = ["episode", "step"]
_Q = [f"q_{j}" for j in range(N_JOINTS)]
_EE = ["ee_x", "ee_y", "ee_z"]
_GOAL = ["goal_x", "goal_y", "goal_z"]
_OBJ = ["obj_x", "obj_y", "obj_z"]


# --------------------------------------------------------------------------- constraint flags


def _empty_history(n: int, n_joints: int) -> dict:
    return {
        "dq": np.zeros((n, 2, n_joints)),
        "tau": np.zeros((n, 1, n_joints)),
        "ticks": np.zeros(n, dtype=np.int64),
    }


def _check_history(history, n: int, n_joints: int) -> dict:
    if not isinstance(history, dict) or not {"dq", "tau", "ticks"} <= history.keys():
        raise ValueError("history must be the dict returned by a previous call (keys dq, tau, ticks)")
    expected = {"dq": (n, 2, n_joints), "tau": (n, 1, n_joints), "ticks": (n,)}
    for key, shape in expected.items():
        if np.shape(history[key]) != shape:
            raise ValueError(f"history[{key!r}] has shape {np.shape(history[key])}, expected {shape}")
    return history


def constraint_violations(q, dq, tau, dt, limits=JOINT, history=None, fresh=None):
    """Flag the policy steps of N worlds that break each joint constraint.

    q, dq, tau: arrays (N, T, 7) of measured joint positions [rad], velocities [rad/s] and applied
    torques [Nm] at the T controller ticks of one policy step; dt: controller period [s] (> 0).
    A tick violates
      joint_position      if q < q_min or q > q_max,
      joint_velocity      if |dq| > dq_max,
      joint_acceleration  if |dq_t - dq_{t-1}| / dt > ddq_max,
      joint_jerk          if |dq_t - 2 dq_{t-1} + dq_{t-2}| / dt^2 > dddq_max,
      torque              if |tau| >= tau_max * (1 - 1e-6)  (the simulator clamps at tau_max),
      torque_rate         if |tau_t - tau_{t-1}| / dt > dtau_max,
    in any joint. A non-finite value counts as a violation (it is not within the limit).

    history: the dict this function returned for the previous policy step (last two ticks of dq,
    last tick of tau, and how many of them are real), or None at episode start, where differences
    start inside the step (no acceleration flag for the first tick, no jerk flag for the first two).
    fresh: optional bool (N,), worlds that started a new episode in this step; their history is
    ignored. T may change from call to call (e.g. 16/17 ticks of a 1 kHz twin at 60 Hz).

    Returns ({name: bool (N,) for name in CONSTRAINTS}, new_history). Inputs are not modified and
    the new history holds copies, so the caller may reuse its buffers.
    """
    q = np.asarray(q, dtype=np.float64)
    dq = np.asarray(dq, dtype=np.float64)
    tau = np.asarray(tau, dtype=np.float64)
    n_joints = np.shape(limits.q_min)[0]
    if q.ndim != 3 or q.shape[1] < 1 or q.shape[2] != n_joints:
        raise ValueError(f"q must have shape (N, T>=1, {n_joints}), got {q.shape}")
    if dq.shape != q.shape or tau.shape != q.shape:
        raise ValueError(f"q, dq, tau must share one shape, got {q.shape}, {dq.shape}, {tau.shape}")
    dt = float(dt)
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive finite period in seconds, got {dt}")
    n, t, _ = q.shape

    if history is None:
        history = _empty_history(n, n_joints)
    else:
        history = _check_history(history, n, n_joints)
    ticks = np.asarray(history["ticks"], dtype=np.int64)
    if fresh is not None:
        fresh = np.asarray(fresh)
        if fresh.shape != (n,) or fresh.dtype != bool:
            raise ValueError(f"fresh must be a bool array of shape ({n},), got {fresh.dtype} {fresh.shape}")
        ticks = np.where(fresh, 0, ticks)

    # Prepending the remembered ticks lets one np.diff cover the step boundary; differences that
    # would reach into ticks that never happened (episode start) are masked out below.
    dq_ext = np.concatenate((history["dq"], dq), axis=1)  # (N, T+2, J)
    tau_ext = np.concatenate((history["tau"], tau), axis=1)  # (N, T+1, J)
    step_d = np.diff(dq_ext, axis=1)  # (N, T+1, J): step_d[:, i] = dq_ext[i+1] - dq_ext[i]
    d1 = step_d[:, 1:]  # ends at tick k of this step: dq_k - dq_{k-1}
    d2 = step_d[:, 1:] - step_d[:, :-1]  # dq_k - 2 dq_{k-1} + dq_{k-2} (what np.diff(n=2) computes)
    dtau = np.diff(tau_ext, axis=1)
    # Tick k of this step has k + ticks real predecessors; a first difference needs one, a second two.
    k = np.arange(t)[None, :] + ticks[:, None]  # (N, T)
    has_1 = (k >= 1)[:, :, None]
    has_2 = (k >= 2)[:, :, None]

    # Written as "not within" so that NaN/inf count as violations instead of silently passing.
    def beyond(values, bound):
        return ~(np.abs(values) <= bound)

    # Reducing over the flattened (T*J) axis is ~15x faster than .any(axis=2) on a size-7 axis.
    def per_step(tick_flags):
        return tick_flags.reshape(n, -1).any(axis=1)

    flags = {
        "joint_position": per_step(~((q >= limits.q_min) & (q <= limits.q_max))),
        "joint_velocity": per_step(beyond(dq, limits.dq_max)),
        "joint_acceleration": per_step(beyond(d1 / dt, limits.ddq_max) & has_1),
        "joint_jerk": per_step(beyond(d2 / (dt * dt), limits.dddq_max) & has_2),
        "torque": per_step(~(np.abs(tau) < np.asarray(limits.tau_max) * TORQUE_LIMIT_FRACTION)),
        "torque_rate": per_step(beyond(dtau / dt, limits.dtau_max) & has_1),
    }
    if set(flags) != set(CONSTRAINTS):  # keeps this function and limits.CONSTRAINTS in step
        raise RuntimeError(f"constraint names {sorted(flags)} differ from CONSTRAINTS {CONSTRAINTS}")
    flags = {name: flags[name] for name in CONSTRAINTS}

    new_history = {
        "dq": dq_ext[:, -2:].copy(),
        "tau": tau_ext[:, -1:].copy(),
        "ticks": np.minimum(ticks + t, 2),
    }
    return flags, new_history


def window_means(q, dq, tau, counts):
    """One policy step's controller ticks (N, T, J) brought onto a coarser clock whose windows hold
    `counts` ticks each (sum T): the position at each window's end, the mean velocity and torque over it.

    For a semi-implicit integrator (MuJoCo's Euler and implicitfast, q_k = q_{k-1} + dt dq_k) the mean
    velocity is the window's displacement over its duration, which is exactly what a simulation stepping
    at the coarse rate reports for one of its steps; so both can be judged by ``constraint_violations``.
    Returns (q, dq, tau), each (N, len(counts), J).
    """
    q, dq, tau = (np.asarray(x, dtype=np.float64) for x in (q, dq, tau))
    counts = np.asarray(counts, dtype=np.int64)
    if counts.ndim != 1 or counts.size == 0 or np.any(counts < 1) or counts.sum() != q.shape[1]:
        raise ValueError(
            f"counts must be positive tick counts summing to the {q.shape[1]} ticks, got {counts.tolist()}"
        )
    ends = np.cumsum(counts)
    starts = ends - counts
    mean = lambda x: np.add.reduceat(x, starts, axis=1) / counts[None, :, None]  # noqa: E731
    return q[:, ends - 1], mean(dq), mean(tau)


# --------------------------------------------------------------------------- table helpers


def _check_df(df, name: str = "df") -> None:
    if not isinstance(df, pd.DataFrame):
        raise TypeError(f"{name} must be a pandas DataFrame, got {type(df).__name__}")


def _is_blank(df: pd.DataFrame) -> bool:
    return len(df) == 0 and len(df.columns) == 0


def _require(df: pd.DataFrame, columns, name: str = "df") -> None:
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ValueError(f"{name} is missing column(s) {missing}")


def _as_bool(df: pd.DataFrame, column: str) -> np.ndarray:
    series = df[column]
    bad = ValueError(f"column {column!r} must hold booleans or 0/1 without missing values")
    if series.isna().any():
        raise bad
    try:
        values = series.to_numpy(dtype=np.float64)
    except (TypeError, ValueError):
        raise bad from None
    if not np.isin(values, (0.0, 1.0)).all():
        raise bad
    return values == 1.0


def _outcomes(df: pd.DataFrame, name: str = "df") -> pd.DataFrame:
    """Last row (max step) of each episode, indexed by episode."""
    _require(df, _KEYS, name)
    if df.duplicated(_KEYS).any():
        raise ValueError(f"{name} has duplicate (episode, step) rows")
    last = df.sort_values(_KEYS, kind="stable").drop_duplicates("episode", keep="last")
    return last.set_index("episode")


def _numbered(df: pd.DataFrame, prefix: str) -> list[str]:
    pattern = re.compile(rf"^{re.escape(prefix)}(\d+)$")
    return [c for c in df.columns if isinstance(c, str) and pattern.match(c)]


# --------------------------------------------------------------------------- table metrics


def success_rate(df: pd.DataFrame) -> float:
    """SR: fraction of episodes whose last row has ``success`` True (in [0, 1]); NaN if no rows."""
    _check_df(df)
    if _is_blank(df):
        return float("nan")
    _require(df, ["success"])
    last = _outcomes(df)
    if len(last) == 0:
        return float("nan")
    return float(_as_bool(last, "success").mean())


def final_distances(df: pd.DataFrame) -> pd.Series:
    """Euclidean distance to the goal at each episode's last row, in metres, indexed by episode.

    Object-to-goal for push tables (``obj_x`` present), end-effector-to-goal otherwise.
    """
    _check_df(df)
    if _is_blank(df):
        return pd.Series(dtype=np.float64, name="final_distance_m")
    point = _OBJ if "obj_x" in df.columns else _EE
    _require(df, point + _GOAL)
    last = _outcomes(df)
    diff = last[point].to_numpy(dtype=np.float64) - last[_GOAL].to_numpy(dtype=np.float64)
    return pd.Series(np.linalg.norm(diff, axis=1), index=last.index, name="final_distance_m")


def accuracy_cm(df: pd.DataFrame, successful_only: bool = True) -> float:
    """ACC: mean final distance to the goal in cm (see ``final_distances``).

    successful_only=True (the paper's table) averages over successful episodes only and gives NaN
    when none succeeded; False averages over all episodes. NaN if no rows.
    """
    _check_df(df)
    if _is_blank(df):
        return float("nan")
    _require(df, ["success"])
    distances = final_distances(df)
    if successful_only:
        distances = distances[_as_bool(_outcomes(df), "success")]
    if len(distances) == 0:
        return float("nan")
    return float(distances.mean() * 100.0)


def ecv(df: pd.DataFrame) -> float:
    """ECV: fraction of policy steps (rows) with ``violation`` True, i.e. any constraint violated."""
    _check_df(df)
    if _is_blank(df):
        return float("nan")
    _require(df, ["violation"])
    if len(df) == 0:
        return float("nan")
    return float(_as_bool(df, "violation").mean())


def ecv_breakdown(df: pd.DataFrame) -> dict[str, float]:
    """Fraction of policy steps violating each constraint: {name: mean of ``viol_<name>``}."""
    _check_df(df)
    if _is_blank(df):
        return {name: float("nan") for name in CONSTRAINTS}
    _require(df, [f"viol_{name}" for name in CONSTRAINTS])
    if len(df) == 0:
        return {name: float("nan") for name in CONSTRAINTS}
    return {name: float(_as_bool(df, f"viol_{name}").mean()) for name in CONSTRAINTS}


def nte(df: pd.DataFrame, v_min, v_max) -> float:
    """NTE: mean over rows and dimensions of |target_i - next_feedback_i| / (v_max_i - v_min_i).

    Dimensionless. v_min, v_max: 1-D arrays with one bound per dimension of the control variable;
    the table must have exactly that many ``target_*`` columns and matching ``next_feedback_*``.
    """
    _check_df(df)
    v_min = np.asarray(v_min, dtype=np.float64)
    v_max = np.asarray(v_max, dtype=np.float64)
    if v_min.ndim != 1 or v_min.shape != v_max.shape or v_min.size == 0:
        raise ValueError(f"v_min and v_max must be 1-D of one length, got {v_min.shape}, {v_max.shape}")
    if not (np.isfinite(v_min).all() and np.isfinite(v_max).all() and (v_max > v_min).all()):
        raise ValueError("v_min and v_max must be finite with v_max > v_min in every dimension")
    if _is_blank(df):
        return float("nan")
    k = v_min.size
    targets = [f"target_{i}" for i in range(k)]
    nexts = [f"next_feedback_{i}" for i in range(k)]
    _require(df, targets + nexts)
    # A control variable wider than the bounds means the caller passed the wrong space's bounds.
    for prefix in ("target_", "next_feedback_"):
        n_cols = len(_numbered(df, prefix))
        if n_cols != k:
            raise ValueError(f"df has {n_cols} {prefix}* columns but v_min/v_max have {k} dimensions")
    if len(df) == 0:
        return float("nan")
    error = np.abs(df[targets].to_numpy(dtype=np.float64) - df[nexts].to_numpy(dtype=np.float64))
    return float((error / (v_max - v_min)).mean())


def ote(real_df: pd.DataFrame, sim_df: pd.DataFrame, *, allow_partial: bool = False) -> tuple[float, float]:
    """OTE: (mean |q_sim - q_real| over rows and joints [rad], mean end-effector distance [m]).

    Rows are aligned on (episode, step), so order does not matter. By default both tables must hold
    the same (episode, step) pairs (an open-loop replay reproduces every real step); a mismatch
    raises ValueError. allow_partial=True averages over the pairs both tables have instead.
    (nan, nan) if no rows.
    """
    _check_df(real_df, "real_df")
    _check_df(sim_df, "sim_df")
    if _is_blank(real_df) and _is_blank(sim_df):
        return float("nan"), float("nan")
    columns = _KEYS + _Q + _EE
    _require(real_df, columns, "real_df")
    _require(sim_df, columns, "sim_df")
    for name, table in (("real_df", real_df), ("sim_df", sim_df)):
        if table.duplicated(_KEYS).any():
            raise ValueError(f"{name} has duplicate (episode, step) rows")
    merged = pd.merge(real_df[columns], sim_df[columns], on=_KEYS, how="inner", suffixes=("_real", "_sim"))
    if not allow_partial and not (len(merged) == len(real_df) == len(sim_df)):
        raise ValueError(
            f"real_df ({len(real_df)} rows) and sim_df ({len(sim_df)} rows) share only {len(merged)} "
            "(episode, step) pairs; pass allow_partial=True to use the common ones"
        )
    if len(merged) == 0:
        return float("nan"), float("nan")

    def values(cols, suffix):
        return merged[[f"{c}_{suffix}" for c in cols]].to_numpy(dtype=np.float64)

    rad = np.abs(values(_Q, "sim") - values(_Q, "real")).mean()
    metres = np.linalg.norm(values(_EE, "sim") - values(_EE, "real"), axis=1).mean()
    return float(rad), float(metres)


def er_final(train_df: pd.DataFrame, last: int = 1) -> float:
    """Final ER: mean of the last ``last`` values of ``er_mean`` (episodic reward) in row order.

    Rows are taken in the order of the table (train.csv is written one iteration per row); with fewer
    than ``last`` rows all are used. NaN if no rows.
    """
    _check_df(train_df, "train_df")
    if isinstance(last, bool) or not isinstance(last, (int, np.integer)) or last < 1:
        raise ValueError(f"last must be a positive integer, got {last!r}")
    if _is_blank(train_df):
        return float("nan")
    _require(train_df, ["er_mean"], "train_df")
    if len(train_df) == 0:
        return float("nan")
    return float(train_df["er_mean"].iloc[-int(last) :].to_numpy(dtype=np.float64).mean())
