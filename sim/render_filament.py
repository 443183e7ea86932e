"""MuJoCo's physically based renderer (Filament, ``mujoco.mjrf``) behind the renderer seam.

:class:`FilamentRenderer` draws the same ``MjModel``/``MjData`` as the classic renderer
(``sim/render.py``) and answers the same calls (``update_scene``, ``render``, ``render_linear``,
segmentation, ``close``), so the video and the light scores do not care which renderer drew a
frame. Built on ``mujoco.mjrf`` and ``mujoco.rendering.filament.model_scene.ModelScene``
directly: ``mujoco.rendering.filament.renderer`` needs Python >= 3.12 (``collections.abc.Buffer``).

Light in physical units. The fleet writes each spotlight as the classic renderer draws it,
``light_diffuse = I / full_scale_lux`` (``lightcrew.photometry``); this renderer reads the same
model back as ``I = max(diffuse) * full_scale_lux`` candela (lux for a directional light), colour
``diffuse / max(diffuse)``, and gives Filament that intensity, the cone of the photometric model
(:func:`filament_cone`: Filament has no ``cos^n`` falloff, its spot ramps between an inner and an
outer cone), a bulb radius of a real LED panel (soft shadows) and a range far beyond the scene
(Filament's range window would otherwise dim a light by 12 % at half its 10 m default).

Camera exposure. :class:`CameraExposure` (ISO, shutter, f-number -> EV100) is the leader's camera.
A white diffuse surface under ``E`` lux has luminance ``E / pi`` and reads, at exposure
``1 / (1.2 * 2^EV100)`` (Filament's, the saturation-based sensor model), the level
``E / full_scale_lux`` with ``full_scale_lux = 1.2 * pi * 2^EV100``: the classic renderer's
``full_scale_lux`` *is* a camera exposure, and the default camera (ISO 800, f/2.8, ~1/81 s,
EV100 6.31) is the one that matches its 300 lux.

Readouts. :meth:`FilamentRenderer.render` is the video frame: tone-mapped (PBR Neutral by default),
sRGB, 8 bits, at the camera's exposure. :meth:`FilamentRenderer.render_linear` is the
measurement: a float32 read-back (``PIXEL_FORMAT_R32F``) with post-processing off, scaled to the
camera's exposure, so ``level = albedo * E / full_scale_lux`` unclipped and unquantised. mjrf
reads back one float channel only (R32F, the red channel), so the linear readout is (H, W):
under white lights ``E = full_scale_lux * level / albedo_red``.

Backend: Vulkan (Mesa's lavapipe on a machine without a GPU, the vendor driver on a GPU).
Without ``libvulkan.so.1`` Filament aborts the process, so :func:`check_vulkan` looks first and
raises :class:`~lightcrew.sim.render.RenderBackendError` naming the packages to install. There is
no fallback to the classic renderer. Segmentation (geometry, not light) is drawn by a classic
renderer kept beside the Filament one.

One piece (over 400 lines): the Filament scene, its lights in candela, the exposure model and
the read-backs work around the same mjrf behaviours (documented inline).
"""

from __future__ import annotations

import copy
import ctypes
import glob
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np

from lightcrew.photometry import (
    DEFAULT_CUTOFF_DEG,
    DEFAULT_EXPONENT,
    DEFAULT_FULL_SCALE_LUX,
)
from lightcrew.sim.render_errors import RenderBackendError

DEBIAN_VULKAN_PACKAGES = ("libvulkan1", "mesa-vulkan-drivers")
"""Debian/Ubuntu packages of the Vulkan loader and Mesa's drivers (lavapipe runs on the CPU)."""

VULKAN_ICD_DIRS = (
    "/usr/share/vulkan/icd.d",
    "/etc/vulkan/icd.d",
    "/usr/local/share/vulkan/icd.d",
)

FILAMENT_DEFAULT_EV100 = math.log2(16.0**2 * 125.0)
"""EV100 of Filament's default camera (f/16, 1/125 s, ISO 100), which mjrf leaves in place:
measured, a white plane under E lux reads E / pi / (1.2 * 2^14.97) in the R32F read-back."""

