"""The fault vocabulary: every kind's parameters, their defaults, units and bounds (docs/faults.md).

A mission's ``[[fault]]`` block or ``lightcrew run --fault SPEC`` names a ``kind``, a time
``t_s``, an optional ``uav`` (``"leader"`` or a follower role) and ``params``. This module
checks the parameters of each kind against :data:`FAULT_PARAMS` and fills the defaults, so the
injector (:mod:`lightcrew.run.faults`) reads typed values only.

``--fault`` syntax: ``KIND[:UAV]@T_S[,NAME=VALUE]...``; a vector is written ``a;b;c``.
Examples: ``follower_stop:fill@40``, ``gust:leader@30,force_n=0;4;0,duration_s=2``,
``localisation_noise@0,position_std_m=0.02``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from lightcrew.mission.schema import TableReader, suggestion


@dataclass(frozen=True)
class FaultParam:
    """One parameter of a fault kind: ``type`` is "number", "vector3" or "string"."""

    name: str
    type: str
    default: Any
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()
    doc: str = ""


@dataclass(frozen=True)
class FaultKind:
    """A kind of fault: who it applies to and its parameters.

    ``uav``: "required" (one named UAV), "followers" (a named follower), "optional" (one UAV or,
    when absent, every UAV) or "none" (the world).
    """

    name: str
    uav: str
    params: tuple[FaultParam, ...]
    doc: str


_DURATION_FOREVER = math.inf

FAULT_KINDS: dict[str, FaultKind] = {
    k.name: k
    for k in (
        FaultKind(
            "follower_stop",
            "followers",
            (
                FaultParam(
                    "duration_s", "number", _DURATION_FOREVER, 0.0, None, (), "s (inf: forever)"
                ),
            ),
            "the paper's test: the follower's onboard MPC stops and it hovers where it is; after "
            "duration_s it rejoins",
        ),
        FaultKind(
            "drop_out",
            "required",
            (),
            "the UAV's onboard computer dies: no more plans or setpoints; its flight controller's "
            "setpoint-loss failsafe holds, then lands",
        ),
        FaultKind("land", "required", (), "the UAV lands where it is (e.g. a low battery)"),
        FaultKind(
            "setpoint_loss",
            "required",
            (
                FaultParam(
                    "duration_s", "number", _DURATION_FOREVER, 0.0, None, (), "s (inf: forever)"
                ),
            ),
            "the flight controller stops receiving setpoints (its MPC still plans)",
        ),
        FaultKind(
            "plan_drop",
            "required",
            (
                FaultParam("duration_s", "number", _DURATION_FOREVER, 0.0, None, (), "s"),
                FaultParam("probability", "number", 1.0, 0.0, 1.0, (), "share of plans lost"),
                FaultParam("latency_s", "number", 0.0, 0.0, 60.0, (), "delay of the others, s"),
            ),
            "the UAV's plan messages to its teammates are lost or arrive late",
        ),
        FaultKind(
            "localisation_noise",
            "optional",
            (
                FaultParam("position_std_m", "number", 0.02, 0.0, 1.0, (), "white noise, m"),
                FaultParam("velocity_std_m_s", "number", 0.02, 0.0, 1.0, (), "white noise, m/s"),
                FaultParam("position_bias_std_m", "number", 0.0, 0.0, 1.0, (), "bias spread, m"),
                FaultParam(
                    "position_drift_m_sqrt_s", "number", 0.0, 0.0, 1.0, (), "random walk, m/√s"
                ),
                FaultParam(
                    "neighbour_std_m", "number", 0.0, 0.0, 1.0, (), "noise on teammates' plans, m"
                ),
            ),
            "noise and drift on the UAVs' own position estimates and on the positions they "
            "receive from teammates",
        ),
        FaultKind(
            "map_perturbation",
            "none",
            (
                FaultParam("obstacle_sigma_m", "number", 0.05, 0.0, 1.0, (), "obstacle shift, m"),
                FaultParam("ooi_sigma_m", "number", 0.05, 0.0, 1.0, (), "OoI target shift, m"),
            ),
            "the MPC's map is wrong: obstacle and OoI positions shifted at random (the paper's "
            "perception-driven mode); the simulated church is unchanged",
        ),
        FaultKind(
            "gust",
            "optional",
            (
                FaultParam("force_n", "vector3", None, doc="world force on each UAV, N"),
                FaultParam("duration_s", "number", 1.0, 0.0, 600.0, (), "s"),
            ),
            "an external force (a door, the heating) on one UAV or every UAV",
        ),
        FaultKind(
            "motor_loss",
            "required",
            (
                FaultParam("motor", "number", 1.0, 1.0, 4.0, (), "motor 1..4 (PX4 order)"),
                FaultParam("thrust_loss", "number", 0.3, 0.0, 0.95, (), "share of thrust lost"),
            ),
            "one motor produces less thrust from then on",
        ),
        FaultKind(
            "solver_failure",
            "required",
            (
                FaultParam("duration_s", "number", 2.0, 0.0, 600.0, (), "s"),
                FaultParam("mode", "string", "fail", choices=("fail", "timeout")),
            ),
            "the UAV's MPC solves fail (or run out of time) for a while",
        ),
    )
}


def check_fault_params(kind: FaultKind, params: TableReader) -> dict[str, Any]:
    """The parameters of one fault with defaults filled, checked; MissionError naming the key."""
    allowed = tuple(p.name for p in kind.params)
    for key in params.table:
        if key not in allowed:
            fix = (
                f"use one of: {', '.join(allowed)} (docs/faults.md)"
                if allowed
                else f"remove it: {kind.name} takes no parameters"
            )
            raise params.error(key, f"unknown parameter {key!r}{suggestion(key, allowed)}", fix)
    values: dict[str, Any] = {}
    for p in kind.params:
        if p.type == "string":
            values[p.name] = params.string(p.name, p.default, p.choices)
        elif p.type == "vector3":
            values[p.name] = tuple(float(x) for x in params.vector3(p.name))
        elif p.name not in params.table and math.isinf(p.default):
            values[p.name] = p.default
        else:
            value = params.number(p.name, p.default, minimum=p.minimum)
            if p.maximum is not None and value > p.maximum:
                raise params.error(
                    p.name, f"must be <= {p.maximum}, got {value}", f"use a value <= {p.maximum}"
                )
            if p.name == "motor" and value != int(value):
                raise params.error(p.name, f"must be 1, 2, 3 or 4, got {value}", "use 1..4")
            values[p.name] = value
    return values


def check_fault_uav(kind: FaultKind, uav: str | None, reader: TableReader, leader: str) -> None:
    """Refuse a ``uav`` the kind cannot take, or a missing one it needs."""
    if kind.uav in ("required", "followers") and uav is None:
        raise reader.error("uav", "missing", f'add uav = "<{leader} or a follower role>"')
    if kind.uav == "followers" and uav == leader:
        raise reader.error(
            "uav", f"{kind.name} stops a follower, not the {leader}", "name a follower role"
        )
    if kind.uav == "none" and uav is not None:
        raise reader.error("uav", f"{kind.name} applies to the whole map", "remove uav")


class FaultSpecError(ValueError):
    """A ``--fault`` text that is not ``KIND[:UAV]@T_S[,NAME=VALUE]...``."""


def parse_fault_spec(text: str) -> dict[str, Any]:
    """``--fault`` text → a ``[[fault]]`` table (checked later by the mission loader)."""
    head, _, rest = text.strip().partition(",")
    who, at, time_text = head.partition("@")
    if not at:
        raise FaultSpecError(f"{text!r} has no '@T_S' (write e.g. follower_stop:fill@40)")
    kind, _, uav = who.partition(":")
    if kind not in FAULT_KINDS:
        raise FaultSpecError(
            f"unknown fault kind {kind!r}{suggestion(kind, FAULT_KINDS)}; "
            f"kinds: {', '.join(FAULT_KINDS)}"
        )
    table: dict[str, Any] = {"kind": kind, "t_s": _number(time_text, "T_S", text)}
    if uav:
        table["uav"] = uav
    params: dict[str, Any] = {}
    for item in filter(None, (part.strip() for part in rest.split(","))):
        name, eq, value = item.partition("=")
        if not eq or not name:
            raise FaultSpecError(f"{item!r} in {text!r} is not NAME=VALUE")
        if ";" in value:
            params[name] = [_number(v, name, text) for v in value.split(";")]
        else:
            try:
                params[name] = _number(value, name, text)
            except FaultSpecError:
                params[name] = value
    if params:
        table["params"] = params
    return table


def _number(value: str, name: str, text: str) -> float:
    try:
        number = float(value)
    except ValueError:
        raise FaultSpecError(f"{name} = {value!r} in {text!r} is not a number") from None
    return number
