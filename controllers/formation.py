"""Formation geometry of the film crew (``../shared/method.md`` §5): where each light should be.

Pure NumPy, vectorised over leading axes. World frame ENU, z up, metres and radians.

Angle convention. With ``c`` the camera position, ``o`` the OoI target point and ``a`` the
horizontal unit vector from ``c`` towards ``o``, a light with role angle ``χ`` is placed at

    p = o − d · R_z(χ) · a        (at the OoI target height, plus an optional offset)

so ``χ = 0`` would put it on the camera axis between camera and OoI. A **positive** ``χ``
rotates counter-clockwise seen from above and puts the light on the camera's **right** (seen
from the camera looking at the OoI); a negative ``χ`` on its left. The paper's fill light was
the follower on the right: fill = +45°, key = −45°.

Roles per technique:

* ``three_point``: ``key`` −45°, ``fill`` +45°, ``back`` behind and above the OoI (rim light:
  bearing 180°, i.e. beyond the OoI from the camera, raised by ``back_elevation_deg``).
* ``side_light`` (raking light): ``key`` and ``side`` −90° (left), ``fill`` +90° (right), ``back``
  as in three-point lighting; the side lights sit
  beside the OoI close to the scanned plane, so their rays graze the surface.

Light distance follows from the requested illuminance of a point source,
``d = sqrt(I · cos(incidence) / E)`` (:func:`lightcrew.photometry.distance_for_illuminance`,
the renderer's inverse-square model), clipped to the mission's ``[min, max]``. The fill light
gets ``E / key_fill_ratio``. ``I`` is the mission's ``intensity_cd``: each light's maximum; in
flight :mod:`lightcrew.controllers.light_dimmer` sets each light's intensity from where it
actually is, so
that the planned illuminance (and the key:fill ratio) holds where the flown distance drifts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lightcrew.controllers.view_pyramid import side_normals
from lightcrew.photometry import distance_for_illuminance

TECHNIQUES = ("three_point", "side_light", "rti")
ROLES = ("key", "fill", "back", "side")

_ROLE_ANGLE_DEG = {
    "three_point": {"key": -45.0, "fill": 45.0, "back": 180.0},
    "side_light": {"key": -90.0, "side": -90.0, "fill": 90.0, "back": 180.0},
    # RTI: the one light flies its dome (controllers/light_dome.py); its formation place, on
    # the camera's side as a raking light's, stands in before the dome and for the gate's roles.
    "rti": {"key": -90.0, "side": -90.0, "fill": 90.0, "back": 180.0},
}


@dataclass(frozen=True)
class ViewClearance:
    """How far a light's place keeps out of the camera's view: the pyramid the MPC keeps the
    lights out of (half-angles with the pointing margin, rad) and the clearance of a light's
    body origin from it at which the MPC's view barrier stops acting (d_s plus the hull
    reach), m. Beyond the paper (docs/mpc.md): a place inside the barrier's reach is one the
    MPC cannot hold, so the light would settle wherever the barrier and the formation term
    balance, off its angle or distance."""

    half_h_rad: float
    half_v_rad: float
    clearance_m: float


@dataclass(frozen=True)
class FormationGeometry:
    """Tunable geometry of the lighting formation (defaults: the paper's angles)."""

    three_point_angle_deg: float = 45.0  # |χ| of key and fill in three-point lighting
    side_angle_deg: float = 90.0  # |χ| of side lights (raking light)
    back_elevation_deg: float = 60.0  # back light: elevation above the OoI target, seen from it
    light_height_offset_m: float = 0.0  # key/fill/side height above the OoI target height, m


def role_angle_rad(role: str, technique: str, geometry: FormationGeometry | None = None) -> float:
    """Role angle χ of a light (positive = camera's right), rad.

    Raises ValueError for an unknown technique or a role the technique does not use.
    """
    geometry = geometry or FormationGeometry()
    if technique not in _ROLE_ANGLE_DEG:
        raise ValueError(f"unknown technique {technique!r}: use one of {TECHNIQUES}")
    table = _ROLE_ANGLE_DEG[technique]
    if role not in table:
        raise ValueError(f"role {role!r} is not used by {technique!r}: use one of {tuple(table)}")
    nominal = table[role]
    if role == "back":
        return math.pi
    scale = (
        geometry.three_point_angle_deg if technique == "three_point" else geometry.side_angle_deg
    )  # side_light and rti
    return math.copysign(math.radians(scale), nominal)


def horizontal_unit(vector_m: np.ndarray) -> np.ndarray:
    """Horizontal (x, y, 0) unit vector of ``vector_m`` (..., 3); +x where it is vertical."""
    v = np.asarray(vector_m, dtype=float)
    h = np.concatenate([v[..., :2], np.zeros((*v.shape[:-1], 1))], axis=-1)
    norm = np.linalg.norm(h, axis=-1, keepdims=True)
    fallback = np.zeros_like(h)
    fallback[..., 0] = 1.0
    return np.where(norm > 1e-9, h / np.maximum(norm, 1e-12), fallback)


def light_direction(
    camera_m: np.ndarray,
    ooi_target_m: np.ndarray,
    role: str,
    technique: str,
    geometry: FormationGeometry | None = None,
) -> np.ndarray:
    """Unit vector from the OoI target towards the desired light position, (..., 3), world.

    Ignores ``light_height_offset_m`` (which depends on the distance); see
    :func:`desired_light_position`.
    """
    geometry = geometry or FormationGeometry()
    chi = role_angle_rad(role, technique, geometry)
    a = horizontal_unit(np.asarray(ooi_target_m, float) - np.asarray(camera_m, float))
    c, s = math.cos(chi), math.sin(chi)
    rotated = np.stack([c * a[..., 0] - s * a[..., 1], s * a[..., 0] + c * a[..., 1]], axis=-1)
    horizontal = -rotated
    if role == "back":
        el = math.radians(geometry.back_elevation_deg)
        return np.concatenate(
            [math.cos(el) * horizontal, np.full((*horizontal.shape[:-1], 1), math.sin(el))],
            axis=-1,
        )
    return np.concatenate([horizontal, np.zeros((*horizontal.shape[:-1], 1))], axis=-1)


def desired_light_position(
    camera_m: np.ndarray,
    ooi_target_m: np.ndarray,
    role: str,
    technique: str,
    distance_m: float | np.ndarray,
    geometry: FormationGeometry | None = None,
) -> np.ndarray:
    """Desired position of a light, ``o − d·R_z(χ)·a`` (plus height offset), (..., 3), world, m.

    ``camera_m`` and ``ooi_target_m`` broadcast over leading axes (e.g. the horizon's N points);
    ``distance_m`` is the light-to-target distance (scalar or broadcastable to the leading axes).
    """
    geometry = geometry or FormationGeometry()
    target = np.asarray(ooi_target_m, dtype=float)
    direction = light_direction(camera_m, target, role, technique, geometry)
    d = np.asarray(distance_m, dtype=float)[..., None]
    position = target + d * direction
    if role != "back" and geometry.light_height_offset_m != 0.0:
        position = position + np.array([0.0, 0.0, geometry.light_height_offset_m])
    return position


def light_distance_m(
    intensity_cd: float,
    target_lux: float,
    min_m: float,
    max_m: float,
    incidence_cos: float = 1.0,
) -> float:
    """Light-to-target distance giving ``target_lux``, clipped to ``[min_m, max_m]``, m.

    ``incidence_cos`` is the cosine between the surface normal and the direction to the light;
    grazing (side) light has a small cosine and therefore sits close, at ``min_m`` if needed.
    """
    if not 0 < min_m <= max_m:
        raise ValueError("need 0 < min_m <= max_m")
    d = distance_for_illuminance(intensity_cd, target_lux, max(incidence_cos, 0.0))
    return float(np.clip(d, min_m, max_m))


def role_illuminance_lux(role: str, target_lux: float, key_fill_ratio: float = 2.0) -> float:
    """Illuminance a role should deliver: the fill gets ``target_lux / key_fill_ratio``, lux."""
    if key_fill_ratio <= 0:
        raise ValueError("key_fill_ratio must be > 0")
    return target_lux / key_fill_ratio if role == "fill" else target_lux


def role_light_distance_m(
    camera_m: np.ndarray,
    ooi_target_m: np.ndarray,
    ooi_normal: np.ndarray,
    role: str,
    technique: str,
    intensity_cd: float,
    target_lux: float,
    min_m: float,
    max_m: float,
    key_fill_ratio: float = 2.0,
    geometry: FormationGeometry | None = None,
) -> float:
    """Distance for one light role from the requested illuminance at its incidence angle, m."""
    direction = light_direction(camera_m, ooi_target_m, role, technique, geometry)
    normal = np.asarray(ooi_normal, dtype=float)
    incidence_cos = float(np.dot(direction, normal / np.linalg.norm(normal)))
    lux = role_illuminance_lux(role, target_lux, key_fill_ratio)
    return light_distance_m(intensity_cd, lux, min_m, max_m, incidence_cos)


def gimbal_angles_to_target(
    position_m: np.ndarray, target_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Gimbal yaw (world heading, from +x towards +y) and pitch (positive up) aiming at a target.

    Vectorised over leading axes, rad. Pitch is the elevation of the line of sight.
    """
    d = np.asarray(target_m, dtype=float) - np.asarray(position_m, dtype=float)
    yaw = np.arctan2(d[..., 1], d[..., 0])
    pitch = np.arctan2(d[..., 2], np.hypot(d[..., 0], d[..., 1]))
    return yaw, pitch


def bearing_rad(position_m: np.ndarray, target_m: np.ndarray) -> np.ndarray:
    """Horizontal bearing from ``position_m`` to ``target_m`` (world yaw), rad, (...)."""
    return gimbal_angles_to_target(position_m, target_m)[0]


def distance_clear_of_view_m(
    camera_m: np.ndarray,
    target_m: np.ndarray,
    direction: np.ndarray,
    distance_m: np.ndarray,
    view: ViewClearance,
    distance_max_m: np.ndarray | float,
    offset_m: np.ndarray | None = None,
) -> np.ndarray:
    """The nearest distance ≥ ``distance_m`` along ``direction`` from ``target_m`` whose point
    clears the view pyramid (apex ``camera_m``, aimed at ``target_m``) by ``view.clearance_m``,
    at most ``distance_max_m`` (never below ``distance_m``), (N,) m; ``distance_m`` itself where
    it already clears or where no distance along the ray does (the MPC's barrier alone then
    decides). ``offset_m`` (N, 3): added to the place (height).

    The pyramid's signed distance ``s(d) = max_i (b_i + d·a_i)`` is piecewise linear along the
    ray (``n_i`` the side normals, ``b_i = n_i·(o + offset − c)``, ``a_i = n_i·u``), so the
    answer is ``min over a_i > 0 of (clearance − b_i)/a_i`` when ``s(d0)`` falls short.
    """
    camera = np.asarray(camera_m, dtype=float)
    target = np.asarray(target_m, dtype=float)
    look = target - camera
    yaw = np.arctan2(look[:, 1], look[:, 0])
    pitch = np.arctan2(look[:, 2], np.hypot(look[:, 0], look[:, 1]))
    normals = side_normals(yaw, pitch, view.half_h_rad, view.half_v_rad)  # (N, 4, 3)
    base = target - camera if offset_m is None else target + offset_m - camera
    b = np.einsum("nij,nj->ni", normals, base)
    a = np.einsum("nij,nj->ni", normals, np.asarray(direction, dtype=float))
    d0 = np.asarray(distance_m, dtype=float)
    clear = np.max(b + d0[:, None] * a, axis=-1) >= view.clearance_m
    with np.errstate(divide="ignore", invalid="ignore"):
        needed = np.where(a > 1e-9, (view.clearance_m - b) / a, np.inf)
    pushed = np.maximum(np.min(needed, axis=-1), d0)
    pushed = np.where(clear | ~np.isfinite(pushed), d0, pushed)
    return np.minimum(pushed, np.maximum(d0, distance_max_m))


def desired_light_positions_along(
    camera_m: np.ndarray,
    ooi_target_m: np.ndarray,
    ooi_normal: np.ndarray,
    role_angle: np.ndarray,
    elevation_rad: np.ndarray,
    role_lux: np.ndarray,
    distance_min_m: np.ndarray,
    distance_max_m: np.ndarray,
    intensity_cd: float,
    height_offset_m: float = 0.0,
    view: ViewClearance | None = None,
) -> np.ndarray:
    """:func:`desired_light_position` for N points at once, each with its own segment data.

    All arrays are per point, (N, 3) or (N,): role angle χ and elevation (rad), the role's
    illuminance (lux) and distance bounds (m). The distance follows from the illuminance at the
    light's incidence on the OoI surface; with ``view`` it is then lengthened, up to the
    distance bound, until the place clears the camera's view (:func:`distance_clear_of_view_m`:
    the light keeps its angle and the dimmer gives it more power). Returns (N, 3) world
    positions, m.
    """
    a = horizontal_unit(np.asarray(ooi_target_m) - np.asarray(camera_m))
    c, s = np.cos(role_angle), np.sin(role_angle)
    horizontal = -np.stack([c * a[:, 0] - s * a[:, 1], s * a[:, 0] + c * a[:, 1]], axis=-1)
    direction = np.concatenate(
        [np.cos(elevation_rad)[:, None] * horizontal, np.sin(elevation_rad)[:, None]], axis=-1
    )
    normal = np.asarray(ooi_normal, dtype=float)
    incidence = np.maximum(np.sum(direction * normal, axis=-1), 0.0)
    distance = np.clip(np.sqrt(intensity_cd * incidence / role_lux), distance_min_m, distance_max_m)
    offset = np.zeros_like(direction)
    offset[:, 2] = np.where(elevation_rad == 0.0, height_offset_m, 0.0)
    if view is not None:
        distance = distance_clear_of_view_m(
            camera_m, ooi_target_m, direction, distance, view, distance_max_m, offset
        )
    return np.asarray(ooi_target_m) + distance[:, None] * direction + offset
