"""The lighting gate of a finished run folder (``trajectories/``, ``metrics.json``): the camera's
and the lamps' poses by the bundled airframe's forward kinematics (:func:`payload_poses`), the
roles each follower flew from the run's events (:func:`roles_from_events`), the sampled flight
(:func:`flight_from_run_folder`) and its gate (:func:`lighting_gate_from_run_folder`).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from functools import cache
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.evaluation.gate_mission import lighting_gate_for_mission
from lightcrew.evaluation.gate_types import FlightSeries, GateParams, LightTrack, SegmentHeld
from lightcrew.mission.loader import LEADER, Mission
from lightcrew.mission.types import Fault
from lightcrew.paths import quadrotor_xml
from lightcrew.sim.scene import SceneInfo

OUT_EVENTS = {"mpc_halted": "halted", "emergency_land": "halted"}
LOST_EVENTS = {"lost_plan_timeout", "lost_off_plan"}
BACK_EVENTS = {"mpc_resumed": "halted", "rejoined": "lost"}
"""Crew events (metrics.json ``events``) that take a follower out of the formation and bring
it back: a halted or lost follower flies no role (the crew's rule: the dimmer and the lost-role
policy treat it as out)."""


# ----------------------------------------------------------------------------- from a run folder


@cache
def _airframe(variant: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(quadrotor_xml(variant)))


def _quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4), w first."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def _axis_angle_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations (T, 3, 3) by ``angle`` (T,) rad about the unit ``axis`` (3,)."""
    half = 0.5 * np.asarray(angle, dtype=float)
    quaternion = np.concatenate([np.cos(half)[:, None], np.sin(half)[:, None] * axis], axis=-1)
    return _quaternion_matrix(quaternion)


@cache
def _payload_chain(variant: str) -> tuple[tuple, np.ndarray, np.ndarray]:
    """The bundled airframe's bodies from the base to the payload: per body (pos, rotation,
    hinge axis, hinge anchor, joint name), then the payload's position and unit axis in the last
    body's frame (the lamp's ``dir``; the camera's −z)."""
    model = _airframe(variant)
    if variant == "light":
        body = int(model.light_bodyid[0])
        local_p, local_d = model.light_pos[0].copy(), model.light_dir[0].copy()
    else:
        body = int(model.cam_bodyid[0])
        local_p = model.cam_pos[0].copy()
        local_d = _quaternion_matrix(model.cam_quat[0]) @ np.array([0.0, 0.0, -1.0])
    root = int(model.jnt_bodyid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "root")])
    chain = []
    while body != root:
        chain.append(body)
        body = int(model.body_parentid[body])
    links = []
    for b in reversed(chain):
        joint = None
        if model.body_jntnum[b] > 1:
            raise ValueError(f"{variant} airframe: body {b} has more than one joint")
        if model.body_jntnum[b] == 1:
            j = int(model.body_jntadr[b])
            if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                raise ValueError(f"{variant} airframe: joint {j} is not a hinge")
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
            joint = (model.jnt_axis[j].copy(), model.jnt_pos[j].copy(), name)
        links.append((model.body_pos[b].copy(), _quaternion_matrix(model.body_quat[b]), joint))
    return tuple(links), local_p, local_d / np.linalg.norm(local_d)


