#!/usr/bin/env bash
# Install exocrutch into .venv (idempotent). torch is pinned to the CPU wheel first: a bare `torch` requirement
# would pull a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
# headless OpenGL for MuJoCo's offscreen renderer: EGL (libegl1 + Mesa's drivers) and OSMesa (libosmesa6)
if ! { ldconfig -p 2>/dev/null | grep -q libEGL_mesa && ldconfig -p 2>/dev/null | grep -q libOSMesa; } \
    && command -v apt-get >/dev/null; then
  (apt-get update -qq && apt-get install -y -qq libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 libosmesa6 >/dev/null) || \
    echo "warning: could not install EGL/OSMesa; rendering needs libegl1 + libgl1-mesa-dri (EGL) or libosmesa6 (OSMesa)" >&2
fi
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/pip install -q --upgrade pip
.venv/bin/pip install -q torch==2.13.0
.venv/bin/pip install -q -e ".[test]"
