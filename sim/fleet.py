"""Compose a fleet: attach the airframe N times into a scene, then resolve every name to ids once.

Each UAV's names get the prefix ``"<name>/"`` (``leader/base``, ``key/motor1``, ``fill/spot``).
The scene keeps its own elements; its keyframes are dropped together with the airframe's (the
fleet's own state is set by :meth:`Fleet.reset`). The physics rate and integrator are the fleet's:
``implicitfast`` at ``physics_hz`` (the gimbal servos' damping wants the implicit integrator).

After compiling, the fleet is the one writer of its UAVs' part of the model and of the forces on
them: spot and camera optics (:meth:`Fleet.set_optics`), light intensities
(:attr:`Fleet.lights`), rotor thrust (:meth:`Fleet.scale_rotor_thrust`) and external pushes
(:meth:`Fleet.add_force`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import mujoco

from lightcrew.paths import quadrotor_xml, scenes_dir
from lightcrew.photometry import (
    DEFAULT_FULL_SCALE_LUX,
    DEFAULT_INTENSITY_CD,
    diffuse_from_candela,
)
from lightcrew.sim.airframe import Airframe
from lightcrew.sim.lights import SpotLights

Variant = Literal["camera", "light"]


def empty_scene() -> Path:
    """The bundled empty hall (``scenes/empty/scene.xml``): a floor, nothing else."""
    return scenes_dir() / "empty" / "scene.xml"


MOTOR_NAMES = ("motor1", "motor2", "motor3", "motor4")
ACTUATOR_NAMES = (*MOTOR_NAMES, "gimbal_yaw", "gimbal_pitch")
"""Actuators of one airframe in the order the flight controller's command uses."""


@dataclass(frozen=True)
class UavSpec:
    """One UAV to attach.

    - ``name``: unique prefix of its element names, e.g. ``"leader"`` or ``"fill"``.
    - ``variant``: ``"camera"`` or ``"light"`` payload (``assets/quadrotor/x500_<variant>.xml``).
    - ``position_m``: start position of the body origin, world ENU, m, (3,); the body origin is
      0.2 m above the skids, so ``z = 0.2`` stands on a floor at height 0 (``Fleet.reset`` with
      ``airborne=False``).
    - ``yaw_rad``: start heading, rad, counter-clockwise from east.
    - ``light_intensity_cd``: on-axis intensity of a light UAV's spotlight, candela.
    """

    name: str
    variant: Variant
    position_m: tuple[float, float, float] = (0.0, 0.0, 1.0)
    yaw_rad: float = 0.0
    light_intensity_cd: float = DEFAULT_INTENSITY_CD

    def __post_init__(self) -> None:
        if not self.name or "/" in self.name or not self.name.isidentifier():
            raise ValueError(f"UAV name {self.name!r} must be an identifier without '/'")
        if self.variant not in ("camera", "light"):
            raise ValueError(f"UAV {self.name}: variant must be 'camera' or 'light'")
        if len(self.position_m) != 3 or not all(math.isfinite(v) for v in self.position_m):
            raise ValueError(f"UAV {self.name}: position_m must be three finite numbers")
        if not math.isfinite(self.yaw_rad):
            raise ValueError(f"UAV {self.name}: yaw_rad must be finite")
        if not self.light_intensity_cd >= 0:
            raise ValueError(f"UAV {self.name}: light_intensity_cd must be >= 0")


@dataclass(frozen=True)
class UavHandle:
    """Ids of one attached UAV in the compiled model, resolved once. Never index by hand."""

    index: int
    spec: UavSpec
    airframe: Airframe
    body_id: int
    """The free body ``<name>/base``."""
    qpos_adr: int
    """Free joint: position (3) then quaternion w, x, y, z (4) at ``qpos[qpos_adr:]``."""
    qvel_adr: int
    """Free joint: world linear velocity (3) then body angular velocity (3)."""
    gimbal_yaw_qpos_adr: int
    gimbal_pitch_qpos_adr: int
    gimbal_yaw_dof_adr: int
    gimbal_pitch_dof_adr: int
    actuator_adr: int
    """First of the six actuators (motor1..4, gimbal_yaw, gimbal_pitch), contiguous."""
    act_adr: int
    """First of the four motor lag states in ``data.act``."""
    payload_body_id: int
    """``<name>/gimbal_pitch``: carries the camera or the spotlight."""
    camera_id: int | None
    light_id: int | None
    geom_ids: tuple[int, ...]
    collision_geom_ids: tuple[int, ...]

    @property
    def name(self) -> str:
        return self.spec.name


