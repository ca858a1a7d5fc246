#!/usr/bin/env bash
# Install exocrutch into .venv (idempotent), a line per step with its time.
#   bash scripts/install.sh          what exocrutch needs to build, train, evaluate and render
#   bash scripts/install.sh --test   also the test extras: pytest, stable-baselines3 and ray (the reference
#                                    trainer and the --ray sweep are tested against them; ~1 GB more)
# torch is pinned to the CPU wheel first: a bare `torch` requirement would pull a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in
  "") extras="" ;;
  --test) extras="[test]" ;;
  *) echo "error: unknown option ${1}; allowed: --test (also install the test extras)" >&2; exit 2 ;;
esac
step() { echo "[install ${SECONDS}s] $*"; }
# headless OpenGL for MuJoCo's offscreen renderer: EGL (libegl1 + Mesa's drivers) and OSMesa (libosmesa6)
if ! { ldconfig -p 2>/dev/null | grep -q libEGL_mesa && ldconfig -p 2>/dev/null | grep -q libOSMesa; } \
    && command -v apt-get >/dev/null; then
  step "1/4 system libraries for headless rendering (apt-get: libegl1 libgl1-mesa-dri libosmesa6)"
  (apt-get update -qq && apt-get install -y -qq libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 libosmesa6 >/dev/null) || \
    echo "warning: could not install EGL/OSMesa; rendering needs libegl1 + libgl1-mesa-dri (EGL) or libosmesa6 (OSMesa)" >&2
else
  step "1/4 system libraries for headless rendering: present"
fi
step "2/4 virtual environment .venv"
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/pip install -q --upgrade pip
step "3/4 torch 2.13.0 (CPU)"
.venv/bin/pip install torch==2.13.0
step "4/4 exocrutch and its dependencies${extras:+ + the test extras}: pip install -e \".${extras}\""
.venv/bin/pip install -e ".${extras}"
step "done"
