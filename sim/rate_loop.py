"""The flight controller's rate loop compiled to C: attitude P, body-rate PID and allocation.

:class:`lightcrew.sim.rate_control.RateControl` runs at 500 Hz per UAV; in plain Python it costs
about 5.4 µs a call (this machine): for three UAVs, half of a physics step. This module holds the
same computation as C source (:data:`C_SOURCE`), compiled with gcc once and cached on disk by a
hash of the code and flags (:class:`lightcrew.native.Kernel`; ``$LIGHTCREW_CACHE_DIR`` or
``~/.cache/lightcrew/fc``), and called through ``ctypes`` on one buffer of doubles per UAV
(:class:`Slot`): about 1.7 µs a call, the Python side included.

The buffer's layout is one table, :data:`LAYOUT` (field name, length, meaning; offsets follow
from the order): the Python side reads and writes it through :data:`FIELDS` and the slices
below, and the C source gets a ``#define`` per field generated from the same table
(:data:`C_DEFINES`), so neither side holds a bare offset.

The C code is the Python code of ``RateControl.run_python`` operation for operation, in the same
order, compiled without fast-math and without contraction into fused multiply-adds
(``-ffp-contract=off``), and it calls the same libm functions: the results are bit-identical
(``tests/test_fc_fused.py`` checks it on random inputs and on a closed-loop flight). Where gcc is
missing or the build fails, :func:`kernel` returns None and the controller runs the Python code
(with a warning once); ``LIGHTCREW_FC_KERNEL=python`` asks for the Python code.
"""

from __future__ import annotations

import ctypes
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from lightcrew import native

LOGGER = logging.getLogger(__name__)

CACHE_SUBFOLDER = "fc"
COMPILE_FLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")

LAYOUT: tuple[tuple[str, str, int, str], ...] = (
    # section, name (Python and C), length in doubles, meaning
    ("input", "Q", 4, "attitude estimate (w, x, y, z), body to world"),
    ("input", "RATES", 3, "body rates (roll, pitch, yaw), rad/s"),
    ("input", "ATT_SP", 4, "attitude setpoint (w, x, y, z)"),
    ("input", "THRUST", 1, "collective thrust setpoint, N"),
    ("input", "YAW_FF", 1, "yaw-rate feed-forward, rad/s"),
    ("input", "USE_RATES_SP", 1, "1.0: fly RATES_SP directly; 0.0: the attitude law"),
    ("input", "RATES_SP", 3, "body-rate setpoint of a RatesSetpoint, rad/s"),
    ("state", "RATE_DOT", 3, "low-passed derivative of the body rates, rad/s^2"),
    ("state", "RATE_PREV", 3, "previous body rates, rad/s"),
    ("state", "HAVE_PREV", 1, "1.0 once RATE_PREV holds rates"),
    ("state", "RATE_INT", 3, "rate integrator, rad/s^2"),
    ("output", "OUT_RATES_SP", 3, "body-rate setpoint flown, rad/s"),
    ("output", "OUT_THRUSTS", 4, "rotor thrusts 1..4, N"),
    ("constant", "ATT_P", 2, "attitude P roll, pitch (mc_roll_p, mc_pitch_p), 1/s"),
    ("constant", "YAW_P_WEIGHTED", 1, "mc_yaw_p / mc_yaw_weight, 1/s"),
    ("constant", "YAW_WEIGHT", 1, "mc_yaw_weight"),
    ("constant", "RATE_MAX", 3, "body-rate limits (roll, pitch, yaw), rad/s"),
    ("constant", "RATE_D_ALPHA", 1, "low-pass factor of the rate derivative (rate_d_lp)"),
    ("constant", "INV_DT", 1, "1 / rate-loop period, 1/s"),
    ("constant", "DT", 1, "rate-loop period, s"),
    ("constant", "RATE_P", 3, "rate P (roll, pitch, yaw), 1/s"),
    ("constant", "RATE_I", 3, "rate I (roll, pitch, yaw), 1/s^2"),
    ("constant", "RATE_D", 3, "rate D (roll, pitch, yaw)"),
    ("constant", "INT_LIM_RP", 1, "rate integrator limit, roll and pitch, rad/s^2"),
    ("constant", "INT_LIM_YAW", 1, "rate integrator limit, yaw, rad/s^2"),
    ("constant", "INERTIA", 3, "inertia about the centre of mass (jx, jy, jz), kg m^2"),
    ("constant", "INERTIA_CROSS", 3, "(jz - jy, jx - jz, jy - jx) of omega x J omega, kg m^2"),
    ("constant", "THRUST_MAX", 1, "rotor thrust limit, N"),
    ("constant", "MIXER", 16, "allocation, row-major: rotor i = row i . (thrust, tx, ty, tz)"),
)
"""The rate loop's buffer of doubles, in order: inputs, state, outputs, then the constants of one
controller. Sections are contiguous."""


