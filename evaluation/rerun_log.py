"""Rerun recording of a run (``recording.rrd``, rerun-sdk), on the timeline ``sim_time`` (s).

Entities:

- ``world/scene/<geom>`` (static): the scene's collision geometry: boxes, spheres/ellipsoids,
  capsules and cylinders as themselves, convex meshes as triangle meshes, planes as a 20 m
  square;
- ``world/uav/<name>``: each UAV's pose (Transform3D) with a point marker; ``world/trail/<name>``
  its flown path so far; ``world/plan/<name>``: its current MPC plan over the horizon;
- ``camera/image``: the leader camera's frames (when video is on);
- ``metrics/<name>``: time series (clearance, separation, view distance, tracking errors).

The recording id is derived from the mission and seed, so a rerun of the same run has the same
id. Load a file back with ``rerun.chunk.RrdReader(path)`` or view it with ``rerun recording.rrd``.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import rerun as rr

from lightcrew.evaluation.flight_metrics import MetricsSample

TRAIL_MAX_POINTS = 5000
PLANE_HALF_SIZE_M = 10.0


def _rgba(model: mujoco.MjModel, geom: int) -> list[int]:
    rgba = np.clip(model.geom_rgba[geom], 0.0, 1.0)
    return [int(255 * c) for c in (*rgba[:3], max(rgba[3], 0.35))]


def _quat_xyzw(xmat: np.ndarray) -> rr.Quaternion:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.asarray(xmat, dtype=float).ravel())
    return rr.Quaternion(xyzw=[quat[1], quat[2], quat[3], quat[0]])


class RerunLog:
    """Writes the run's recording to ``path`` as it flies."""

    def __init__(self, path: Path, recording_name: str) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.stream = rr.RecordingStream("lightcrew", recording_id=recording_name)
        self.stream.save(str(self.path))
        self.stream.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._trails: dict[str, list[np.ndarray]] = {}
        self.entities: set[str] = set()

    def _log(self, entity: str, archetype, static: bool = False) -> None:
        self.stream.log(entity, archetype, static=static)
        self.entities.add(entity)

    def log_scene(self, model: mujoco.MjModel, geoms, planes=()) -> None:
        """The static collision geometry of the scene (geom ids of ``model``)."""
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        kinds = mujoco.mjtGeom
        for g in (*planes, *geoms):
            g = int(g)
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom_{g}"
            entity = f"world/scene/{name}"
            centre = data.geom_xpos[g]
            rotation = _quat_xyzw(data.geom_xmat[g])
            size = model.geom_size[g]
            colour = _rgba(model, g)
            kind = int(model.geom_type[g])
            if kind == kinds.mjGEOM_BOX:
                archetype = rr.Boxes3D(
                    centers=[centre], half_sizes=[size], quaternions=[rotation], colors=[colour]
                )
            elif kind in (kinds.mjGEOM_SPHERE, kinds.mjGEOM_ELLIPSOID):
                radii = [size[0]] * 3 if kind == kinds.mjGEOM_SPHERE else size
                archetype = rr.Ellipsoids3D(
                    centers=[centre], half_sizes=[radii], quaternions=[rotation], colors=[colour]
                )
            elif kind == kinds.mjGEOM_CAPSULE:
                base = centre - data.geom_xmat[g].reshape(3, 3)[:, 2] * size[1]
                archetype = rr.Capsules3D(
                    lengths=[2 * size[1]],
                    radii=[size[0]],
                    translations=[base],
                    quaternions=[rotation],
                    colors=[colour],
                )
            elif kind == kinds.mjGEOM_CYLINDER:
                archetype = rr.Cylinders3D(
                    lengths=[2 * size[1]],
                    radii=[size[0]],
                    centers=[centre],
                    quaternions=[rotation],
                    colors=[colour],
                )
            elif kind == kinds.mjGEOM_MESH:
                mesh = int(model.geom_dataid[g])
                start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
                local = model.mesh_vert[start : start + count]
                fstart, fcount = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
                faces = model.mesh_face[fstart : fstart + fcount]
                world = centre + local @ data.geom_xmat[g].reshape(3, 3).T
                archetype = rr.Mesh3D(
                    vertex_positions=world, triangle_indices=faces, albedo_factor=colour
                )
            elif kind == kinds.mjGEOM_PLANE:
                half = [PLANE_HALF_SIZE_M, PLANE_HALF_SIZE_M, 0.001]
                archetype = rr.Boxes3D(
                    centers=[centre],
                    half_sizes=[half],
                    quaternions=[rotation],
                    colors=[[120, 120, 120, 80]],
                )
            else:
                continue
            self._log(entity, archetype, static=True)

    def log_step(
        self, time_s: float, fleet, data: mujoco.MjData, plans, names, sample: MetricsSample
    ) -> None:
        """Poses, trails, current plans and the metrics series at ``time_s``."""
        self.stream.set_time("sim_time", duration=float(time_s))
        for uav in fleet.uavs:
            position = data.xpos[uav.body_id].copy()
            self._log(
                f"world/uav/{uav.name}",
                rr.Transform3D(translation=position, quaternion=_quat_xyzw(data.xmat[uav.body_id])),
            )
            self._log(f"world/uav/{uav.name}/marker", rr.Points3D([[0, 0, 0]], radii=[0.3]))
            trail = self._trails.setdefault(uav.name, [])
            trail.append(position)
            del trail[:-TRAIL_MAX_POINTS]
            self._log(f"world/trail/{uav.name}", rr.LineStrips3D([np.array(trail)]))
        for name in names.fleet:
            if name in plans:
                points = np.vstack([plans[name].start_pose[:3], plans[name].positions_m])
                self._log(f"world/plan/{name}", rr.LineStrips3D([points]))
        series = {
            "clearance_min_m": float(np.min(sample.clearance_m)),
            "separation_m": sample.separation_m,
            "leader_tracking_error_m": float(np.linalg.norm(sample.leader_m - sample.expert_m)),
        }
        for role, value in sample.frustum_m.items():
            series[f"view_distance_{role}_m"] = value
        for key, value in series.items():
            self._log(f"metrics/{key}", rr.Scalars([value]))

    def log_frame(self, time_s: float, image: np.ndarray) -> None:
        """One leader camera frame (H, W, 3) uint8."""
        self.stream.set_time("sim_time", duration=float(time_s))
        self._log("camera/image", rr.Image(image))

    def log_events(self, events) -> None:
        """The run's events (``t_s``, ``uav``, ``kind``, ``detail``) as text on the timeline."""
        for event in events:
            self.stream.set_time("sim_time", duration=float(event.t_s))
            level = (
                "WARN"
                if event.kind.startswith(("fault_", "lost_", "brake", "emergency"))
                else "INFO"
            )
            text = f"{event.uav or 'world'}: {event.kind} ({event.detail})"
            self._log("events", rr.TextLog(text, level=level))

    def close(self) -> None:
        """Flush everything to the file."""
        self.stream.flush()
        self.stream.disconnect()
