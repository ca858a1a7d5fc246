"""Which OpenGL backend renders, picked when rendering starts (this module imports no MuJoCo).

``MUJOCO_GL`` if set (``egl``, ``osmesa`` or ``glfw``), else ``glfw`` when there is a display, then ``egl``,
then ``osmesa``; the first that opens a context is kept for the process (EGL and OSMesa cannot be mixed in one
process: PyOpenGL binds one platform). None working is one line naming each backend's failure and what to
install.
"""

from __future__ import annotations

import ctypes.util
import importlib
import os
import warnings

BACKENDS = ("egl", "osmesa", "glfw")
#: the system library each headless backend needs, and the Debian packages that have it
LIBRARIES = {"egl": ("EGL", "libegl1 libgl1-mesa-dri"), "osmesa": ("OSMesa", "libosmesa6")}
INSTALL_HINT = "install EGL (apt-get install libegl1 libgl1-mesa-dri) or OSMesa (apt-get install libosmesa6)"

_picked: str | None = None  # the backend that worked first in this process


class RenderError(RuntimeError):
    """Rendering cannot start (no OpenGL backend, no display for the viewer); one-line message."""


def first_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def requested_backend() -> str | None:
    """``MUJOCO_GL`` if set (checked), else None."""
    value = os.environ.get("MUJOCO_GL", "").strip()
    if not value:
        return None
    if value.lower() not in BACKENDS:
        raise RenderError(f"MUJOCO_GL={value!r} is not one of {', '.join(BACKENDS)} (or unset: exocrutch picks one "
                          "when rendering starts)")
    return value.lower()


def check_library(name: str) -> None:
    """RenderError if backend ``name`` lacks its system library (found through the dynamic loader)."""
    if name in LIBRARIES:
        lib, package = LIBRARIES[name]
        if ctypes.util.find_library(lib) is None:
            raise RenderError(f"lib{lib} not found (apt-get install {package})")


def check_mujoco_gl() -> None:
    """MuJoCo reads ``MUJOCO_GL`` when it is imported and fails on a value it cannot use (unknown, or a backend
    whose library is missing); this says which, in one line, before that import."""
    value = os.environ.get("MUJOCO_GL", "").strip()
    if not value:
        return
    try:
        check_library(value.lower())
        import mujoco  # noqa: F401
    except RenderError as e:
        raise RenderError(f"MUJOCO_GL={value!r}: {e}") from None
    except (RuntimeError, ImportError, AttributeError) as e:  # MuJoCo's / PyOpenGL's own failures
        raise RenderError(f"MUJOCO_GL={value!r}: MuJoCo cannot start with it ({first_line(e)}); use "
                          f"{', '.join(BACKENDS)}, or leave it unset (exocrutch picks one when rendering starts)"
                          ) from None


def _open(name: str, width: int, height: int):
    """An OpenGL context of backend ``name``, made current; raises with the reason if it cannot."""
    check_library(name)
    if name == "glfw":
        import glfw

        with warnings.catch_warnings():  # glfw reports a missing display as a warning, then returns False
            warnings.simplefilter("ignore")
            if not glfw.init():
                raise RenderError("cannot initialise GLFW (no display?)")
    context = importlib.import_module(f"mujoco.{name}").GLContext(width, height)
    context.make_current()
    if name == "glfw":
        import glfw

        if not glfw.get_current_context():
            raise RenderError("cannot create a GLFW window")
    return context


def gl_context(width: int, height: int) -> tuple[str, object]:
    """(backend name, current OpenGL context) of the requested or first working backend."""
    global _picked
    requested = requested_backend()
    if requested:
        order = [requested]
    elif _picked:
        order = [_picked]
    else:
        order = (["glfw"] if has_display() else []) + ["egl", "osmesa"]
    errors = []
    for name in order:
        try:
            context = _open(name, width, height)
        except Exception as e:  # noqa: BLE001 - every backend's own failure, reported below
            errors.append(f"{name}: {first_line(e)}")
            continue
        _picked = name
        return name, context
    if requested:  # the user's choice failed: setting MUJOCO_GL again would not help
        raise RenderError(f"MUJOCO_GL={requested} cannot render here ({'; '.join(errors)}); unset MUJOCO_GL (exocrutch "
                          "then picks egl or osmesa) or set MUJOCO_GL=egl" + ("" if requested != "glfw" else
                                                                              " (glfw needs a display)"))
    raise RenderError(f"no OpenGL backend for rendering ({'; '.join(errors)}); {INSTALL_HINT}, or set MUJOCO_GL")