DIFFUSE_ONLY_FIELD = "filament.phong.specular_multiplier"
"""MJCF ``<custom><numeric>`` that mjrf reads from the model: 0 draws no specular (diffuse only,
as the photometric model and the classic scoring lights)."""

LED_PANEL_BULB_RADIUS_M = 0.05
"""Radius of the light UAV's LED panel (~10 cm across): the penumbra of its shadows, m."""

LIGHT_RANGE_M = 100.0
"""Filament's light range: attenuation ``(1 - (d/range)^4)^2`` is 1 - 2e-4 at 10 m, 1 - 2e-5 at
6 m (the default 10 m range darkens a light at 5 m by 12 %), m."""

METER_LEVEL = 0.104
"""Linear level an averaging reflected-light meter (ISO 2720, K = 12.5 cd s/m^2) puts the metered
area at, in this sensor model: 12.5 / (1.2 * 100) (middle grey reads ~0.36 after sRGB)."""


SOFT_SHADOW_TYPE = "pcss"
"""``filament.shadows.type`` of soft shadows. Measured on lavapipe: "pcss" and "vsm" are read
("soft", "dpcf" are refused with a warning) but neither draws a penumbra from the bulb radius
(a box edge 1 m above the floor under a 0.1 m bulb stays one pixel sharp), and "pcss" costs
2-3x the frame time: so soft shadows are off by default."""


def _backend_error(reason: str) -> RenderBackendError:
    return RenderBackendError(
        f"cannot start MuJoCo's Filament renderer on Vulkan: {reason}. Fix: install the Vulkan "
        f"loader and Mesa's drivers (Debian/Ubuntu: apt-get install "
        f"{' '.join(DEBIAN_VULKAN_PACKAGES)}; lavapipe renders on the CPU, a GPU's own Vulkan "
        "driver is used where installed), or render with --renderer classic"
    )


def vulkan_icd_files() -> list[str]:
    """Vulkan driver manifests the loader will read (``VK_ICD_FILENAMES`` / ``VK_DRIVER_FILES``
    or the standard folders)."""
    listed = os.environ.get("VK_DRIVER_FILES") or os.environ.get("VK_ICD_FILENAMES")
    if listed:
        return [path for path in listed.split(os.pathsep) if os.path.isfile(path)]
    return sorted(path for folder in VULKAN_ICD_DIRS for path in glob.glob(f"{folder}/*.json"))


def check_vulkan() -> None:
    """Raise RenderBackendError unless mjrf imports, libvulkan.so.1 loads and a driver exists.

    Filament aborts the whole process (no exception) when the loader is missing, so this is
    checked before any context is made."""
    try:
        from mujoco import mjrf  # noqa: F401
    except ImportError as error:
        raise _backend_error(
            f"mujoco.mjrf does not import ({error}); it ships in the mujoco-studio wheel, a "
            "dependency of mujoco >= 4.0 (pip install 'mujoco>=4.0.1')"
        ) from error
    try:
        ctypes.CDLL("libvulkan.so.1")
    except OSError as error:
        raise _backend_error(f"the Vulkan loader libvulkan.so.1 is missing ({error})") from error
    if not vulkan_icd_files():
        raise _backend_error(
            f"no Vulkan driver manifest in {', '.join(VULKAN_ICD_DIRS)} (or VK_ICD_FILENAMES)"
        )


_CONTEXT: Any = None
_CONTEXT_LOG = ""


def _captured(call: Any) -> tuple[Any, str]:
    """Run ``call()`` with the process's stdout/stderr (file descriptors: Filament logs from C++)
    captured; the text is written back to stderr and returned."""
    import sys
    import tempfile

    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with tempfile.TemporaryFile(mode="w+b") as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            result = call()
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            log.seek(0)
            text = log.read().decode(errors="replace")
    sys.stderr.write(text)
    return result, text


