"""The push scene's table, read from the MuJoCo model: where the pushed box still counts as on it.

A box off the table (over an edge, below the top or launched above it) cannot be brought back by the
policy, so its episode ends as a terminal state (docs/physics.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

# m above the table top: the closed hand cannot lift the box, and the highest hop measured under
# saturated jp/jt actions is 7 cm (bench/push_contact.py); the launches of issue 10 rose 0.7-1.2 m.
HEIGHT_BOUND = 0.2


@dataclass(frozen=True)
class Table:
    top: float  # z of the table top, m
    low: np.ndarray  # (2,) x, y of the top's lower corner
    high: np.ndarray  # (2,) x, y of the top's upper corner
    object_size: float  # the box's edge, m

    @classmethod
    def from_model(cls, model: mujoco.MjModel, table: str = "table", obj: str = "object") -> Table:
        """The table geom (an axis-aligned box on the world body) and the pushed box of a scene."""
        t = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, table)
        o = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, obj)
        if t < 0 or o < 0:
            raise ValueError(f"the scene needs geoms named {table!r} and {obj!r}")
        if (
            model.geom_bodyid[t] != 0
            or model.geom_type[t] != mujoco.mjtGeom.mjGEOM_BOX
            or not np.allclose(model.geom_quat[t], [1, 0, 0, 0])
        ):
            raise ValueError(f"geom {table!r} must be an axis-aligned box on the world body")
        pos, size = model.geom_pos[t], model.geom_size[t]
        return cls(float(pos[2] + size[2]), pos[:2] - size[:2], pos[:2] + size[:2], float(2 * model.geom_size[o].max()))

    def object_lost(self, obj: np.ndarray) -> np.ndarray:
        """(N,) True where the box's centre (N, 3) is off the top's extent, more than the box's edge below
        the top, more than HEIGHT_BOUND above it, or not finite."""
        obj = np.asarray(obj, float)
        z = obj[:, 2]
        on = (
            np.all((obj[:, :2] >= self.low) & (obj[:, :2] <= self.high), axis=1)
            & (z >= self.top - self.object_size)
            & (z <= self.top + HEIGHT_BOUND)
        )
        return ~on  # NaN compares False: a non-finite box is lost too