def _load_scene(scene: str | Path | mujoco.MjSpec | None) -> mujoco.MjSpec:
    if scene is None:
        scene = empty_scene()
    if isinstance(scene, mujoco.MjSpec):
        return scene
    path = Path(scene)
    if not path.is_file():
        raise FileNotFoundError(f"scene file not found: {path}")
    return mujoco.MjSpec.from_file(str(path))


def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


class Fleet:
    """A scene with N attached UAVs: the compiled model, its data and one :class:`UavHandle` per
    UAV. :class:`lightcrew.sim.loop.Simulation` steps ``data``; other users may make their own."""

    def __init__(
        self,
        model: mujoco.MjModel,
        uavs: tuple[UavHandle, ...],
        full_scale_lux: float = DEFAULT_FULL_SCALE_LUX,
    ) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.uavs = uavs
        self._by_name = {u.name: u for u in uavs}
        first = min((u.actuator_adr for u in uavs), default=0)
        self.actuator_slice = slice(first, first + len(ACTUATOR_NAMES) * len(uavs))
        """The UAVs' actuators: one contiguous block, UAV after UAV."""
        lit = [u for u in uavs if u.light_id is not None]
        self.lights = SpotLights(
            model,
            [u.light_id for u in lit],
            [u.spec.light_intensity_cd for u in lit],
            full_scale_lux,
        )
        """The light UAVs' spotlights (intensity in candela), fleet order."""

    @classmethod
    def build(
        cls,
        uavs: Sequence[UavSpec],
        scene: str | Path | mujoco.MjSpec | None = None,
        physics_hz: float = 500.0,
        full_scale_lux: float = DEFAULT_FULL_SCALE_LUX,
    ) -> Fleet:
        """Attach ``uavs`` into ``scene`` (an MJCF path, an ``MjSpec`` — consumed — or None for
        :func:`empty_scene`).

        ``full_scale_lux`` is the camera's exposure that maps candela to MuJoCo's light diffuse
        (``lightcrew.photometry``). Raises ValueError on duplicate names or a bad rate.
        """
        if not uavs:
            raise ValueError("a fleet needs at least one UAV")
        names = [u.name for u in uavs]
        if len(set(names)) != len(names):
            raise ValueError(f"UAV names must be unique, got {names}")
        if not (math.isfinite(physics_hz) and physics_hz > 0):
            raise ValueError(f"physics_hz must be > 0, got {physics_hz}")
        spec = _load_scene(scene)
        spec.option.timestep = 1.0 / physics_hz
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        for key in list(spec.keys):
            spec.delete(key)
        for u in uavs:
            # Attaching moves the child's elements into the scene: parse a fresh copy each time.
            child = mujoco.MjSpec.from_file(str(quadrotor_xml(u.variant)))
            frame = spec.worldbody.add_frame(pos=list(u.position_m), quat=_yaw_quat(u.yaw_rad))
            body = frame.attach_body(child.body("base"), f"{u.name}/", "")
            # The airframe file's body sits 0.2 m up (standing on a floor at z = 0): undo that so
            # that position_m is the body origin.
            body.pos = [0.0, 0.0, 0.0]
            if u.variant == "light":
                light = spec.light(f"{u.name}/spot")
                light.diffuse = [diffuse_from_candela(u.light_intensity_cd, full_scale_lux)] * 3
        for key in list(spec.keys):
            spec.delete(key)
        model = spec.compile()
        handles = tuple(_resolve(model, i, u) for i, u in enumerate(uavs))
        return cls(model, handles, full_scale_lux)

    def uav(self, name: str) -> UavHandle:
        """The handle of the UAV called ``name``; KeyError names the known ones."""
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"no UAV {name!r}; the fleet has {sorted(self._by_name)}") from None

    def set_optics(
        self, spot_cutoff_deg: float, spot_exponent: float, camera_fovy_deg: float
    ) -> None:
        """Every spotlight's cone half-angle (deg) and falloff, every camera's vertical FOV."""
        self.lights.set_optics(spot_cutoff_deg, spot_exponent)
        for u in self.uavs:
            if u.camera_id is not None:
                self.model.cam_fovy[u.camera_id] = camera_fovy_deg

    def scale_rotor_thrust(self, name: str, motor: int, factor: float) -> None:
        """Scale the thrust gain of rotor ``motor`` (1..4) of UAV ``name`` by ``factor``."""
        if not 1 <= motor <= len(MOTOR_NAMES):
            raise ValueError(f"motor must be 1..{len(MOTOR_NAMES)}, got {motor}")
        self.model.actuator_gainprm[self.uav(name).actuator_adr + motor - 1, 0] *= factor

    def add_force(self, name: str, force_n, data: mujoco.MjData | None = None) -> None:
        """Add a world force (3,) N on UAV ``name``'s body in ``data`` (default: :attr:`data`),
        held until taken off again (``add_force(name, -force_n)``)."""
        data = self.data if data is None else data
        data.xfrc_applied[self.uav(name).body_id, :3] += force_n

    def reset(self, data: mujoco.MjData | None = None, airborne: bool = True) -> None:
        """Start state of ``data`` (default: :attr:`data`): every UAV at its spec's pose, at rest,
        gimbal centred. ``airborne``: rotors already at hover thrust (motor lag states and
        ctrl), else all off. Scene joints keep ``qpos0``. Runs ``mj_forward``.
        """
        model = self.model
        data = self.data if data is None else data
        mujoco.mj_resetData(model, data)
        for u in self.uavs:
            a = u.qpos_adr
            data.qpos[a : a + 3] = u.spec.position_m
            data.qpos[a + 3 : a + 7] = _yaw_quat(u.spec.yaw_rad)
            data.qpos[u.gimbal_yaw_qpos_adr] = 0.0
            data.qpos[u.gimbal_pitch_qpos_adr] = 0.0
            hover = u.airframe.hover_thrust * u.airframe.rotor_thrust_max_n if airborne else 0.0
            data.ctrl[u.actuator_adr : u.actuator_adr + 4] = hover
            data.ctrl[u.actuator_adr + 4 : u.actuator_adr + 6] = 0.0
            data.act[u.act_adr : u.act_adr + 4] = hover
        mujoco.mj_forward(model, data)


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        raise ValueError(f"the compiled fleet has no {kind.name[6:].lower()} named {name!r}")
    return i


