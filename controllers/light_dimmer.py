"""In-flight dimmer of the light UAVs' spotlights: each light's intensity set from where it is.

The formation plans each light's distance from its requested illuminance with the inverse-square
model at the mission's ``intensity_cd`` (:mod:`lightcrew.controllers.formation`); the MPC, the
obstacles and the camera's view then move the lights, so at a fixed intensity the illuminance on
the OoI, and with it the key:fill ratio, drifts. As a film crew's dimmer board does,
:class:`LightDimmer` sets each spotlight's on-axis intensity during the flight from the light's
measured pose (``data.light_xpos``, ``data.light_xdir``) and the renderer's photometry
(:mod:`lightcrew.photometry`), whose gain of a light at a surface point is

    g = cos^n(φ) · max(cos θ, 0) / d²   (lux per candela; φ off the spot axis, θ the incidence)

* **Level** (the target point): the *reference* light (the key, else the side light, else the
  first) gets ``I = E / g`` at the OoI target on the OoI's normal, ``E`` its role's planned
  illuminance (:func:`~lightcrew.controllers.formation.role_illuminance_lux`: key, side, back
  ``target_lux``; fill ``target_lux / key_fill_ratio``).
* **Ratio** (the surface the camera films): on a statue or a pulpit the target's normal is not
  what the camera sees, and the key:fill ratio scored is a median over the OoI's pixels. Each
  other light ``j`` gets the effective gain ``g_ref(target) · median(g_j / g_ref)``, the median
  taken over samples of the OoI's visual mesh faces that face the camera and that both lights
  reach, weighted by their projected area (area · cos / distance² from the camera: the pixels
  they cover). Self-occlusion is ignored (no ray casts in the loop). An OoI without mesh faces
  (a mosaic of box tiles) is metered at the target alone.

The mission's ``intensity_cd`` is each light's **maximum**. When a light would need more,
``hold_ratio`` (default) dims every light by the same factor, so the ratios between the roles hold
and the exposure falls; without it each light is clipped alone. A light that cannot reach the
target (outside its cone, or behind the surface) keeps its maximum and does not set the common
factor. The intensity is set through the fleet's :class:`~lightcrew.sim.lights.SpotLights` (the
one writer of ``light_diffuse = I / full_scale_lux``, with the specular scaled by ``I / I_max``),
so renders and the light scores (which read ``light_diffuse``) use the intensity actually set.
World frame ENU, metres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import mujoco
import numpy as np

from lightcrew.controllers.formation import role_illuminance_lux
from lightcrew.sim.lights import SpotLights
from lightcrew.sim.scene import SceneInfo

if TYPE_CHECKING:
    from lightcrew.sim.loop import Simulation

DEFAULT_PERIOD_S = 0.5
"""Update period of the dimmer in a run, s (2 Hz, the MPC's rate: the lights' distances change
slowly; the runner also updates it at each scoring instant, so a scored frame sees the intensity
set for its own poses; a multiple of the 2 ms physics step)."""

MAX_SURFACE_SAMPLES = 2000
"""Mesh faces kept per OoI for the ratio (every k-th face)."""

MIN_GAIN_LUX_PER_CD = 1e-9
"""Below this gain (lux per candela) a light is taken not to reach the target."""

REFERENCE_ROLES = ("key", "side")
"""The light metered at the target point: the first of these roles flown, else the first light."""


@dataclass(frozen=True)
class DimmerSetting:
    """One light after an update: ``role``, the intensity set ``intensity_cd`` (cd), the one
    its planned illuminance needs ``required_cd`` (cd; inf when it cannot reach the target),
    ``planned_lux`` and the ``expected_lux`` it gives at ``intensity_cd`` with its effective gain
    (lux, unoccluded), and whether the maximum limited it, alone or through the common factor
    (``limited``)."""

    role: str
    intensity_cd: float
    required_cd: float
    planned_lux: float
    expected_lux: float
    limited: bool


@dataclass(frozen=True, eq=False)
class SurfaceSamples:
    """Faces of an OoI's visual meshes, one corner each: ``points_m`` (S, 3) world, m, that
    corner's smooth outward unit normal ``normals`` (S, 3) (what the renderer lights it along)
    and the face's area ``areas_m2`` (S,), m² (times the subsampling stride)."""

    points_m: np.ndarray
    normals: np.ndarray
    areas_m2: np.ndarray


