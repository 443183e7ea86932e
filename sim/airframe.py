"""Physical constants of one attached airframe, read from the compiled model, and its mixer.

The flight controller knows the airframe only through :class:`Airframe`: the *nominal* mass and
inertia (read once, before any change to the model such as an unmodelled payload), the rotor
layout relative to the centre of mass, the rotors' yaw-moment coefficients and thrust limit.
:meth:`Airframe.allocate` is the control allocation (PX4's mixer): collective thrust and body
torques to four rotor thrusts, with saturation handled by priority (roll and pitch first, then
collective thrust, yaw last).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import NamedTuple

import mujoco
import numpy as np

from lightcrew.paths import quadrotor_xml

GRAVITY_M_S2 = 9.81
"""Gravity the flight controller assumes, m/s² (the scenes keep MuJoCo's default, 9.81)."""


class Allocation(NamedTuple):
    """Result of :meth:`Airframe.allocate`: rotor thrusts (N, rotor order 1..4, within
    [0, max]) and how much of each priority had to give way."""

    f1: float
    f2: float
    f3: float
    f4: float
    roll_pitch_scale: float
    """Fraction of the roll and pitch torque kept (1: all), unitless."""
    yaw_scale: float
    """Fraction of the yaw torque kept (1: all), unitless."""
    thrust_shift_n: float
    """Change of the collective thrust made to fit roll and pitch in, N."""

    @property
    def thrusts_n(self) -> tuple[float, float, float, float]:
        return (self.f1, self.f2, self.f3, self.f4)


@dataclass(frozen=True)
class Airframe:
    """Nominal physical constants of one UAV, in its body frame (FLU) about its centre of mass."""

    mass_kg: float
    """Total mass of the UAV's body subtree (hull, gimbal, payload), kg."""
    inertia_kg_m2: tuple[float, float, float]
    """Diagonal of the inertia about the centre of mass in body axes, kg·m², (3,)."""
    rotor_positions_m: tuple[tuple[float, float, float], ...]
    """Rotor thrust points relative to the centre of mass, body frame, m, (4, 3)."""
    rotor_moment_m: tuple[float, ...]
    """Yaw torque per newton of each rotor's thrust (signed: CCW rotors negative), m, (4,)."""
    rotor_thrust_max_n: float
    """Saturation of each rotor's thrust, N."""
    motor_time_constant_s: float
    """First-order lag from commanded to actual rotor thrust, s."""
    mixer: tuple[tuple[float, float, float, float], ...]
    """Inverse of the effectiveness matrix: rows rotors, columns (thrust, τx, τy, τz), (4, 4)."""

    @property
    def max_collective_thrust_n(self) -> float:
        """Thrust of all four rotors at saturation, N."""
        return 4 * self.rotor_thrust_max_n

    @property
    def hover_thrust(self) -> float:
        """Collective thrust that holds the nominal mass, as a fraction of the maximum."""
        return self.mass_kg * GRAVITY_M_S2 / self.max_collective_thrust_n

    @classmethod
    def from_model(
        cls, model: mujoco.MjModel, base_body_id: int, motor_actuator_ids: tuple[int, ...]
    ) -> Airframe:
        """Read the constants of the UAV whose free body is ``base_body_id``, at ``qpos0``."""
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        bodies = [b for b in range(model.nbody) if model.body_rootid[b] == base_body_id]
        base_rot = data.xmat[base_body_id].reshape(3, 3)
        com = data.subtree_com[base_body_id].copy()
        mass = float(model.body_subtreemass[base_body_id])
        inertia_world = np.zeros((3, 3))
        for b in bodies:
            rot = data.ximat[b].reshape(3, 3)
            r = data.xipos[b] - com
            m = model.body_mass[b]
            inertia_world += rot @ np.diag(model.body_inertia[b]) @ rot.T
            inertia_world += m * (r @ r * np.eye(3) - np.outer(r, r))
        inertia_body = base_rot.T @ inertia_world @ base_rot
        positions, moments, limits, taus = [], [], [], []
        for a in motor_actuator_ids:
            if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_SITE:
                raise ValueError(f"actuator {a} must drive a rotor site")
            site = model.actuator_trnid[a, 0]
            site_rot = data.site_xmat[site].reshape(3, 3)
            axis_body = base_rot.T @ site_rot[:, 2]
            if not np.allclose(axis_body, (0, 0, 1), atol=1e-6):
                raise ValueError(f"rotor site {site} must thrust along the body's +z")
            gear = model.actuator_gear[a]
            if not np.allclose(gear[[0, 1, 3, 4]], 0) or not np.isclose(gear[2], 1):
                raise ValueError(f"motor actuator {a} needs gear '0 0 1 0 0 k_m'")
            positions.append(tuple(float(v) for v in base_rot.T @ (data.site_xpos[site] - com)))
            moments.append(float(gear[5]))
            limits.append(float(model.actuator_ctrlrange[a, 1]))
            taus.append(float(model.actuator_dynprm[a, 0]))
        if len(set(limits)) != 1 or len(set(taus)) != 1:
            raise ValueError("all four motors must share one thrust limit and one time constant")
        effectiveness = np.array(
            [
                [1.0] * 4,
                [p[1] for p in positions],  # τx = Σ y_i F_i
                [-p[0] for p in positions],  # τy = −Σ x_i F_i
                moments,  # τz = Σ k_i F_i
            ]
        )
        mixer = np.linalg.inv(effectiveness)
        return cls(
            mass_kg=mass,
            inertia_kg_m2=(
                float(inertia_body[0, 0]),
                float(inertia_body[1, 1]),
                float(inertia_body[2, 2]),
            ),
            rotor_positions_m=tuple(positions),
            rotor_moment_m=tuple(moments),
            rotor_thrust_max_n=limits[0],
            motor_time_constant_s=taus[0],
            mixer=tuple(tuple(float(v) for v in row) for row in mixer),
        )

    def allocate(self, thrust_n: float, tx: float, ty: float, tz: float) -> Allocation:
        """Rotor thrusts for a collective thrust (N) and body torques (N·m), desaturated.

        Priorities, as PX4's sequential desaturation: roll and pitch are scaled down only when
        their spread alone exceeds the rotors' range; the collective thrust is then shifted (up
        or down) as little as needed to fit them; yaw gets what is left. Written out rotor by
        rotor: it runs at 500 Hz per UAV.
        """
        fmax = self.rotor_thrust_max_n
        m0, m1, m2, m3 = self.mixer
        # Roll and pitch part of each rotor.
        r0 = m0[1] * tx + m0[2] * ty
        r1 = m1[1] * tx + m1[2] * ty
        r2 = m2[1] * tx + m2[2] * ty
        r3 = m3[1] * tx + m3[2] * ty
        spread = max(r0, r1, r2, r3) - min(r0, r1, r2, r3)
        rp_scale = 1.0
        if spread > fmax:
            rp_scale = fmax / spread
            r0, r1, r2, r3 = r0 * rp_scale, r1 * rp_scale, r2 * rp_scale, r3 * rp_scale
        u0 = m0[0] * thrust_n + r0
        u1 = m1[0] * thrust_n + r1
        u2 = m2[0] * thrust_n + r2
        u3 = m3[0] * thrust_n + r3
        # Shift the collective as little as possible to bring every rotor into [0, fmax].
        low, high = -min(u0, u1, u2, u3), fmax - max(u0, u1, u2, u3)
        shift = low if low > 0.0 else (high if high < 0.0 else 0.0)
        if shift:
            u0, u1, u2, u3 = u0 + shift, u1 + shift, u2 + shift, u3 + shift
        # Yaw: the largest fraction of it that keeps every rotor in range.
        y0, y1, y2, y3 = m0[3] * tz, m1[3] * tz, m2[3] * tz, m3[3] * tz
        ys = 1.0
        for u, yv in ((u0, y0), (u1, y1), (u2, y2), (u3, y3)):
            if yv > 0.0:
                if u + yv > fmax:
                    ys = min(ys, max(0.0, (fmax - u) / yv))
            elif yv < 0.0 and u + yv < 0.0:
                ys = min(ys, max(0.0, u / -yv))
        f0, f1, f2, f3 = u0 + ys * y0, u1 + ys * y1, u2 + ys * y2, u3 + ys * y3
        return Allocation(
            fmax if f0 > fmax else (0.0 if f0 < 0.0 else f0),
            fmax if f1 > fmax else (0.0 if f1 < 0.0 else f1),
            fmax if f2 > fmax else (0.0 if f2 < 0.0 else f2),
            fmax if f3 > fmax else (0.0 if f3 < 0.0 else f3),
            rp_scale,
            ys,
            4.0 * shift,
        )


@cache
def hull_reach_m(variants: tuple[str, ...] = ("camera", "light")) -> float:
    """Farthest point of the airframes' collision hulls from their body origin, m.

    Read from the bundled quadrotor models (every geom that can collide, as its bounding
    sphere about the base body's origin): the MPC bounds body origins, so it adds this reach to
    the view-pyramid and height limits.
    """
    reach = 0.0
    for variant in variants:
        model = mujoco.MjModel.from_xml_path(str(quadrotor_xml(variant)))
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        base = next(b for b in range(1, model.nbody) if model.body_parentid[b] == 0)
        for geom in range(model.ngeom):
            collides = model.geom_contype[geom] or model.geom_conaffinity[geom]
            if not collides or model.body_rootid[model.geom_bodyid[geom]] != base:
                continue
            offset = np.linalg.norm(data.geom_xpos[geom] - data.xpos[base])
            reach = max(reach, float(offset + model.geom_rbound[geom]))
    return reach