def filament_context() -> Any:
    """The process's one ``mjrf.Context`` on Vulkan (made at first use, ~0.6-1 s; Filament
    engines are heavy, and every renderer shares this one)."""
    global _CONTEXT, _CONTEXT_LOG
    if _CONTEXT is None:
        check_vulkan()
        from mujoco import mjrf

        def make() -> Any:
            config = mjrf.ContextConfig(graphics_api=mjrf.GraphicsApi.GRAPHICS_API_VULKAN)
            return mjrf.Context(config)

        try:
            _CONTEXT, _CONTEXT_LOG = _captured(make)
        except Exception as error:  # any Vulkan failure: device, driver, context
            raise _backend_error(f"{type(error).__name__}: {error}") from error
    return _CONTEXT


def filament_device() -> str:
    """The Vulkan physical device Filament selected (from its log), or "" before a context."""
    for line in _CONTEXT_LOG.splitlines():
        if "Selected physical device" in line:
            start, end = line.find("'"), line.rfind("'")
            return line[start + 1 : end] if end > start else line.strip()
    return ""


@dataclass(frozen=True)
class CameraExposure:
    """The leader camera's exposure: ``iso`` (ISO arithmetic speed), ``shutter_s`` (s),
    ``f_number`` (N) and an exposure ``compensation_ev`` (stops, + brighter).

    ``ev100 = log2(N^2 / t * 100 / ISO) - compensation``; ``full_scale_lux`` is the illuminance
    at which a white diffuse surface saturates the sensor, ``1.2 * pi * 2^EV100`` (Filament's
    saturation-based model), the classic renderer's ``full_scale_lux``.
    """

    iso: float = 800.0
    shutter_s: float = 1.0 / 81.2
    f_number: float = 2.8
    compensation_ev: float = 0.0

    def __post_init__(self) -> None:
        for name in ("iso", "shutter_s", "f_number"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"camera exposure: {name} must be > 0, got {value}")
        if not math.isfinite(self.compensation_ev):
            raise ValueError("camera exposure: compensation_ev must be finite")

    @property
    def ev100(self) -> float:
        """Exposure value at ISO 100 of these settings, EV."""
        return (
            math.log2(self.f_number**2 / self.shutter_s * 100.0 / self.iso) - self.compensation_ev
        )

    @property
    def full_scale_lux(self) -> float:
        """Illuminance that brings a white diffuse surface to level 1 (saturation), lux."""
        return 1.2 * math.pi * 2.0**self.ev100

    @property
    def scale(self) -> float:
        """Linear level per cd/m^2 of scene luminance, 1 / (1.2 * 2^EV100)."""
        return 1.0 / (1.2 * 2.0**self.ev100)

    @staticmethod
    def for_full_scale_lux(
        full_scale_lux: float, iso: float = 800.0, f_number: float = 2.8
    ) -> CameraExposure:
        """The shutter time at ``iso`` and ``f_number`` whose full scale is ``full_scale_lux``."""
        if not full_scale_lux > 0:
            raise ValueError("full_scale_lux must be > 0")
        ev100 = math.log2(full_scale_lux / (1.2 * math.pi))
        return CameraExposure(iso, f_number**2 * 100.0 / (iso * 2.0**ev100), f_number)

    def metered(
        self,
        mean_level: float,
        target_level: float = METER_LEVEL,
        shutter_range_s: tuple[float, float] = (1.0 / 8000.0, 1.0 / 25.0),
    ) -> CameraExposure:
        """Auto-exposure: this camera after metering an area (the OoI) that reads
        ``mean_level`` (linear, at this exposure) — the shutter that brings it to
        ``target_level`` (an averaging meter's :data:`METER_LEVEL`; the light scores aim at
        0.4), ISO and aperture kept, the shutter clamped to ``shutter_range_s`` (a film
        camera at 25 fps cannot expose longer than 1/25 s)."""
        if not (mean_level > 0 and math.isfinite(mean_level)):
            return self
        shutter = self.shutter_s * target_level / mean_level
        shutter = min(max(shutter, shutter_range_s[0]), shutter_range_s[1])
        return replace(self, shutter_s=shutter)