@dataclass(frozen=True)
class Field:
    """One field of the buffer: ``length`` doubles from ``offset``."""

    name: str
    section: str
    offset: int
    length: int
    meaning: str

    @property
    def stop(self) -> int:
        return self.offset + self.length

    @property
    def slice(self) -> slice:
        return slice(self.offset, self.stop)


def _fields() -> dict[str, Field]:
    fields: dict[str, Field] = {}
    offset = 0
    for section, name, length, meaning in LAYOUT:
        if name in fields or length < 1:
            raise ValueError(f"rate loop layout: {name} repeated or empty")
        fields[name] = Field(name, section, offset, length, meaning)
        offset += length
    return fields


FIELDS = _fields()
"""Field name → :class:`Field`, from :data:`LAYOUT`."""
SIZE = sum(f.length for f in FIELDS.values())
"""Doubles in one buffer."""
SECTIONS = ("input", "state", "output", "constant")


def span(first: str, last: str) -> slice:
    """The buffer slice from field ``first`` through field ``last`` (inclusive)."""
    start, stop = FIELDS[first].offset, FIELDS[last].stop
    if stop <= start:
        raise ValueError(f"rate loop layout: {last} comes before {first}")
    return slice(start, stop)


def section(name: str) -> slice:
    """The buffer slice holding all fields of section ``name`` (contiguous)."""
    fields = [f for f in FIELDS.values() if f.section == name]
    if not fields:
        raise ValueError(f"rate loop layout has no section {name!r}")
    whole = span(fields[0].name, fields[-1].name)
    if whole.stop - whole.start != sum(f.length for f in fields):
        raise ValueError(f"rate loop layout: section {name} is not contiguous")
    return whole


if tuple(dict.fromkeys(f.section for f in FIELDS.values())) != SECTIONS:
    raise ValueError(f"rate loop layout: sections must come in the order {SECTIONS}")

INPUTS_ATTITUDE = span("Q", "USE_RATES_SP")
"""The inputs written when the attitude law runs (RATES_SP is then not read)."""
INPUTS_RATES = span("Q", "RATES_SP")
"""The inputs written when a body-rate setpoint is flown directly."""
STATE = section("state")
RATE_INT = FIELDS["RATE_INT"].slice
OUTPUTS = section("output")
"""Body-rate setpoint (3) then rotor thrusts (4), the order ``RateControl`` unpacks."""
CONSTANTS = section("constant")
if span("OUT_RATES_SP", "OUT_THRUSTS") != OUTPUTS or INPUTS_RATES.stop != STATE.start:
    raise ValueError("rate loop layout: the inputs and outputs are not in the unpacked order")

C_DEFINES = (
    "/* The buffer layout, generated from lightcrew.sim.rate_loop.LAYOUT (offsets in doubles). */\n"
    + "".join(
        f"#define {f.name} {f.offset} /* {f.section}, {f.length}: {f.meaning} */\n"
        for f in FIELDS.values()
    )
    + f"#define RATE_LOOP_SIZE {SIZE}\n"
)
"""One ``#define`` per field of :data:`LAYOUT`: the only offsets the C source uses."""