def _resolve(model: mujoco.MjModel, index: int, spec: UavSpec) -> UavHandle:
    p = f"{spec.name}/"
    body = _id(model, mujoco.mjtObj.mjOBJ_BODY, p + "base")
    free = model.body_jntadr[body]
    yaw_j = _id(model, mujoco.mjtObj.mjOBJ_JOINT, p + "gimbal_yaw")
    pitch_j = _id(model, mujoco.mjtObj.mjOBJ_JOINT, p + "gimbal_pitch")
    actuators = [_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, p + n) for n in ACTUATOR_NAMES]
    if actuators != list(range(actuators[0], actuators[0] + len(actuators))):
        raise ValueError(f"UAV {spec.name}: actuators must be contiguous in {ACTUATOR_NAMES} order")
    act_adr = int(model.actuator_actadr[actuators[0]])
    if [int(model.actuator_actadr[a]) for a in actuators[:4]] != list(range(act_adr, act_adr + 4)):
        raise ValueError(f"UAV {spec.name}: the four motors need contiguous lag states")
    bodies = [b for b in range(model.nbody) if model.body_rootid[b] == body]
    geoms = tuple(g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies)
    camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, p + "camera")
    light = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, p + "spot")
    return UavHandle(
        index=index,
        spec=spec,
        airframe=Airframe.from_model(model, body, tuple(actuators[:4])),
        body_id=body,
        qpos_adr=int(model.jnt_qposadr[free]),
        qvel_adr=int(model.jnt_dofadr[free]),
        gimbal_yaw_qpos_adr=int(model.jnt_qposadr[yaw_j]),
        gimbal_pitch_qpos_adr=int(model.jnt_qposadr[pitch_j]),
        gimbal_yaw_dof_adr=int(model.jnt_dofadr[yaw_j]),
        gimbal_pitch_dof_adr=int(model.jnt_dofadr[pitch_j]),
        actuator_adr=actuators[0],
        act_adr=act_adr,
        payload_body_id=_id(model, mujoco.mjtObj.mjOBJ_BODY, p + "gimbal_pitch"),
        camera_id=camera if camera >= 0 else None,
        light_id=light if light >= 0 else None,
        geom_ids=geoms,
        collision_geom_ids=tuple(
            g for g in geoms if model.geom_contype[g] or model.geom_conaffinity[g]
        ),
    )
