"""The flight controller's rate loop compiled to C: attitude P, body-rate PID and allocation.

:meth:`lightcrew.sim.flight_controller.FlightController._inner` runs at 500 Hz per UAV; in plain
Python it costs about 5.4 µs a call (this machine): for three UAVs, half of a physics step. This
module holds the same computation as C source (:data:`C_SOURCE`), compiled with gcc
once and cached on disk by a hash of the code and flags (:mod:`lightcrew.native`;
``$LIGHTCREW_CACHE_DIR`` or ``~/.cache/lightcrew/fc``), and called through ``ctypes`` on one
buffer of doubles per UAV (:class:`Slot`): about 1.7 µs a call, the Python side included.

The C code is the Python code of ``FlightController._inner_python`` operation for operation, in
the same order, compiled without fast-math and without contraction into fused multiply-adds
(``-ffp-contract=off``), and it calls the same libm functions: the results are bit-identical
(``tests/test_fc_fused.py`` checks it on random inputs and on a closed-loop flight). Where gcc is
missing or the build fails, :func:`kernel` returns None and the controller runs the Python code
(with a warning once); ``LIGHTCREW_FC_KERNEL=python`` asks for the Python code.
"""

from __future__ import annotations

import ctypes
import logging
import os
from pathlib import Path

from lightcrew import native

LOGGER = logging.getLogger(__name__)

CACHE_SUBFOLDER = "fc"
COMPILE_FLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")

# Buffer layout (doubles): inputs, state, outputs, then the constants of one controller.
Q, RATES, ATT_SP, THRUST, YAW_FF, USE_RATES_SP, RATES_SP = 0, 4, 7, 11, 12, 13, 14
"""Inputs: attitude (w, x, y, z), body rates (3), attitude setpoint (4), collective thrust (N),
yaw-rate feed-forward (rad/s), 1.0 to fly the body-rate setpoint at RATES_SP (3) directly."""
RATE_DOT, RATE_PREV, HAVE_PREV, RATE_INT = 17, 20, 23, 24
"""State: low-passed rate derivative (3), previous body rates (3), 1.0 once they exist, rate
integrator (3)."""
OUT_RATES_SP, OUT_THRUSTS = 27, 30
"""Outputs: body-rate setpoint (3), rotor thrusts (4)."""
CONSTANTS = 34
"""First of the controller's constants, in the order of ``FlightController._inner_k``."""
N_CONSTANTS = 44
SIZE = CONSTANTS + N_CONSTANTS

C_SOURCE = r"""
#include <math.h>

/* Python's min/max of two floats: the first argument unless the second compares smaller/larger. */
static double pmin(double a, double b) { return b < a ? b : a; }
static double pmax(double a, double b) { return b > a ? b : a; }
static double clamp(double v, double lim) { return v > lim ? lim : (v < -lim ? -lim : v); }

void rate_loop(double *b)
{
    const double *k = b + 34;
    const double kr = k[0], kp = k[1], ky_w = k[2], yaw_weight = k[3];
    const double mr = k[4], mp = k[5], my = k[6];
    const double rd_alpha = k[7], inv_dt = k[8], dt = k[9];
    const double kpx = k[10], kpy = k[11], kpz = k[12], kix = k[13], kiy = k[14], kiz = k[15];
    const double kdx = k[16], kdy = k[17], kdz = k[18], lim_rp = k[19], lim_y = k[20];
    const double jx = k[21], jyz = k[22], jy = k[23], jzx = k[24], jz = k[25], jxy = k[26];
    const double fmax = k[27];
    const double m00 = k[28], m01 = k[29], m02 = k[30], m03 = k[31];
    const double m10 = k[32], m11 = k[33], m12 = k[34], m13 = k[35];
    const double m20 = k[36], m21 = k[37], m22 = k[38], m23 = k[39];
    const double m30 = k[40], m31 = k[41], m32 = k[42], m33 = k[43];
    const double w = b[0], x = b[1], y = b[2], z = b[3];
    const double wx = b[4], wy = b[5], wz = b[6];
    const double thrust = b[11];
    double rp, rq, rr;
    if (b[13] != 0.0) {
        rp = b[14]; rq = b[15]; rr = b[16];
    } else {
        const double dw = b[7], dx = b[8], dy = b[9], dz = b[10];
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
        const double ff = b[12];
        if (ff != 0.0) {
            rp += 2.0 * (x * z - w * y) * ff;
            rq += 2.0 * (y * z + w * x) * ff;
            rr += (1.0 - 2.0 * (x * x + y * y)) * ff;
        }
        rp = clamp(rp, mr);
        rq = clamp(rq, mp);
        rr = clamp(rr, my);
    }
    b[27] = rp; b[28] = rq; b[29] = rr;
    const double ex = rp - wx, ey = rq - wy, ez = rr - wz;
    double *rd = b + 17, *prev = b + 20, *ri = b + 24;
    if (b[23] != 0.0) {
        rd[0] += rd_alpha * ((wx - prev[0]) * inv_dt - rd[0]);
        rd[1] += rd_alpha * ((wy - prev[1]) * inv_dt - rd[1]);
        rd[2] += rd_alpha * ((wz - prev[2]) * inv_dt - rd[2]);
    }
    prev[0] = wx; prev[1] = wy; prev[2] = wz; b[23] = 1.0;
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
    for (int i = 0; i < 4; i++) {
        const double f = u[i] + ys * yv[i];
        b[30 + i] = f > fmax ? fmax : (f < 0.0 ? 0.0 : f);
    }
}
"""

_KERNEL: ctypes._CFuncPtr | None = None
_TRIED = False


def cache_dir() -> Path:
    """Folder holding the compiled library (created)."""
    return native.cache_dir(CACHE_SUBFOLDER)


def _build() -> Path:
    return native.build_library("rate_loop", C_SOURCE, COMPILE_FLAGS, CACHE_SUBFOLDER)


def kernel() -> ctypes._CFuncPtr | None:
    """The compiled ``rate_loop(double *buffer)``, built on first use; None for the Python code
    (``LIGHTCREW_FC_KERNEL=python``, or no compiler: a warning says so once)."""
    global _KERNEL, _TRIED
    if os.environ.get("LIGHTCREW_FC_KERNEL", "c") == "python":
        return None
    if not _TRIED:
        _TRIED = True
        try:
            function = ctypes.CDLL(str(_build())).rate_loop
        except (OSError, RuntimeError) as error:
            LOGGER.warning("flight controller rate loop in Python (slower): %s", error)
        else:
            function.argtypes = [ctypes.c_void_p]
            function.restype = None
            _KERNEL = function
    return _KERNEL


class Slot:
    """One controller's buffer for :func:`kernel`: ``values`` (ctypes doubles, :data:`SIZE`)
    and its address ``pointer``; the constants are written once."""

    def __init__(self, constants: tuple[float, ...]) -> None:
        if len(constants) != N_CONSTANTS:
            raise ValueError(f"the rate loop takes {N_CONSTANTS} constants, got {len(constants)}")
        self.values = (ctypes.c_double * SIZE)()
        self.values[CONSTANTS:SIZE] = constants
        self.pointer = ctypes.addressof(self.values)

    def reset(self) -> None:
        """Clear the rate loop's state (derivative, previous rates, integrator)."""
        self.values[RATE_DOT:OUT_RATES_SP] = (0.0,) * (OUT_RATES_SP - RATE_DOT)
