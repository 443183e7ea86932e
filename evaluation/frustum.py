"""Exact test of the followers' collision geoms against the leader camera's view frustum.

The view is a pyramid with its apex at the camera, the camera's optical axis (MuJoCo cameras
look along their -z, image up is +y) and the field of view of the mission's camera, cut at
``far_m``. It lives as a convex mesh geom in a small private model, together with a copy of
every follower collision geom (boxes, cylinders, capsules...); before each test the copies are
moved to the fleet's current geom poses and MuJoCo's own narrow phase (``mj_geomDistance``,
GJK/EPA) gives the signed distance of each geom to the pyramid: negative or zero means the geom
is (partly) in the shot. Occlusion by the scene is ignored: a light behind a pillar counts as
in view, which is the safe side.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

from lightcrew.sim.fleet import Fleet, UavHandle

DEFAULT_FAR_M = 60.0


def frustum_vertices(half_h_rad: float, half_v_rad: float, far_m: float) -> np.ndarray:
    """Apex and four far corners of the view pyramid in the camera frame (5, 3), m.

    Camera frame as MuJoCo's: x right, y up, looking along -z.
    """
    x, y = far_m * math.tan(half_h_rad), far_m * math.tan(half_v_rad)
    return np.array([[0, 0, 0], [-x, -y, -far_m], [x, -y, -far_m], [x, y, -far_m], [-x, y, -far_m]])


class FrustumProbe:
    """Signed distance of each follower's collision geoms to the leader camera's view pyramid.

    ``half_h_rad`` / ``half_v_rad``: half-angles of the field of view. ``followers``: the UAVs
    tested (default: every UAV without a camera).
    """

    def __init__(
        self,
        fleet: Fleet,
        camera_id: int,
        half_h_rad: float,
        half_v_rad: float,
        followers: Sequence[UavHandle] | None = None,
        far_m: float = DEFAULT_FAR_M,
    ) -> None:
        self.fleet_model = fleet.model
        self.camera_id = int(camera_id)
        self.followers = tuple(
            followers if followers is not None else [u for u in fleet.uavs if u.camera_id is None]
        )
        spec = mujoco.MjSpec()
        spec.option.timestep = 1.0
        mesh = spec.add_mesh()
        mesh.name = "view_frustum"
        mesh.uservert = frustum_vertices(half_h_rad, half_v_rad, far_m).ravel().tolist()
        body = spec.worldbody.add_body(name="camera", mocap=True)
        body.add_geom(
            name="frustum",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname="view_frustum",
            contype=0,
            conaffinity=0,
        )
        self._sources: list[int] = []
        self.owner: list[str] = []
        m = fleet.model
        for uav in self.followers:
            for g in uav.collision_geom_ids:
                kind = mujoco.mjtGeom(int(m.geom_type[g]))
                if kind in (
                    mujoco.mjtGeom.mjGEOM_MESH,
                    mujoco.mjtGeom.mjGEOM_HFIELD,
                    mujoco.mjtGeom.mjGEOM_PLANE,
                    mujoco.mjtGeom.mjGEOM_SDF,
                ):
                    raise ValueError(f"UAV {uav.name}: frustum test supports primitive geoms only")
                copy = spec.worldbody.add_body(name=f"g{g}", mocap=True)
                copy.add_geom(type=kind, size=m.geom_size[g].tolist(), contype=0, conaffinity=0)
                self._sources.append(int(g))
                self.owner.append(uav.name)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._frustum = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "frustum")
        self._copies = [self._frustum + 1 + i for i in range(len(self._sources))]
        self._quats = np.zeros((1 + len(self._sources), 4))
        self.far_m = far_m

    def distances(self, data: mujoco.MjData, cap_m: float = 5.0) -> dict[str, float]:
        """Per follower: smallest signed distance of its collision geoms to the view, m.

        ``<= 0``: the follower is (partly) inside the view. Values above ``cap_m`` read ``cap_m``.
        """
        d = self.data
        quats = self._quats
        mat2quat = mujoco.mju_mat2Quat
        mat2quat(quats[0], data.cam_xmat[self.camera_id])
        for row, xmat in zip(quats[1:], data.geom_xmat[self._sources], strict=True):
            mat2quat(row, xmat)
        d.mocap_pos[0] = data.cam_xpos[self.camera_id]
        d.mocap_pos[1:] = data.geom_xpos[self._sources]
        d.mocap_quat[:] = quats
        mujoco.mj_kinematics(self.model, d)
        out: dict[str, float] = {uav.name: cap_m for uav in self.followers}
        distance, model, frustum = mujoco.mj_geomDistance, self.model, self._frustum
        for owner, copy in zip(self.owner, self._copies, strict=True):
            value = distance(model, d, frustum, copy, cap_m, None)
            if value < out[owner]:
                out[owner] = value
        return out
