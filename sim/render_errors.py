"""The error every renderer raises when its backend cannot start (shared by ``sim/render.py`` and
``sim/render_filament.py``)."""

from __future__ import annotations

from lightcrew.errors import LightcrewError


class RenderBackendError(LightcrewError):
    """No offscreen renderer: the message names the backend (MUJOCO_GL, Vulkan) and the fix."""