_C_BODY = r"""
#include <math.h>

/* Python's min/max of two floats: the first argument unless the second compares smaller/larger. */
static double pmin(double a, double b) { return b < a ? b : a; }
static double pmax(double a, double b) { return b > a ? b : a; }
static double clamp(double v, double lim) { return v > lim ? lim : (v < -lim ? -lim : v); }

void rate_loop(double *b)
{
    const double kr = b[ATT_P], kp = b[ATT_P + 1];
    const double ky_w = b[YAW_P_WEIGHTED], yaw_weight = b[YAW_WEIGHT];
    const double mr = b[RATE_MAX], mp = b[RATE_MAX + 1], my = b[RATE_MAX + 2];
    const double rd_alpha = b[RATE_D_ALPHA], inv_dt = b[INV_DT], dt = b[DT];
    const double kpx = b[RATE_P], kpy = b[RATE_P + 1], kpz = b[RATE_P + 2];
    const double kix = b[RATE_I], kiy = b[RATE_I + 1], kiz = b[RATE_I + 2];
    const double kdx = b[RATE_D], kdy = b[RATE_D + 1], kdz = b[RATE_D + 2];
    const double lim_rp = b[INT_LIM_RP], lim_y = b[INT_LIM_YAW];
    const double jx = b[INERTIA], jy = b[INERTIA + 1], jz = b[INERTIA + 2];
    const double jyz = b[INERTIA_CROSS], jzx = b[INERTIA_CROSS + 1], jxy = b[INERTIA_CROSS + 2];
    const double fmax = b[THRUST_MAX];
    const double *m = b + MIXER; /* row-major 4 x 4: rotor i, then (thrust, tx, ty, tz) */
    const double m00 = m[0], m01 = m[1], m02 = m[2], m03 = m[3];
    const double m10 = m[4], m11 = m[5], m12 = m[6], m13 = m[7];
    const double m20 = m[8], m21 = m[9], m22 = m[10], m23 = m[11];
    const double m30 = m[12], m31 = m[13], m32 = m[14], m33 = m[15];
    const double w = b[Q], x = b[Q + 1], y = b[Q + 2], z = b[Q + 3];
    const double wx = b[RATES], wy = b[RATES + 1], wz = b[RATES + 2];
    const double thrust = b[THRUST];
    double rp, rq, rr;
    if (b[USE_RATES_SP] != 0.0) {
        rp = b[RATES_SP]; rq = b[RATES_SP + 1]; rr = b[RATES_SP + 2];
    } else {
        const double dw = b[ATT_SP], dx = b[ATT_SP + 1], dy = b[ATT_SP + 2], dz = b[ATT_SP + 3];
        double aw, ax, ay, az;
        const double ex = 2.0 * (x * z + w * y);
        const double ey = 2.0 * (y * z - w * x);
        const double ez = 1.0 - 2.0 * (x * x + y * y);
        const double fx = 2.0 * (dx * dz + dw * dy);
        const double fy = 2.0 * (dy * dz - dw * dx);
        const double fz = 1.0 - 2.0 * (dx * dx + dy * dy);
        double rw = 1.0 + ex * fx + ey * fy + ez * fz;
        if (rw < 1e-6) {
            aw = dw; ax = dx; ay = dy; az = dz;
        } else {
            double cx = ey * fz - ez * fy, cy = ez * fx - ex * fz, cz = ex * fy - ey * fx;
            const double n = 1.0 / sqrt(rw * rw + cx * cx + cy * cy + cz * cz);
            rw = rw * n; cx = cx * n; cy = cy * n; cz = cz * n;
            aw = rw * w - cx * x - cy * y - cz * z;
            ax = rw * x + cx * w + cy * z - cz * y;
            ay = rw * y - cx * z + cy * w + cz * x;
            az = rw * z + cx * y - cy * x + cz * w;
        }
        double mw = aw * dw + ax * dx + ay * dy + az * dz;
        double mz = aw * dz - ax * dy + ay * dx - az * dw;
        if (mw < 0.0) { mw = -mw; mz = -mz; }
        mw = mw > 1.0 ? 1.0 : mw;
        mz = mz > 1.0 ? 1.0 : (mz < -1.0 ? -1.0 : mz);
        const double yw = cos(yaw_weight * acos(mw));
        const double yz = sin(yaw_weight * asin(mz));
        const double tw = aw * yw - az * yz;
        const double tx = ax * yw + ay * yz;
        const double ty = ay * yw - ax * yz;
        const double tz = az * yw + aw * yz;
        const double sign = (w * tw + x * tx + y * ty + z * tz >= 0.0) ? 2.0 : -2.0;
        rp = kr * sign * (w * tx - x * tw - y * tz + z * ty);
        rq = kp * sign * (w * ty + x * tz - y * tw - z * tx);
        rr = ky_w * sign * (w * tz - x * ty + y * tx - z * tw);
        const double ff = b[YAW_FF];
        if (ff != 0.0) {
            rp += 2.0 * (x * z - w * y) * ff;
            rq += 2.0 * (y * z + w * x) * ff;
            rr += (1.0 - 2.0 * (x * x + y * y)) * ff;
        }
        rp = clamp(rp, mr);
        rq = clamp(rq, mp);
        rr = clamp(rr, my);
    }
    b[OUT_RATES_SP] = rp; b[OUT_RATES_SP + 1] = rq; b[OUT_RATES_SP + 2] = rr;
    const double ex = rp - wx, ey = rq - wy, ez = rr - wz;
    double *rd = b + RATE_DOT, *prev = b + RATE_PREV, *ri = b + RATE_INT;
    if (b[HAVE_PREV] != 0.0) {
        rd[0] += rd_alpha * ((wx - prev[0]) * inv_dt - rd[0]);
        rd[1] += rd_alpha * ((wy - prev[1]) * inv_dt - rd[1]);
        rd[2] += rd_alpha * ((wz - prev[2]) * inv_dt - rd[2]);
    }
    prev[0] = wx; prev[1] = wy; prev[2] = wz; b[HAVE_PREV] = 1.0;
    const double alx = kpx * ex + ri[0] - kdx * rd[0];
    const double aly = kpy * ey + ri[1] - kdy * rd[1];
    const double alz = kpz * ez + ri[2] - kdz * rd[2];
    const double tx = jx * alx + jyz * wy * wz;
    const double ty = jy * aly + jzx * wz * wx;
    const double tz = jz * alz + jxy * wx * wy;
    double r0 = m01 * tx + m02 * ty;
    double r1 = m11 * tx + m12 * ty;
    double r2 = m21 * tx + m22 * ty;
    double r3 = m31 * tx + m32 * ty;
    const double spread = pmax(pmax(pmax(r0, r1), r2), r3) - pmin(pmin(pmin(r0, r1), r2), r3);
    double rp_scale = 1.0;
    if (spread > fmax) {
        rp_scale = fmax / spread;
        r0 = r0 * rp_scale; r1 = r1 * rp_scale; r2 = r2 * rp_scale; r3 = r3 * rp_scale;
    }
    double u0 = m00 * thrust + r0;
    double u1 = m10 * thrust + r1;
    double u2 = m20 * thrust + r2;
    double u3 = m30 * thrust + r3;
    const double low = -pmin(pmin(pmin(u0, u1), u2), u3);
    const double high = fmax - pmax(pmax(pmax(u0, u1), u2), u3);
    const double shift = low > 0.0 ? low : (high < 0.0 ? high : 0.0);
    if (shift != 0.0) {
        u0 = u0 + shift; u1 = u1 + shift; u2 = u2 + shift; u3 = u3 + shift;
    }
    const double u[4] = {u0, u1, u2, u3};
    const double yv[4] = {m03 * tz, m13 * tz, m23 * tz, m33 * tz};
    double ys = 1.0;
    for (int i = 0; i < 4; i++) {
        if (yv[i] > 0.0) {
            if (u[i] + yv[i] > fmax) ys = pmin(ys, pmax(0.0, (fmax - u[i]) / yv[i]));
        } else if (yv[i] < 0.0 && u[i] + yv[i] < 0.0) {
            ys = pmin(ys, pmax(0.0, u[i] / -yv[i]));
        }
    }
    if (rp_scale >= 1.0 || ex * alx < 0.0) ri[0] = clamp(ri[0] + kix * ex * dt, lim_rp);
    if (rp_scale >= 1.0 || ey * aly < 0.0) ri[1] = clamp(ri[1] + kiy * ey * dt, lim_rp);
    if (ys >= 1.0 || ez * alz < 0.0) ri[2] = clamp(ri[2] + kiz * ez * dt, lim_y);
    double *out = b + OUT_THRUSTS;
    for (int i = 0; i < 4; i++) {
        const double f = u[i] + ys * yv[i];
        out[i] = f > fmax ? fmax : (f < 0.0 ? 0.0 : f);
    }
}
"""

