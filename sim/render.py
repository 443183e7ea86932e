"""Offscreen rendering that fails loudly when no OpenGL context can be made.

MuJoCo picks its GL backend from ``MUJOCO_GL`` when it is first imported (``import lightcrew``
sets ``egl``) and silently swallows a backend that cannot load; rendering then fails later with
an obscure message, or tests skip. :func:`make_renderer` checks the backend and turns every
failure into one :class:`RenderBackendError` that names ``MUJOCO_GL`` and the packages to
install.
"""

from __future__ import annotations

import os

import mujoco

from lightcrew.errors import LightcrewError

DEBIAN_GL_PACKAGES = ("libegl1", "libegl-mesa0", "libgl1-mesa-dri")


class RenderBackendError(LightcrewError):
    """No offscreen OpenGL context: the message names MUJOCO_GL and the fix."""


def _backend_error(reason: str) -> RenderBackendError:
    backend = os.environ.get("MUJOCO_GL", "")
    return RenderBackendError(
        f"cannot render offscreen with MUJOCO_GL={backend!r}: {reason}. Fix: install the GL "
        f"libraries (Debian/Ubuntu: apt-get install {' '.join(DEBIAN_GL_PACKAGES)}) and set "
        "MUJOCO_GL=egl (software or GPU) before mujoco is first imported (importing lightcrew "
        "does this); MUJOCO_GL=osmesa or glfw are the alternatives"
    )


def backend_read_by_mujoco() -> str | None:
    """The MUJOCO_GL value MuJoCo read when it was first imported (None if unknown)."""
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:
        return None
    value = getattr(gl_context, "_MUJOCO_GL", None)
    return value if isinstance(value, str) else None


def check_gl_backend() -> None:
    """Raise RenderBackendError unless MuJoCo has a usable GL context class."""
    backend = os.environ.get("MUJOCO_GL", "").lower().strip()
    if backend in ("disable", "disabled", "off", "false", "0"):
        raise _backend_error("rendering is disabled")
    chosen = backend_read_by_mujoco()
    if chosen is not None and chosen != backend:
        raise _backend_error(
            f"mujoco was imported before MUJOCO_GL was set and picked {chosen or 'glfw'!r} "
            "(needs a display); import lightcrew before mujoco, or export MUJOCO_GL"
        )
    context_class = getattr(mujoco, "GLContext", None)
    if context_class is None or context_class.__name__ == "_MissingGLContext":
        raise _backend_error("MuJoCo could not load this GL backend when it was imported")


def make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """A ``mujoco.Renderer`` of ``width`` x ``height`` pixels for ``model``.

    The model's offscreen buffer must be at least that large
    (``<visual><global offwidth offheight>``); raises ValueError otherwise, and
    RenderBackendError when no GL context can be made.
    """
    if width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    offwidth, offheight = model.vis.global_.offwidth, model.vis.global_.offheight
    if width > offwidth or height > offheight:
        raise ValueError(
            f"{width}x{height} exceeds the model's offscreen buffer {offwidth}x{offheight}: "
            'raise <visual><global offwidth="..." offheight="..."/> in the MJCF'
        )
    check_gl_backend()
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as error:  # any GL failure: EGL device, driver, context
        raise _backend_error(f"{type(error).__name__}: {error}") from error
