"""The MPC's view of a UAV: its state estimate as the arc model's :class:`UAVState`.

The estimator (:mod:`lightcrew.sim.estimator`) gives position, attitude, velocity and the gimbal's
joint angles; the MPC plans from the position, the heading of travel θ, the gimbal's world yaw
and the velocity (docs/mpc.md).
"""

from __future__ import annotations

import math

import numpy as np

from lightcrew.controllers.plans import UAVState
from lightcrew.sim.attitude import yaw_of
from lightcrew.sim.estimator import UavState
from lightcrew.sim.gimbal import gimbal_world_yaw

TRAVEL_HEADING_MIN_SPEED_M_S = 0.3


def mpc_state(state: UavState) -> UAVState:
    """The MPC's view of one estimate: position, heading of travel, gimbal yaw, velocity."""
    return UAVState(
        np.array(state.position_m),
        travel_heading(state),
        gimbal_world_yaw(state.quaternion, state.gimbal_yaw_rad, state.gimbal_pitch_rad),
        np.array(state.velocity_m_s),  # plans start from it, within the acceleration limits
    )


def travel_heading(state: UavState, min_speed_m_s: float = TRAVEL_HEADING_MIN_SPEED_M_S) -> float:
    """Heading of travel θ of the arc model: the horizontal velocity's direction when moving
    faster than ``min_speed_m_s``, else the body yaw (at rest the two agree by design)."""
    vx, vy, _ = state.velocity_m_s
    if vx * vx + vy * vy > min_speed_m_s * min_speed_m_s:
        return math.atan2(vy, vx)
    return yaw_of(state.quaternion)