def gains_lux_per_cd(
    light_m: np.ndarray,
    light_dir: np.ndarray,
    exponent: np.ndarray,
    cutoff_rad: np.ndarray,
    points_m: np.ndarray,
    normals: np.ndarray,
) -> np.ndarray:
    """Illuminance per candela of K spotlights (positions (K, 3), unit aims (K, 3), cos^n
    exponents and half-angles (K,), rad) at S surface points (S, 3) with unit outward normals
    (S, 3): ``cos^n φ · max(cos θ, 0) / d²``, (K, S) lux/cd (0 outside the cone or behind)."""
    points = np.asarray(points_m, dtype=float)
    light = np.asarray(light_m, dtype=float)
    to_light = light[:, None, :] - points[None, :, :]
    d2 = np.maximum(np.einsum("ksi,ksi->ks", to_light, to_light), 1e-18)
    inv_d = 1.0 / np.sqrt(d2)
    incidence = np.maximum(np.einsum("ksi,si->ks", to_light, np.asarray(normals, float)), 0.0)
    on_axis = -np.einsum("ksi,ki->ks", to_light, np.asarray(light_dir, float)) * inv_d
    inside = on_axis >= np.cos(np.asarray(cutoff_rad, dtype=float))[:, None]
    spot = np.where(inside, np.maximum(on_axis, 0.0) ** np.asarray(exponent)[:, None], 0.0)
    return spot * incidence * inv_d / d2


def weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    """Median of ``values`` (N,) with non-negative ``weights`` (N,); NaN when all are 0."""
    order = np.argsort(values)
    cumulative = np.cumsum(np.asarray(weights, float)[order])
    if not len(cumulative) or cumulative[-1] <= 0:
        return float("nan")
    return float(np.asarray(values)[order][np.searchsorted(cumulative, 0.5 * cumulative[-1])])


def camera_weights(camera_m: np.ndarray, samples: SurfaceSamples) -> np.ndarray:
    """Projected area of each face seen from ``camera_m`` (its share of the pixels), (S,)."""
    to_camera = np.asarray(camera_m, float) - samples.points_m
    d2 = np.maximum(np.sum(to_camera**2, axis=-1), 1e-18)
    facing = np.sum(to_camera * samples.normals, axis=-1) / np.sqrt(d2)
    return samples.areas_m2 * np.maximum(facing, 0.0) / d2


def effective_gains(
    target_gains: np.ndarray,
    sample_gains: np.ndarray | None,
    weights: np.ndarray | None,
    reference: int,
) -> np.ndarray:
    """Gains (K,) lux/cd the intensities are set with: the reference light's at the target, each
    other light's ``g_ref(target) · median(g_j / g_ref)`` over the weighted samples both reach
    (its own target gain when there are none)."""
    out = np.asarray(target_gains, dtype=float).copy()
    if sample_gains is None or weights is None:
        return out
    ref = sample_gains[reference]
    for j in range(len(out)):
        if j == reference:
            continue
        both = (ref > MIN_GAIN_LUX_PER_CD) & (sample_gains[j] > MIN_GAIN_LUX_PER_CD) & (weights > 0)
        if both.any():
            ratio = weighted_median(sample_gains[j][both] / ref[both], weights[both])
            out[j] = out[reference] * ratio
    return out


