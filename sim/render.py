"""Offscreen rendering that fails loudly when no OpenGL context can be made.

MuJoCo picks its GL backend from ``MUJOCO_GL`` when it is first imported (``import lightcrew``
sets ``egl``) and silently swallows a backend that cannot load; rendering then fails later with
an obscure message, or tests skip. :func:`make_renderer` checks the backend and turns every
failure into one :class:`RenderBackendError` that names ``MUJOCO_GL`` and the packages to
install.

The renderer seam: :func:`make_renderer` ``(model, width, height, kind=...)`` gives a
:class:`FrameRenderer`, ``kind="classic"`` (MuJoCo's OpenGL renderer, :class:`ClassicRenderer`)
or ``kind="filament"`` (MuJoCo's physically based renderer on Vulkan,
``sim/render_filament.py``). Both answer the ``mujoco.Renderer`` calls the project makes
(``update_scene(data, camera)``, ``render()`` -> (H, W, 3) uint8, segmentation, ``close``) and
``render_linear()`` -> (H, W) float32 linear level ``albedo * E / full_scale_lux`` of the red
channel. A renderer that cannot start raises :class:`RenderBackendError` naming the packages to
install; there is no silent fallback from one kind to the other. :func:`make_measuring_renderer`
is the one the light scores use: its ``render_linear()`` reads ``albedo * E / full_scale_lux``
for lights held in the photometric convention, whichever the kind.
"""

from __future__ import annotations

import os
from typing import Any, Literal, Protocol, runtime_checkable

import mujoco
import numpy as np

from lightcrew.sim.render_errors import RenderBackendError

DEBIAN_GL_PACKAGES = ("libegl1", "libegl-mesa0", "libgl1-mesa-dri")

__all__ = [
    "RENDERER_KINDS",
    "ClassicRenderer",
    "FrameRenderer",
    "RenderBackendError",
    "make_measuring_renderer",
    "make_renderer",
]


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


RendererKind = Literal["classic", "filament"]
RENDERER_KINDS: tuple[str, ...] = ("classic", "filament")
"""The renderers :func:`make_renderer` makes (the value of ``--renderer``)."""


@runtime_checkable
class FrameRenderer(Protocol):
    """One offscreen renderer of a compiled model: what video and scoring code call.

    ``update_scene(data, camera)`` takes the scene state (``MjData``) and a camera (id, name or
    ``MjvCamera``); ``render()`` the frame as filmed, (H, W, 3) uint8 ((H, W, 2) ids with
    segmentation on); ``render_linear()`` the linear red-channel level at the camera's
    exposure, (H, W) float32.
    """

    kind: str
    width: int
    height: int

    def update_scene(
        self, data: mujoco.MjData, camera: Any = -1, scene_option: Any = None
    ) -> None: ...

    def render(self, out: np.ndarray | None = None) -> np.ndarray: ...

    def render_linear(self) -> np.ndarray: ...

    def enable_segmentation_rendering(self) -> None: ...

    def disable_segmentation_rendering(self) -> None: ...

    def close(self) -> None: ...


class ClassicRenderer:
    """MuJoCo's classic renderer (``mujoco.Renderer``) behind the seam: every attribute of the
    wrapped renderer, plus ``kind`` and :meth:`render_linear`. The classic renderer is linear
    (no gamma; ``../shared/notes/rendering.md``), so the linear readout is ``pixel / 255``:
    8 bits, clipped at 1."""

    kind = "classic"

    def __init__(self, renderer: Any) -> None:
        self._renderer = renderer

    def __getattr__(self, name: str) -> Any:
        return getattr(self._renderer, name)

    @property
    def width(self) -> int:
        return int(self._renderer.width)

    @property
    def height(self) -> int:
        return int(self._renderer.height)

    def update_scene(self, data: mujoco.MjData, camera: Any = -1, scene_option: Any = None) -> None:
        self._renderer.update_scene(data, camera=camera, scene_option=scene_option)

    def render(self, out: np.ndarray | None = None) -> np.ndarray:
        return self._renderer.render(out=out)

    def render_linear(self) -> np.ndarray:
        """Red channel / 255 as float32, (H, W)."""
        return self._renderer.render()[..., 0].astype(np.float32) / np.float32(255.0)

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> ClassicRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def make_renderer(
    model: mujoco.MjModel,
    width: int,
    height: int,
    kind: str = "classic",
    **filament_options: Any,
) -> FrameRenderer:
    """A renderer of ``width`` x ``height`` pixels for ``model``: ``kind`` ``"classic"``
    (:class:`ClassicRenderer`) or ``"filament"``
    (:class:`~lightcrew.sim.render_filament.FilamentRenderer`; ``filament_options``:
    ``exposure``, ``full_scale_lux``, ``look``).

    The model's offscreen buffer must be at least that large
    (``<visual><global offwidth offheight>``; the Filament renderer draws its segmentation with
    the classic one); raises ValueError otherwise or for an unknown kind, and
    RenderBackendError when the chosen backend cannot start (never falls back to the other).
    """
    if kind not in RENDERER_KINDS:
        raise ValueError(f"unknown renderer {kind!r}: choose one of {', '.join(RENDERER_KINDS)}")
    if kind == "filament":
        from lightcrew.sim.render_filament import FilamentRenderer

        _check_offscreen_size(model, width, height)

        def classic() -> FrameRenderer:  # the Filament renderer's segmentation pass
            return make_renderer(model, width, height, kind="classic")

        return FilamentRenderer(model, width, height, classic_factory=classic, **filament_options)
    if filament_options:
        raise ValueError(f"options {sorted(filament_options)} are for the filament renderer")
    _check_offscreen_size(model, width, height)
    check_gl_backend()
    try:
        return ClassicRenderer(mujoco.Renderer(model, height=height, width=width))
    except Exception as error:  # any GL failure: EGL device, driver, context
        raise _backend_error(f"{type(error).__name__}: {error}") from error


def make_measuring_renderer(
    model: mujoco.MjModel, width: int, height: int, kind: str, full_scale_lux: float
) -> FrameRenderer:
    """A renderer whose ``render_linear()`` reads ``albedo * E / full_scale_lux`` for lights the
    model holds as ``diffuse = I / full_scale_lux`` (``lightcrew.photometry``): the classic
    renderer as it is (that conversion is its exposure), or Filament reading the lights back in
    candela at ``full_scale_lux`` with a camera exposed for the same full scale. (Diffuse only
    needs the model to carry ``render_filament.DIFFUSE_ONLY_FIELD`` = 0: the caller's MJCF.)"""
    if kind != "filament":
        return make_renderer(model, width, height, kind=kind)
    from lightcrew.sim.render_filament import CameraExposure

    exposure = CameraExposure.for_full_scale_lux(full_scale_lux)
    return make_renderer(
        model,
        width,
        height,
        kind="filament",
        exposure=exposure,
        full_scale_lux=full_scale_lux,
    )


def _check_offscreen_size(model: mujoco.MjModel, width: int, height: int) -> None:
    if width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    offwidth, offheight = model.vis.global_.offwidth, model.vis.global_.offheight
    if width > offwidth or height > offheight:
        raise ValueError(
            f"{width}x{height} exceeds the model's offscreen buffer {offwidth}x{offheight}: "
            'raise <visual><global offwidth="..." offheight="..."/> in the MJCF'
        )
