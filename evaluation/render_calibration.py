"""Calibration of each renderer's linear readout against the photometric model, at five points.

A white diffuse plane (albedo 1, no specular; 5 mm render grid, as the classic renderer lights
per vertex) and one spotlight of the airframe's intensity (``DEFAULT_INTENSITY_CD``, 5000 cd;
cutoff and exponent the airframe's) at five placements that vary distance, incidence and the
angle off the spot's axis (:data:`CALIBRATION_POINTS`). For each, the camera's exposure is
chosen as a photographer meters: its full scale is twice the illuminance the model predicts at
the measured point, so the point reads a level near 0.5 (clear of the classic renderer's 8-bit
floor and of clipping). The renderer draws the plane (``render_linear``: ``albedo * E /
full_scale_lux``), and the error is the median of measured / predicted - 1 over the pixels within
:data:`PATCH_RADIUS_M` of the point (the model evaluated per pixel on the ray-cast surface).

The light is written as the fleet writes a spotlight: ``diffuse = I / full_scale_lux``,
``attenuation = 0 0 1``, ``cutoff``, ``exponent``. The classic renderer has no exposure apart
from that conversion, so its ``diffuse`` carries the point's full scale; the Filament renderer
reads the light back in candela at the fleet's convention (``DEFAULT_FULL_SCALE_LUX``: diffuse
16.67 for 5000 cd, as the airframe asset) and exposes its camera
(:class:`~lightcrew.sim.render_filament.CameraExposure`) for the point's full scale. World frame
ENU, metres; the plane is z = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from lightcrew.evaluation import photometric_model as pm
from lightcrew.evaluation.light_renders import CameraPose
from lightcrew.photometry import (
    DEFAULT_CUTOFF_DEG,
    DEFAULT_EXPONENT,
    DEFAULT_INTENSITY_CD,
    diffuse_from_candela,
)
from lightcrew.sim.render import make_renderer

CALIBRATION_XML = """
<mujoco model="render_calibration">
  <visual>
    <headlight active="0" ambient="0 0 0" diffuse="0 0 0" specular="0 0 0"/>
    <global offwidth="{width}" offheight="{height}"/>
    <quality shadowsize="2048"/>
  </visual>
  <asset>
    <material name="white" rgba="1 1 1 1" specular="0" shininess="0" reflectance="0"/>
  </asset>
  <worldbody>
    <geom name="target" type="plane" size="0.5 0.5 0.005" material="white"/>
    <light name="spot" type="spot" pos="0 0 1" dir="0 0 -1" attenuation="0 0 1"
           ambient="0 0 0" specular="0 0 0" castshadow="false"/>
    <camera name="view" pos="0 -0.6 0.9"/>
  </worldbody>
</mujoco>
"""

PATCH_RADIUS_M = 0.01
"""Pixels whose surface point lies within this of the calibration point are measured, m."""

TARGET_LEVEL = 0.5
"""Level the model predicts at the point (the camera's exposure is chosen for it)."""


@dataclass(frozen=True)
class CalibrationPoint:
    """One placement: the light at ``light_m`` aimed at ``aim_m``, measured at ``point_m``
    (on the plane z = 0); ``label`` says what it varies."""

    label: str
    light_m: tuple[float, float, float]
    aim_m: tuple[float, float, float]
    point_m: tuple[float, float, float]


def off_axis_point(light_m: np.ndarray, aim_m: np.ndarray, angle_deg: float) -> tuple:
    """Point on the plane (along +x from the aim) seen ``angle_deg`` off the light's axis."""
    axis = (aim_m - light_m) / np.linalg.norm(aim_m - light_m)
    for x in np.linspace(0.0, 0.45, 4501):
        p = np.array([x, aim_m[1], 0.0])
        to = (p - light_m) / np.linalg.norm(p - light_m)
        if math.degrees(math.acos(np.clip(to @ axis, -1, 1))) >= angle_deg:
            return (float(x), float(aim_m[1]), 0.0)
    raise ValueError("off-axis point beyond the plane")


CALIBRATION_POINTS: tuple[CalibrationPoint, ...] = (
    CalibrationPoint("frontal 0.6 m", (0.0, 0.0, 0.6), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    CalibrationPoint("frontal 1.5 m", (0.0, 0.0, 1.5), (0.05, 0.05, 0.0), (0.05, 0.05, 0.0)),
    CalibrationPoint(
        "incidence 45 deg, 1.0 m",
        (-math.sqrt(0.5), 0.0, math.sqrt(0.5)),
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0),
    ),
    CalibrationPoint(
        "incidence 70 deg (20 deg grazing), 1.0 m",
        (-math.cos(math.radians(20)), 0.0, math.sin(math.radians(20))),
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0),
    ),
    CalibrationPoint(
        "20 deg off axis, frontal 1.0 m",
        (-0.1, 0.0, 1.0),
        (-0.1, 0.0, 0.0),
        off_axis_point(np.array([-0.1, 0.0, 1.0]), np.array([-0.1, 0.0, 0.0]), 20.0),
    ),
)