def dimmed_intensities_cd(
    planned_lux: Sequence[float],
    gains_lux_per_cd: Sequence[float],
    max_cd: float,
    hold_ratio: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """(intensities set, intensities required), (K,) cd, for lights of planned illuminance
    ``planned_lux`` (lux) and gains (lux/cd) under a common maximum ``max_cd`` (module doc: a
    light with no gain keeps the maximum; ``hold_ratio`` dims all by one factor)."""
    lux = np.asarray(planned_lux, dtype=float)
    gain = np.asarray(gains_lux_per_cd, dtype=float)
    reaches = gain > MIN_GAIN_LUX_PER_CD
    required = np.full(lux.shape, math.inf)
    required[reaches] = lux[reaches] / gain[reaches]
    scale = 1.0
    if hold_ratio and reaches.any():
        scale = min(1.0, float(np.min(max_cd / required[reaches])))
    intensity = np.full(lux.shape, float(max_cd))
    intensity[reaches] = np.minimum(scale * required[reaches], max_cd)
    return intensity, required


def ooi_surface_samples(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    body_name: str,
    max_samples: int = MAX_SURFACE_SAMPLES,
) -> SurfaceSamples | None:
    """Faces of the visual mesh geoms (groups 0-2) of ``body_name`` and the bodies below it,
    every k-th so that at most ``max_samples`` remain, posed as in ``data``; None without any."""
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body_name)
    if root < 0:
        return None
    points, normals, areas = [], [], []
    for g in range(model.ngeom):
        body = int(model.geom_bodyid[g])
        while body > 0 and body != root:
            body = int(model.body_parentid[body])
        mesh = int(model.geom_dataid[g])
        if body != root or model.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH or mesh < 0:
            continue
        if model.geom_group[g] > 2:
            continue
        face0, vert0, normal0 = (
            model.mesh_faceadr[mesh],
            model.mesh_vertadr[mesh],
            model.mesh_normaladr[mesh],
        )
        faces = model.mesh_face[face0 : face0 + model.mesh_facenum[mesh]]
        corner_normals = model.mesh_facenormal[face0 : face0 + model.mesh_facenum[mesh]]
        rotation = data.geom_xmat[g].reshape(3, 3)
        world = data.geom_xpos[g] + model.mesh_vert[vert0 : vert0 + model.mesh_vertnum[mesh]] @ (
            rotation.T
        )
        smooth = model.mesh_normal[normal0 : normal0 + model.mesh_normalnum[mesh]] @ rotation.T
        a, b, c = world[faces[:, 0]], world[faces[:, 1]], world[faces[:, 2]]
        cross = np.cross(b - a, c - a)
        area2 = np.linalg.norm(cross, axis=-1)
        # The renderer lights each vertex along its smooth normal: sample a corner with it.
        normal = smooth[corner_normals[:, 0]]
        normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
        keep = area2 > 0
        points.append(a[keep])
        normals.append(normal[keep])
        areas.append(0.5 * area2[keep])
    if not points:
        return None
    p, n, s = np.concatenate(points), np.concatenate(normals), np.concatenate(areas)
    stride = max(1, math.ceil(len(p) / max_samples))
    return SurfaceSamples(p[::stride], n[::stride], s[::stride] * stride)


def _reference_index(roles: Sequence[str | None]) -> int:
    """The light metered at the target: the first of :data:`REFERENCE_ROLES` flown, else the
    first light in the formation."""
    for wanted in REFERENCE_ROLES:
        if wanted in roles:
            return roles.index(wanted)
    return next((j for j, role in enumerate(roles) if role is not None), 0)


class DimmedSegment(Protocol):
    """What the dimmer reads of a mission segment (a ``lightcrew.mission.types.Segment``)."""

    ooi: str
    target_lux: float
    key_fill_ratio: float


class DimmedMission(Protocol):
    """What the dimmer reads of a mission (a ``lightcrew.mission.loader.Mission``): the fleet's
    full intensity (cd), whether dimming is on, and the segment active at a time."""

    @property
    def formation(self): ...  # .intensity_cd (cd), .dimming (bool)

    @property
    def segments(self) -> Sequence[DimmedSegment]: ...

    @property
    def path(self): ...  # .segment_index_at(t_s) -> int, .segments


