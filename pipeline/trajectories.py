"""The trajectory table: one row per policy step, written as Parquet.

Columns (k = the action space's dimension, the same for its action and its control variable: 7 for
the joint spaces, 9 for cp (position and 6D rotation), 6 for cv):

    episode, step                        int: episode id, policy step in the episode (0-based)
    a_0..a_{k-1}                         the policy's action in [-1, 1]
    target_0..target_{k-1}              v_d set at this step (the control variable's target)
    feedback_0..                         v measured at the start of the step
    next_feedback_0..                    v measured after the step
    q_0..q_6, dq_0..dq_6, tau_0..tau_6   joint positions/velocities after the step, applied torque (Nm,
                                         gravity included) at the step's last controller tick
    ee_x, ee_y, ee_z                     end-effector position after the step, m (robot base frame)
    goal_x, goal_y, goal_z               the episode's goal
    obj_x, obj_y, obj_z                  push only: the object's position after the step
    obj_qw, obj_qx, obj_qy, obj_qz       push only: the object's orientation after the step (unit quaternion).
                                         Optional (tables recorded before it lack it; videos then draw the
                                         box unrotated).
    start_q_0..start_q_6                 the episode's initial joint configuration (what a replay starts from)
    start_obj_x, start_obj_y, start_obj_z   push only: the object's initial position
    reward, success                      the step's reward; the task's success test after the step
    viol_<constraint>                    one bool per constraint (pipeline.robot.limits.CONSTRAINTS),
                                         true when any tick of the step violated it, on the training
                                         simulation's 120 Hz controller clock (the twin's 1 kHz ticks
                                         brought onto it: docs/real_robot.md)
    violation                            any viol_*
    unstable                             the physics blew up in this step (the world was reset)
    object_lost                          push: the box left the table in this step, which ends the episode
                                         (off the top's extent, below it by more than the box's edge, or
                                         launched above it: pipeline/envs/table.py)
    twin_seed                            eval_real on the twin only: the twin draw (real.twin.seeds) of the
                                         episode; episode ids run on across draws. Optional.
    aborted                              eval_real on real=franka only: the episode was cut short (a reflex, a
                                         lost connection, a failed check, Ctrl-C) and holds the steps recorded
                                         until then. Optional.

Units are SI throughout. `write_trajectories` writes atomically, so a crash never leaves half a file.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.errors import UserError, one_line
from pipeline.robot.limits import CONSTRAINTS, N_JOINTS

#: The optional column naming each row's twin draw (eval_real on the twin).
TWIN_SEED = "twin_seed"
#: The optional columns of the object's orientation (push), w x y z as MuJoCo orders a quaternion.
OBJECT_QUAT = ("obj_qw", "obj_qx", "obj_qy", "obj_qz")


def required_columns(task: str) -> list[str]:
    columns = ["episode", "step", "a_0", "target_0", "feedback_0", "next_feedback_0"]
    columns += [f"{p}_{j}" for p in ("q", "dq", "tau", "start_q") for j in range(N_JOINTS)]
    columns += [f"{p}_{axis}" for p in ("ee", "goal") for axis in "xyz"]
    if task == "push":
        columns += [f"{p}_{axis}" for p in ("obj", "start_obj") for axis in "xyz"]
    columns += ["reward", "success", "violation"] + [f"viol_{name}" for name in CONSTRAINTS]
    return columns


def validate_trajectories(
    table: pd.DataFrame, task: str, action_dim: int | None = None, source: str = "table", finite: bool = False
) -> pd.DataFrame:
    """`table` as it is if it has the schema's columns (and, with `finite`, no NaN or inf in them or
    in the actions); UserError naming what is wrong otherwise."""
    missing = [c for c in required_columns(task) if c not in table.columns]
    if missing:
        raise UserError(
            f"{source} lacks trajectory columns {missing} (schema: pipeline/trajectories.py, docs/trajectories.md)"
        )
    actions = [c for c in table.columns if c.startswith("a_")]
    if action_dim is not None and len(actions) != action_dim:
        raise UserError(
            f"{source} has {len(actions)} action columns, the action space has {action_dim}: "
            f"was it recorded with another action_space?"
        )
    if table.duplicated(["episode", "step"]).any():
        raise UserError(f"{source} has duplicate (episode, step) rows")
    if finite:
        numbers = table[list(dict.fromkeys(required_columns(task) + actions))].select_dtypes("number")
        bad = [c for c in numbers.columns if not np.isfinite(numbers[c].to_numpy(dtype=float)).all()]
        if bad:
            rows = int((~np.isfinite(numbers[bad].to_numpy(dtype=float))).any(axis=1).sum())
            raise UserError(
                f"{source} holds NaN or inf in columns {bad} ({rows} rows): every step needs finite values; "
                f"drop or repair those rows"
            )
    return table


def write_trajectories(table: pd.DataFrame, path: Path) -> None:
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    table.to_parquet(tmp, index=False)
    os.replace(tmp, path)


def read_trajectories(path, task: str, action_dim: int | None = None, finite: bool = False) -> pd.DataFrame:
    """The trajectory table of a Parquet file, validated; UserError if it is missing or not one."""
    path = Path(str(path))
    if not path.is_file():
        raise UserError(
            f"trajectory file {path} " + ("is a folder, not a Parquet file" if path.is_dir() else "does not exist")
        )
    try:
        table = pd.read_parquet(path)
    except Exception as error:  # pyarrow's ArrowInvalid and OSError, by what the file holds
        raise UserError(
            f"trajectory file {path} is not a Parquet file ({one_line(str(error))[:160]}); "
            f"write it with pandas.DataFrame.to_parquet in the schema of docs/trajectories.md"
        ) from error
    return validate_trajectories(table, task, action_dim, source=str(path), finite=finite)
