"""The spotlights' intensity in a compiled model: the one place that writes it.

MuJoCo renders a light's ``diffuse`` (and its ``specular`` highlight); the photometric model
(:mod:`lightcrew.photometry`) maps candela to diffuse through the camera's exposure
``full_scale_lux``. :class:`SpotLights` sets an intensity in candela (diffuse and specular
together) and reads it back, so that the dimmer, the fleet and the metrics agree on it.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from lightcrew.photometry import DEFAULT_FULL_SCALE_LUX, candela_from_diffuse


class SpotLights:
    """The lights ``light_ids`` of ``model``, each with its maximum on-axis intensity ``max_cd``
    (one value for all, or one per light): the specular highlight found in the model is the
    one at that maximum, and scales with the intensity."""

    def __init__(
        self,
        model: mujoco.MjModel,
        light_ids: Sequence[int],
        max_cd: float | Sequence[float],
        full_scale_lux: float = DEFAULT_FULL_SCALE_LUX,
    ) -> None:
        self.model = model
        self.light_ids = np.asarray(light_ids, dtype=int)
        self.max_cd = np.broadcast_to(np.asarray(max_cd, dtype=float), self.light_ids.shape)
        self.full_scale_lux = full_scale_lux
        self._row = {int(light): row for row, light in enumerate(self.light_ids)}
        self._specular_at_max = model.light_specular[self.light_ids].copy()

    def set_intensity_cd(self, light_ids: Sequence[int], intensity_cd: np.ndarray) -> None:
        """Give each light of ``light_ids`` its ``intensity_cd`` (same order), cd."""
        ids = np.asarray(light_ids, dtype=int)
        rows = [self._row[int(light)] for light in ids]
        intensity = np.asarray(intensity_cd, dtype=float)
        self.model.light_diffuse[ids] = (intensity / self.full_scale_lux)[:, None]
        specular = self._specular_at_max[rows]
        self.model.light_specular[ids] = specular * (intensity / self.max_cd[rows])[:, None]

    def intensity_cd(self, light_id: int) -> float:
        """The on-axis intensity light ``light_id`` renders with now, cd."""
        diffuse = float(self.model.light_diffuse[light_id][0])
        return candela_from_diffuse(diffuse, self.full_scale_lux)

    def set_optics(self, cutoff_deg: float, exponent: float) -> None:
        """Every light's cone half-angle (deg) and falloff exponent."""
        for light in self.light_ids:
            self.model.light_cutoff[light] = cutoff_deg
            self.model.light_exponent[light] = exponent