C_SOURCE = C_DEFINES + _C_BODY
"""The rate loop: the generated layout, then ``void rate_loop(double *b)``."""

_KERNEL = native.Kernel(
    "rate_loop",
    C_SOURCE,
    COMPILE_FLAGS,
    CACHE_SUBFOLDER,
    symbol="rate_loop",
    argtypes=[ctypes.c_void_p],
    switch="LIGHTCREW_FC_KERNEL",
    fallback="flight controller rate loop in Python (slower)",
    logger=LOGGER,
)


def kernel() -> ctypes._CFuncPtr | None:
    """The compiled ``rate_loop(double *buffer)``, built on first use; None for the Python code
    (``LIGHTCREW_FC_KERNEL=python``, or no compiler: a warning says so once)."""
    return _KERNEL()


class Slot:
    """One controller's buffer for :func:`kernel`: ``values`` (ctypes doubles, :data:`SIZE`)
    and its address ``pointer``; the constants (field name → value or values, every field of
    the ``constant`` section) are written once."""

    def __init__(self, constants: Mapping[str, float | Sequence[float]]) -> None:
        expected = [f.name for f in FIELDS.values() if f.section == "constant"]
        if sorted(constants) != sorted(expected):
            raise ValueError(
                f"the rate loop takes the constants {expected}, got {sorted(constants)}"
            )
        self.values = (ctypes.c_double * SIZE)()
        for name, value in constants.items():
            field = FIELDS[name]
            values = (value,) if isinstance(value, int | float) else tuple(value)
            if len(values) != field.length:
                raise ValueError(f"rate loop constant {name}: {field.length} values, got {values}")
            self.values[field.slice] = values
        self.pointer = ctypes.addressof(self.values)

    def reset(self) -> None:
        """Clear the rate loop's state (derivative, previous rates, integrator)."""
        self.values[STATE] = (0.0,) * (STATE.stop - STATE.start)

    def clear_integrator(self) -> None:
        """Clear the rate integrator alone (while disarmed)."""
        self.values[RATE_INT] = (0.0,) * (RATE_INT.stop - RATE_INT.start)