DEFAULT_CAMERA_EXPOSURE = CameraExposure.for_full_scale_lux(DEFAULT_FULL_SCALE_LUX)
"""ISO 800, f/2.8, ~1/81 s (EV100 6.31): full scale 300 lux, as the classic renderer draws."""


def filament_spot_factor(
    off_axis_rad: np.ndarray | float, outer_deg: float, softness: float
) -> np.ndarray:
    """Filament's spot falloff as mjrf draws it (measured): 1 inside the inner cone,
    0 beyond ``outer_deg``, a squared linear ramp in cos between, inner = outer * (1 -
    softness)."""
    phi = np.abs(np.asarray(off_axis_rad, dtype=float))
    cos_outer = math.cos(math.radians(outer_deg))
    cos_inner = math.cos(math.radians(outer_deg * (1.0 - softness)))
    t = np.clip((np.cos(phi) - cos_outer) / max(cos_inner - cos_outer, 1e-4), 0.0, 1.0)
    return t * t


@dataclass(frozen=True)
class FilamentCone:
    """Filament's cone for a spot of the photometric model: ``outer_deg`` and ``softness``
    (mjrf ``set_cutoff`` / ``set_softness``), and the fit's worst relative error against
    ``cos^n`` inside the beam (model >= 50 % of on axis) and inside the field (>= 10 %)."""

    outer_deg: float
    softness: float
    beam_error: float
    field_error: float


_CONE_CACHE: dict[tuple[float, float], FilamentCone] = {}


def filament_cone(
    cutoff_deg: float = DEFAULT_CUTOFF_DEG, exponent: float = DEFAULT_EXPONENT
) -> FilamentCone:
    """The outer cone and softness with which Filament's falloff (:func:`filament_spot_factor`)
    best draws the photometric model's ``cos^n(phi)`` (0 beyond ``cutoff_deg``): the smallest
    worst relative error over the beam (the model >= 50 % of on axis, the IES beam angle), where
    a lamp aimed at an OoI puts it. Filament's ramp is quadratic in cos and cannot follow
    ``cos^n`` further out: for the airframe's 45 deg / n = 9 spot this is outer 41.2 deg,
    softness 0.98, within 1.7 % over the beam (0-22 deg; +0.2 % at 20 deg), then darker than
    the model: -6 % at 25 deg, -23 % at 30 deg, dark beyond 41 deg where the model has 1-5 %.
    (A least-squares fit weighted by flux, outer 43 deg, was 5 % bright at 20 deg.)"""
    key = (round(float(cutoff_deg), 6), round(float(exponent), 6))
    if key in _CONE_CACHE:
        return _CONE_CACHE[key]
    if exponent <= 0.0:
        cone = FilamentCone(float(cutoff_deg), 0.0, 0.0, 0.0)
    else:
        phi = np.radians(np.linspace(0.0, cutoff_deg, 451))
        model = np.cos(phi) ** exponent
        beam, field = model >= 0.5, model >= 0.1
        outer = np.linspace(0.5 * cutoff_deg, min(89.0, 1.5 * cutoff_deg), 401)[:, None, None]
        softness = np.linspace(0.0, 1.0, 51)[None, :, None]
        cos_outer = np.cos(np.radians(outer))
        cos_inner = np.cos(np.radians(outer * (1.0 - softness)))
        ramp = (np.cos(phi[beam]) - cos_outer) / np.maximum(cos_inner - cos_outer, 1e-4)
        cost = np.max(np.abs(np.clip(ramp, 0.0, 1.0) ** 2 / model[beam] - 1.0), axis=-1)
        i, j = np.unravel_index(int(np.argmin(cost)), cost.shape)
        best = filament_spot_factor(phi, float(outer[i, 0, 0]), float(softness[0, j, 0]))
        cone = FilamentCone(
            float(outer[i, 0, 0]),
            float(softness[0, j, 0]),
            float(np.max(np.abs(best[beam] / model[beam] - 1.0))),
            float(np.max(np.abs(best[field] / model[field] - 1.0))),
        )
    _CONE_CACHE[key] = cone
    return cone