@dataclass(frozen=True)
class CalibrationResult:
    """One point measured by one renderer: ``predicted`` and ``measured`` median levels and
    ``error_pct`` (median of measured / predicted - 1 over the patch, %); ``pixels`` in the
    patch; ``intensity_cd`` of the light and the camera's ``full_scale_lux`` (its exposure)."""

    renderer: str
    label: str
    intensity_cd: float
    full_scale_lux: float
    predicted: float
    measured: float
    error_pct: float
    pixels: int


def calibration_model(width: int, height: int) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(CALIBRATION_XML.format(width=width, height=height))


def calibrate(
    kind: str,
    width: int = 320,
    height: int = 240,
    intensity_cd: float = DEFAULT_INTENSITY_CD,
    cutoff_deg: float = DEFAULT_CUTOFF_DEG,
    exponent: float = DEFAULT_EXPONENT,
    points: tuple[CalibrationPoint, ...] = CALIBRATION_POINTS,
) -> list[CalibrationResult]:
    """Measure ``points`` with renderer ``kind`` (``classic`` or ``filament``) and a spotlight of
    ``intensity_cd`` candela (``cutoff_deg``, ``exponent``)."""
    if not intensity_cd > 0:
        raise ValueError(f"intensity_cd must be > 0, got {intensity_cd}")
    model = calibration_model(width, height)
    data = mujoco.MjData(model)
    light_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, "spot")
    camera_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "view")
    target_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "target")
    camera = CameraPose.looking_at([0.0, -0.6, 0.9], [0.0, 0.0, 0.0], 50.0)
    model.cam_pos[camera_id] = camera.position_m
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(camera.xmat).reshape(9))
    model.cam_quat[camera_id] = quat
    model.cam_fovy[camera_id] = camera.fovy_deg
    model.light_cutoff[light_id] = cutoff_deg
    model.light_exponent[light_id] = exponent
    results = []
    with make_renderer(model, width, height, kind=kind) as renderer:
        mujoco.mj_kinematics(model, data)
        rays = pm.camera_ray_directions(camera.xmat, camera.fovy_deg, width, height)
        surface = pm.surface_points_through(model, data, camera.position_m, rays)
        for point in points:
            light = pm.Spotlight.aimed_at(
                np.array(point.light_m), np.array(point.aim_m),
                intensity_cd=intensity_cd, cutoff_deg=cutoff_deg, exponent=exponent,
            )  # fmt: skip
            at = np.array([point.point_m])
            point_lux = pm.unoccluded_illuminance_lux(light, at, np.array([[0.0, 0.0, 1.0]]))[0]
            full_scale = float(point_lux / TARGET_LEVEL)
            model.light_pos[light_id] = light.position_m
            model.light_dir[light_id] = light.direction
            if kind == "filament":
                from lightcrew.sim.render_filament import CameraExposure

                model.light_diffuse[light_id] = diffuse_from_candela(intensity_cd)
                renderer.set_exposure(CameraExposure.for_full_scale_lux(full_scale))
            else:  # the classic renderer's exposure is the diffuse conversion itself
                model.light_diffuse[light_id] = diffuse_from_candela(intensity_cd, full_scale)
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            renderer.update_scene(data, camera=camera_id)
            measured = np.asarray(renderer.render_linear(), dtype=float).reshape(-1)
            near = (surface.geom_ids == target_id) & (
                np.linalg.norm(surface.points_m - at, axis=-1) < PATCH_RADIUS_M
            )
            lux = pm.unoccluded_illuminance_lux(
                light, surface.points_m[near], surface.normals[near]
            )
            predicted = lux / full_scale  # albedo 1
            ratio = measured[near] / predicted
            results.append(
                CalibrationResult(
                    renderer=kind,
                    label=point.label,
                    intensity_cd=float(intensity_cd),
                    full_scale_lux=full_scale,
                    predicted=float(np.median(predicted)),
                    measured=float(np.median(measured[near])),
                    error_pct=float(100.0 * (np.median(ratio) - 1.0)),
                    pixels=int(near.sum()),
                )
            )
    return results


def main() -> None:
    for kind in ("classic", "filament"):
        for r in calibrate(kind):
            print(
                f"{kind:9} {r.label:42} I={r.intensity_cd:.0f} cd  full scale "
                f"{r.full_scale_lux:7.0f} lx  model {r.predicted:.4f}  "
                f"render {r.measured:.4f}  error {r.error_pct:+6.2f} %  ({r.pixels} px)"
            )


if __name__ == "__main__":
    main()
