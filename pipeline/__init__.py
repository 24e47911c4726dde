"""The action-space study pipeline (see README.md)."""

import os

# MuJoCo picks its OpenGL backend once, when `mujoco` is first imported (glfw by default, which needs
# a display). Every module here imports mujoco long before a video is rendered, so the headless
# default (software EGL) must be set before that first import; a user's MUJOCO_GL still wins.
os.environ.setdefault("MUJOCO_GL", "egl")
