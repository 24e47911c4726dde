#!/usr/bin/env bash
# Set up the project on a fresh machine: .venv at the repo root with the project and its test extras,
# and a software OpenGL for offscreen rendering (videos). Idempotent: rerunning only checks.
set -euo pipefail
cd "$(dirname "$0")/.."

# Offscreen rendering uses EGL (Mesa's software rasteriser). Install it if the machine lacks it and we may.
if ! ldconfig -p 2>/dev/null | grep -q "libEGL_mesa.so"; then
  if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libegl-mesa0 libegl1 libgl1-mesa-dri >/dev/null
  else
    echo "warning: no software EGL (libegl-mesa0); videos (eval.video=true) will not render" >&2
  fi
fi

PYTHON=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
# torch==2.13.0 is pinned in pyproject.toml: pip takes the CPU build from this machine's local index.
.venv/bin/python -m pip install -q --upgrade pip >/dev/null
.venv/bin/python -m pip install -q -e '.[test]'
# real=franka's client and simulator (wheels for Linux x86_64 only): where none fits, test_franka.py skips.
.venv/bin/python -m pip install -q -e '.[test,robot]' \
  || echo "warning: franky-control/franky-sim do not install here; real=franka and tests/integration/test_franka.py are unavailable" >&2