@dataclass(frozen=True)
class FilamentLook:
    """How the Filament renderer draws: ``tone_mapper`` of the video frames (``pbr_neutral``,
    Khronos' tone mapper that keeps base colours, what a restorer compares; ``aces``,
    ``aces_legacy``, ``filmic``, ``linear``), ``soft_shadows`` (PCF-filtered shadows whose
    penumbra follows ``bulb_radius_m``, the lamp's radius, m), ``shadow_map_size`` (texels per
    side; None: the model's ``visual/quality/shadowsize``), ``light_range_m`` (Filament's light
    range, m), ``msaa`` samples (1: off), ``linear_rgba``: read the MJCF ``rgba`` of materials and
    geoms as linear reflectance, as the classic renderer and the photometric model do (mjrf
    decodes them as sRGB: a grey of 0.5 reflects 0.214; textures stay sRGB).

    Specular: mjrf turns MuJoCo's Phong ``specular`` (0.5 for a geom without a material) into a
    PBR reflectance, which adds a colour-blind offset (+0.016 level under a light and camera
    overhead: a 0.05 grey read 1.7x, a white 0.94x); a model carrying the MJCF field
    ``<custom><numeric name="filament.phong.specular_multiplier" data="0"/>`` is drawn diffuse
    only (read from the model itself, not from ``Scene.configure_from_model``; measured: then
    linear in ``rgba`` within 1 %). The scoring scene adds it (:data:`DIFFUSE_ONLY_FIELD`).

    Measuring is :meth:`FilamentRenderer.render_linear`, not an 8-bit frame: with linear tone
    mapping, linear output (``filament.cg.output_color_space``) and no dithering, the RGB8 frame
    read 2.0x the R32F level mid-range and 1.93x at 0.9 (measured), so it is no linear readout."""

    tone_mapper: str = "pbr_neutral"
    soft_shadows: bool = False
    bulb_radius_m: float = LED_PANEL_BULB_RADIUS_M
    shadow_map_size: int | None = None
    light_range_m: float = LIGHT_RANGE_M
    msaa: int = 1
    linear_rgba: bool = True

    def __post_init__(self) -> None:
        if self.tone_mapper not in ("aces", "aces_legacy", "filmic", "pbr_neutral", "linear"):
            raise ValueError(f"unknown tone mapper {self.tone_mapper!r}")
        if not self.bulb_radius_m >= 0 or not self.light_range_m > 0 or self.msaa < 1:
            raise ValueError("need bulb_radius_m >= 0, light_range_m > 0 and msaa >= 1")


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """sRGB transfer function of linear values in [0, 1] (IEC 61966-2-1)."""
    x = np.clip(np.asarray(linear, dtype=float), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1.0 / 2.4) - 0.055)


def _options_model(exposure_ev: float, look: FilamentLook, shadow_map_size: int) -> Any:
    """A model holding only the ``filament.*`` custom fields that ``Scene.configure_from_model``
    reads (exposure compensation, tone mapping, shadows): the scene's options without touching
    the caller's compiled model."""
    shadow = (
        f'<text name="filament.shadows.type" data="{SOFT_SHADOW_TYPE}"/>'
        if look.soft_shadows
        else ""
    )
    xml = (
        "<mujoco><custom>"
        f'<numeric name="filament.cg.exposure" data="{exposure_ev:.6f}"/>'
        f'<text name="filament.cg.tone_mapping" data="{look.tone_mapper}"/>'
        f"{shadow}"
        f'<numeric name="filament.shadows.map_size" data="{int(shadow_map_size)}"/>'
        "</custom></mujoco>"
    )
    return mujoco.MjModel.from_xml_string(xml)