def payload_poses(
    variant: str,
    position_m: np.ndarray,
    quaternion: np.ndarray,
    gimbal_yaw_rad: np.ndarray,
    gimbal_pitch_rad: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """World position (T, 3), m, and unit optical axis (T, 3) of the lamp (``variant`` "light")
    or the camera ("camera") of an airframe posed by its trajectory rows: body origin, body
    quaternion (w, x, y, z), gimbal joint angles (rad). The forward kinematics of the bundled
    model (``assets/quadrotor``, read from the MJCF), vectorised: the run's ``data.light_xpos``
    / ``cam_xpos``. Rows with a non-finite pose give NaN."""
    p = np.asarray(position_m, dtype=float).reshape(-1, 3)
    q = np.asarray(quaternion, dtype=float).reshape(-1, 4)
    angles = {
        "gimbal_yaw": np.nan_to_num(np.asarray(gimbal_yaw_rad, float).reshape(-1)),
        "gimbal_pitch": np.nan_to_num(np.asarray(gimbal_pitch_rad, float).reshape(-1)),
    }
    good = np.all(np.isfinite(p), -1) & np.all(np.isfinite(q), -1) & (np.abs(q).sum(-1) > 0)
    q = np.where(good[:, None], q, [1.0, 0.0, 0.0, 0.0])
    links, local_p, local_d = _payload_chain(variant)
    rotation, origin = _quaternion_matrix(q), np.where(good[:, None], p, 0.0)
    for pos, body_rotation, joint in links:
        origin = origin + rotation @ pos
        rotation = rotation @ body_rotation
        if joint is not None:
            axis, anchor, name = joint
            turn = _axis_angle_matrix(axis, angles[name])
            origin = origin + rotation @ anchor - (rotation @ turn) @ anchor
            rotation = rotation @ turn
    out_p, out_d = origin + rotation @ local_p, rotation @ local_d
    out_p[~good], out_d[~good] = np.nan, np.nan
    return out_p, out_d


def _payload_poses_mujoco(
    variant: str,
    position_m: np.ndarray,
    quaternion: np.ndarray,
    gimbal_yaw_rad: np.ndarray,
    gimbal_pitch_rad: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`payload_poses` by ``mj_kinematics`` + ``mj_camlight``, row by row (the reference
    the tests hold the vectorised chain to)."""
    model = _airframe(variant)
    data = mujoco.MjData(model)
    joint = {
        name: model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)]
        for name in ("root", "gimbal_yaw", "gimbal_pitch")
    }
    p = np.asarray(position_m, float).reshape(-1, 3)
    q = np.asarray(quaternion, float).reshape(-1, 4)
    jy = np.asarray(gimbal_yaw_rad, float).reshape(-1)
    jp = np.asarray(gimbal_pitch_rad, float).reshape(-1)
    out_p, out_d = np.full_like(p, np.nan), np.full_like(p, np.nan)
    root = joint["root"]
    for t in range(len(p)):
        data.qpos[root : root + 3] = p[t]
        data.qpos[root + 3 : root + 7] = q[t] / np.linalg.norm(q[t])
        data.qpos[joint["gimbal_yaw"]] = jy[t]
        data.qpos[joint["gimbal_pitch"]] = jp[t]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        if variant == "light":
            out_p[t], out_d[t] = data.light_xpos[0], data.light_xdir[0]
        else:
            out_p[t], out_d[t] = data.cam_xpos[0], -data.cam_xmat[0].reshape(3, 3)[:, 2]
    return out_p, out_d


def read_trajectory(folder: Path, uav: str):
    """``trajectories/<uav>.parquet`` (or ``.csv``) of a run folder as a pandas DataFrame."""
    import pandas as pd

    for suffix, reader in ((".parquet", pd.read_parquet), (".csv", pd.read_csv)):
        path = Path(folder) / "trajectories" / f"{uav}{suffix}"
        if path.exists():
            return reader(path)
    raise FileNotFoundError(f"{folder}: no trajectories/{uav}.parquet or .csv")


def roles_from_events(
    light_names: Sequence[str], time_s: np.ndarray, events: Iterable[Mapping[str, Any]]
) -> np.ndarray:
    """The role each light flies at each time (T, L), from a run's ``events`` (metrics.json
    entries or the run's ``RunEvent`` objects):
    its own name, changed by ``role_change`` (``detail`` "old → new"), None while it is out of
    the formation (``mpc_halted`` / ``emergency_land`` until ``mpc_resumed``; ``lost_*`` until
    ``rejoined``). An event at t applies from the sample at t on."""
    names = list(light_names)
    time = np.asarray(time_s, dtype=float)
    roles = np.empty((len(time), len(names)), dtype=object)
    for j, name in enumerate(names):
        roles[:, j] = name
    state = {n: {"role": n, "halted": False, "lost": False} for n in names}
    changes: list[tuple[float, str, dict]] = []
    for t_s, uav, kind, detail in sorted(map(_event_fields, events), key=lambda e: e[0]):
        if uav not in state:
            continue
        s = dict(state[uav])
        if kind == "role_change":
            new = detail.split("→")[-1].strip()
            s["role"] = None if new in ("", "None") else new
        elif kind in OUT_EVENTS:
            s[OUT_EVENTS[kind]] = True
        elif kind in LOST_EVENTS:
            s["lost"] = True
        elif kind in BACK_EVENTS:
            s[BACK_EVENTS[kind]] = False
        else:
            continue
        state[uav] = s
        changes.append((t_s, uav, s))
    for t, uav, s in changes:
        j = names.index(uav)
        role = None if s["halted"] or s["lost"] else s["role"]
        roles[time >= t - 1e-9, j] = role
    return roles


def _event_fields(event) -> tuple[float, str | None, str, str]:
    """(t, uav, kind, detail) of a metrics.json event (a mapping with ``t``) or a run's
    ``RunEvent`` (attributes ``t_s``, ``uav``, ``kind``, ``detail``)."""
    if isinstance(event, Mapping):
        t = event.get("t", event.get("t_s"))
        return float(t), event.get("uav"), str(event.get("kind", "")), str(event.get("detail", ""))
    return float(event.t_s), event.uav, str(event.kind), str(event.detail or "")


def flight_from_run_folder(
    run_dir: str | Path, mission: Mission, events: Iterable[Any] | None = None
) -> FlightSeries:
    """The gate's :class:`FlightSeries` from a finished run folder: the trajectory tables
    (``leader`` and one per follower role) through the airframes' kinematics, the roles from
    metrics.json's ``events`` (each light its own role when there is no metrics.json), the
    intensities from an ``intensity_cd`` column where the tables have one (else modelled).
    ``events``: the run's events when metrics.json is not written yet (a run in progress)."""
    folder = Path(run_dir)
    leader = read_trajectory(folder, LEADER)
    followers = list(dict.fromkeys(mission.formation.followers))
    tables = {name: read_trajectory(folder, name) for name in followers}
    count = min([len(leader), *(len(t) for t in tables.values())])
    time = leader["t_s"].to_numpy(float)[:count]
    for name, table in tables.items():
        if not np.allclose(table["t_s"].to_numpy(float)[:count], time, atol=1e-6):
            raise ValueError(f"{folder}: trajectories/{name} is not sampled with the leader's")

    def pose(table, variant):
        rows = table.iloc[:count]
        return payload_poses(
            variant,
            rows[["x_m", "y_m", "z_m"]].to_numpy(float),
            rows[["qw", "qx", "qy", "qz"]].to_numpy(float),
            rows["gimbal_joint_yaw_rad"].to_numpy(float),
            rows["gimbal_joint_pitch_rad"].to_numpy(float),
        )

    camera, _ = pose(leader, "camera")
    lights = []
    for name, table in tables.items():
        position, direction = pose(table, "light")
        intensity = (
            table["intensity_cd"].to_numpy(float)[:count] if "intensity_cd" in table else None
        )
        lights.append(LightTrack(name, position, direction, intensity))
    if events is None:
        metrics_path = folder / "metrics.json"
        events = (
            json.loads(metrics_path.read_text()).get("events", []) if metrics_path.exists() else []
        )
    roles = roles_from_events(followers, time, events)
    return FlightSeries(time, camera, tuple(lights), roles)


def lighting_gate_from_run_folder(
    run_dir: str | Path,
    mission: Mission,
    scene: SceneInfo,
    params: GateParams | None = None,
    faults: Iterable[Fault | Mapping[str, Any]] | None = None,
    obstacle_map: ObstacleMap | None = None,
) -> tuple[SegmentHeld, ...]:
    """The gate of a finished run folder (``trajectories/``, ``metrics.json``) of ``mission`` in
    ``scene``. ``faults`` default to metrics.json's ``faults.listed`` (mission and ``--fault``),
    else the mission's; ``obstacle_map`` to the scene's true map (``ObstacleMap.from_model``)."""
    folder = Path(run_dir)
    flight = flight_from_run_folder(folder, mission)
    if faults is None:
        metrics_path = folder / "metrics.json"
        listed = None
        if metrics_path.exists():
            listed = (json.loads(metrics_path.read_text()).get("faults") or {}).get("listed")
        faults = mission.faults if listed is None else listed
    if obstacle_map is None:
        obstacle_map = ObstacleMap.from_model(mujoco.MjModel.from_xml_path(str(scene.path)))
    return lighting_gate_for_mission(mission, scene, flight, obstacle_map, faults, params)


__all__ = [
    "BACK_EVENTS",
    "LOST_EVENTS",
    "OUT_EVENTS",
    "flight_from_run_folder",
    "lighting_gate_from_run_folder",
    "payload_poses",
    "read_trajectory",
    "roles_from_events",
]