class LightDimmer:
    """Sets ``lights`` (one per formation role of ``roles``, same order) from their poses in
    ``data`` every :meth:`update` (module doc), for the camera ``camera_id``; the lights'
    maximum is ``mission.formation.intensity_cd``. Off when the mission's ``formation.dimming``
    is."""

    def __init__(
        self,
        lights: SpotLights,
        mission: DimmedMission,
        scene: SceneInfo,
        roles: Sequence[str],
        camera_id: int,
        hold_ratio: bool = True,
        period_s: float = DEFAULT_PERIOD_S,
    ) -> None:
        if len(roles) != len(lights.light_ids):
            raise ValueError("one role per light id")
        self.lights = lights
        self.mission = mission
        self.roles = tuple(roles)
        self.light_ids = lights.light_ids
        self.camera_id = int(camera_id)
        self.hold_ratio = hold_ratio
        self.period_s = period_s
        self.max_cd = float(mission.formation.intensity_cd)
        self.enabled = bool(mission.formation.dimming)
        self.reference = _reference_index(self.roles)
        self._oois = [scene.ooi(s.ooi) for s in mission.segments]
        self._samples: dict[str, SurfaceSamples | None] = {}
        self.settings: tuple[DimmerSetting, ...] = ()

    def set_roles(self, roles: Sequence[str | None]) -> None:
        """The roles flown now (a follower may take over a lost key light); None for a light
        out of the formation, which is left as it is."""
        if len(roles) != len(self.light_ids):
            raise ValueError("one role per light id")
        self.roles = tuple(roles)
        self.reference = _reference_index(self.roles)

    def intensity_cd(self, role: str) -> float:
        """The intensity the light of ``role`` has now, cd."""
        return self.lights.intensity_cd(int(self.light_ids[self.roles.index(role)]))

    def update(self, data: mujoco.MjData, t_s: float) -> tuple[DimmerSetting, ...]:
        """Set every light for the segment active at ``t_s`` (s) from the light and camera poses
        in ``data`` (as of the last ``mj_step``/``mj_forward``); returns the settings (nothing
        changes when dimming is off)."""
        model = self.lights.model
        active = [j for j, role in enumerate(self.roles) if role is not None]
        if not self.enabled or not active:
            return ()
        index = self.mission.path.segment_index_at(t_s)
        segment = self.mission.path.segments[index]
        ooi = self._oois[index]
        if ooi.body not in self._samples:
            self._samples[ooi.body] = ooi_surface_samples(model, data, ooi.body)
        ids = self.light_ids[active]
        roles = [self.roles[j] for j in active]
        reference = active.index(self.reference) if self.reference in active else 0
        light_m, light_dir = data.light_xpos[ids], data.light_xdir[ids]
        exponent = model.light_exponent[ids].astype(float)
        cutoff = np.radians(model.light_cutoff[ids].astype(float))
        target = gains_lux_per_cd(
            light_m, light_dir, exponent, cutoff, ooi.target_m[None], ooi.normal[None]
        )[:, 0]
        samples = self._samples[ooi.body]
        sample_gains = weights = None
        if samples is not None and len(ids) > 1:
            sample_gains = gains_lux_per_cd(
                light_m, light_dir, exponent, cutoff, samples.points_m, samples.normals
            )
            weights = camera_weights(data.cam_xpos[self.camera_id], samples)
        gains = effective_gains(target, sample_gains, weights, reference)
        lux, ratio = segment.target_lux, segment.key_fill_ratio
        planned = [role_illuminance_lux(r, lux, ratio) for r in roles]
        intensity, required = dimmed_intensities_cd(planned, gains, self.max_cd, self.hold_ratio)
        self.lights.set_intensity_cd(ids, intensity)
        self.settings = tuple(
            DimmerSetting(
                role=r,
                intensity_cd=float(i),
                required_cd=float(q),
                planned_lux=float(e),
                expected_lux=float(i * g),
                limited=bool(i < q * (1.0 - 1e-9)),
            )
            for r, i, q, e, g in zip(roles, intensity, required, planned, gains, strict=True)
        )
        return self.settings

    def tick(self, sim: Simulation) -> None:
        """:meth:`update` as a :meth:`lightcrew.sim.loop.Simulation.every` task."""
        self.update(sim.data, sim.time_s)


__all__ = [
    "DimmerSetting",
    "LightDimmer",
    "SurfaceSamples",
    "dimmed_intensities_cd",
    "effective_gains",
    "gains_lux_per_cd",
    "ooi_surface_samples",
]