class FilamentRenderer:
    """Filament (``mujoco.mjrf``, Vulkan) renderer of ``model``, ``width`` x ``height`` pixels.

    ``exposure``: the camera; ``full_scale_lux``: the photometric convention the model's light
    diffuse is written in (``lightcrew.photometry``: ``diffuse = cd / full_scale_lux``), read
    back to candela; ``look``: tone mapping, shadows, lamp size; ``classic_factory``: makes the
    classic renderer that draws segmentation (``make_renderer`` passes it). Raises
    RenderBackendError when Vulkan or mjrf cannot start (never falls back). Use as a context
    manager.
    """

    kind = "filament"

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int,
        height: int,
        exposure: CameraExposure = DEFAULT_CAMERA_EXPOSURE,
        full_scale_lux: float = DEFAULT_FULL_SCALE_LUX,
        look: FilamentLook = FilamentLook(),
        classic_factory: Callable[[], Any] | None = None,
    ) -> None:
        if width <= 0 or height <= 0:
            raise ValueError(f"image size must be positive, got {width}x{height}")
        ctx = filament_context()
        from mujoco import mjrf
        from mujoco.rendering.filament.model_scene import ModelScene

        self._mjrf = mjrf
        self.model = model
        self.width, self.height = int(width), int(height)
        self.full_scale_lux = float(full_scale_lux)
        self.look = look
        self._ctx = ctx
        # mjrf reads a light whose model intensity is 0 (every light this project writes: the
        # classic renderer ignores light_intensity) in a legacy mode that scales set_intensity by
        # ~282 (measured); a private copy with intensity 1 keeps set_intensity in candela.
        self._own = copy.copy(model)
        self._own.light_intensity[self._own.light_intensity <= 0] = 1.0
        if look.linear_rgba:
            # mjrf decodes rgba as sRGB; encoding it here gives back the linear reflectance.
            # A geom with a material whose rgba is MuJoCo's default (0.5 0.5 0.5 1) shows the
            # material's colour: leave that default alone, or it would override the material.
            own = self._own
            own.mat_rgba[:, :3] = srgb_encode(own.mat_rgba[:, :3])
            default = np.all(np.isclose(own.geom_rgba, [0.5, 0.5, 0.5, 1.0]), axis=1)
            painted = ~(default & (own.geom_matid >= 0))
            own.geom_rgba[painted, :3] = srgb_encode(own.geom_rgba[painted, :3])
        # All True: the first update sets every geom that casts no shadow explicitly.
        self._castshadow = np.ones(model.ngeom, dtype=bool)
        try:
            self._scene = ModelScene(ctx, self._own)
        except Exception as error:
            raise _backend_error(
                f"building the scene failed: {type(error).__name__}: {error}"
            ) from error
        self._shadow_map_size = int(look.shadow_map_size or model.vis.quality.shadowsize or 2048)
        # Exposure as pre-exposure: every light is scaled by 2^(EV100_filament - EV100_camera)
        # under Filament's fixed default camera (mjrf exposes no camera exposure). For a scene
        # lit only by its lights this is the camera's exposure exactly, keeps the HDR buffers
        # near 1, and avoids ColorGrading's post-exposure, which amplified a ~7e-5 floor to
        # 48/255 and tinted greys pink (measured).
        self._scene.scene.configure_from_model(_options_model(0.0, look, self._shadow_map_size))
        self.set_exposure(exposure)
        if look.msaa > 1:
            self._scene.scene.set_msaa(look.msaa)
        self._mjv_scene = mujoco.MjvScene(model, maxgeom=10000)
        self._mjv_option = mujoco.MjvOption()
        self._camera = mjrf.Camera()
        self._headlight = (False, 0.0)
        self._data: mujoco.MjData | None = None
        self._rgb, self._rgb_read, self._rgb_target = self._target(
            mjrf.PixelFormat.PIXEL_FORMAT_RGB8, (self.height, self.width, 3), np.uint8
        )
        self._lin, self._lin_read, self._lin_target = self._target(
            mjrf.PixelFormat.PIXEL_FORMAT_R32F, (self.height, self.width), np.float32
        )
        self._segmentation = False
        self._classic: Any = None
        self._classic_factory = classic_factory
        self._cones: dict[tuple[float, float], FilamentCone] = {}

    # --- configuration -------------------------------------------------------------------

    def set_exposure(self, exposure: CameraExposure) -> None:
        """Expose the following frames (video and linear readout) with ``exposure``: from the
        next ``update_scene`` on."""
        self.exposure = exposure
        self._gain = 2.0 ** (FILAMENT_DEFAULT_EV100 - exposure.ev100)

    def _target(self, pixel_format: Any, shape: tuple[int, ...], dtype: type) -> tuple:
        mjrf = self._mjrf
        target = self._ctx.create_render_target(
            mjrf.RenderTargetConfig(width=self.width, height=self.height, color_format=pixel_format)
        )
        buffer = np.zeros(shape, dtype=dtype)
        read = mjrf.ReadRequest(target=target)
        read.set_buffer(buffer)
        return buffer, read, target

    # --- the mujoco.Renderer calls the project uses ---------------------------------------

    def update_scene(
        self,
        data: mujoco.MjData,
        camera: int | str | mujoco.MjvCamera = -1,
        scene_option: mujoco.MjvOption | None = None,
    ) -> None:
        """Take geoms, lights and the camera (id, name, or an MjvCamera) from ``data``."""
        model = self.model
        if isinstance(camera, str):
            camera_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
            if camera_id < 0:
                raise ValueError(f"the model has no camera {camera!r}")
            camera = camera_id
        if isinstance(camera, mujoco.MjvCamera):
            view = camera
        else:
            view = mujoco.MjvCamera()
            if int(camera) < 0:
                mujoco.mjv_defaultFreeCamera(model, view)
            else:
                view.type = mujoco.mjtCamera.mjCAMERA_FIXED
                view.fixedcamid = int(camera)
        option = scene_option or self._mjv_option
        mujoco.mjv_updateScene(
            model, data, option, None, view, mujoco.mjtCatBit.mjCAT_ALL, self._mjv_scene
        )
        # Mono view: the average of the two eyes (mjv places them +-ipd/2 apart), as mjr_render.
        eye = mujoco.mjv_averageCamera(self._mjv_scene.camera[0], self._mjv_scene.camera[1])
        self._camera = self._mjrf.Camera(
            pos=np.asarray(eye.pos, dtype=np.float32),
            forward=np.asarray(eye.forward, dtype=np.float32),
            up=np.asarray(eye.up, dtype=np.float32),
            frustum_center=eye.frustum_center,
            frustum_width=eye.frustum_width,
            frustum_bottom=eye.frustum_bottom,
            frustum_top=eye.frustum_top,
            frustum_near=eye.frustum_near,
            frustum_far=eye.frustum_far,
            orthographic=bool(eye.orthographic),
        )
        headlight = model.vis.headlight
        self._headlight = (
            bool(headlight.active) and float(np.max(headlight.diffuse)) > 0,
            float(np.max(headlight.diffuse)) * self.full_scale_lux * self._gain,
        )
        self._data = data
        self._view = view
        self._option = option
        self._sync_geoms()
        self._scene.update(data)
        self._apply_lights()

    def _sync_geoms(self) -> None:
        """Carry the live model's per-geom shadow casting over (the scoring scene turns the
        stand-in hulls' shadows off for one pass)."""
        live = self.model.geom_castshadow.astype(bool)
        changed = np.flatnonzero(live != self._castshadow)
        if changed.size == 0:
            return
        self._own.geom_castshadow[changed] = live[changed]
        for geom in changed:
            renderable = self._scene.get_renderable(mujoco.mjtObj.mjOBJ_GEOM, int(geom))
            if renderable is not None:
                renderable.set_cast_shadow(bool(live[geom]))
        self._castshadow = live.copy()

    def cone(self, cutoff_deg: float, exponent: float) -> FilamentCone:
        key = (float(cutoff_deg), float(exponent))
        if key not in self._cones:
            self._cones[key] = filament_cone(*key)
        return self._cones[key]

    def _apply_lights(self) -> None:
        """Each light in physical units from the model (ModelLights.update rewrites the
        intensity from ``light_intensity`` at every update, so this runs after it)."""
        model, look = self.model, self.look
        for i in range(model.nlight):
            light = self._scene.get_light(i)
            if light is None:
                continue
            diffuse = np.asarray(model.light_diffuse[i], dtype=float)
            peak = float(diffuse.max())
            active = bool(model.light_active[i]) and peak > 0
            light.set_active(active)
            if not active:
                continue
            light.set_color((diffuse / peak).astype(np.float32))
            light.set_intensity(peak * self.full_scale_lux * self._gain)
            light.set_cast_shadow(bool(model.light_castshadow[i]))
            light.set_bulb_radius(look.bulb_radius_m)
            light.set_shadow_map_size(self._shadow_map_size)
            if int(model.light_type[i]) == int(mujoco.mjtLightType.mjLIGHT_SPOT):
                cone = self.cone(float(model.light_cutoff[i]), float(model.light_exponent[i]))
                light.set_cutoff(cone.outer_deg)
                light.set_softness(cone.softness)
                light.set_range(look.light_range_m)
            elif int(model.light_type[i]) == int(mujoco.mjtLightType.mjLIGHT_POINT):
                light.set_range(look.light_range_m)

    def _draw(self, target: Any, read: Any, post_processing: bool, draw_mode: Any = None) -> None:
        if self._data is None:
            raise RuntimeError("call update_scene(data, camera) before render()")
        mjrf = self._mjrf
        request = mjrf.RenderRequest(
            scene=self._scene.scene,
            camera=self._camera,
            target=target,
            post_processing=post_processing,
            draw_mode=draw_mode or mjrf.DrawMode.DRAW_MODE_DEFAULT,
            skybox=False,
            haze=False,
            reflections=False,
            shadows=True,
            headlight=self._headlight[0],
            headlight_intensity=self._headlight[1],
        )
        request.viewport.left = 0
        request.viewport.bottom = 0
        request.viewport.width = self.width
        request.viewport.height = self.height
        frame = self._ctx.render([request], [read])
        self._ctx.wait_for_frame(frame)

    def render(self, out: np.ndarray | None = None) -> np.ndarray:
        """The frame the camera films: tone-mapped, sRGB, (H, W, 3) uint8; segmentation ids
        (H, W, 2) int32 as ``mujoco.Renderer`` when segmentation rendering is on."""
        if self._segmentation:
            return self._classic_renderer().render(out=out)
        self._draw(self._rgb_target, self._rgb_read, post_processing=True)
        if out is not None:
            out[...] = self._rgb
            return out
        return self._rgb.copy()

    def render_linear(self) -> np.ndarray:
        """Linear level of the red channel at the camera's exposure, (H, W) float32:
        ``albedo_red * E / full_scale_lux`` for a diffuse surface, unclipped (> 1 where the
        sensor would saturate), no tone mapping."""
        self._draw(self._lin_target, self._lin_read, post_processing=False)
        return self._lin.copy()

    # --- geometry passes (drawn by a classic renderer beside this one) ----------------------

    def _classic_renderer(self) -> Any:
        if self._classic is None:
            if self._classic_factory is None:
                raise RuntimeError(
                    "segmentation needs a classic renderer: make this renderer with "
                    "lightcrew.sim.render.make_renderer(..., kind='filament')"
                )
            self._classic = self._classic_factory()
        self._classic.update_scene(self._data, camera=self._view, scene_option=self._option)
        return self._classic

    def enable_segmentation_rendering(self) -> None:
        self._classic_renderer().enable_segmentation_rendering()
        self._segmentation = True

    def disable_segmentation_rendering(self) -> None:
        if self._classic is not None:
            self._classic.disable_segmentation_rendering()
        self._segmentation = False

    def close(self) -> None:
        """Free this renderer's Filament scene and targets (the shared context stays)."""
        if self._classic is not None:
            self._classic.close()
            self._classic = None
        self._scene = None  # type: ignore[assignment]
        self._rgb_read = self._lin_read = None

    def __enter__(self) -> FilamentRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
