"""The rig as the optimiser sees it: one communication step of the plant FMU, step for step.

The plant FMU advances eq. (1) by one RK4 step per communication step (h_max = h), the motors'
lag solved exactly under the held amplifier voltage at the stages' times, the dead band applied
to the lag state (heli::integrator::advance_rig). This module builds the same step as a CasADi
function, so that an optimum replayed through the FMU reproduces its trajectory to rounding
(amplified only by the open-loop pitch axis' own instability)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

# The plant FMU's parameters the model reads (the rig's and eq. (1)'s).
PLANT = ("m", "g", "l", "Jp", "Dp", "Jy", "Dy", "Kpp", "Kpy", "Kyp", "Kyy", "Vp_max", "Vy_max",
         "tau_p", "tau_y", "dead_band_p", "dead_band_y", "d_amp_theta", "d_amp_psi", "d_omega",
         "theta0", "psi0", "dtheta0", "dpsi0", "pitch_stop", "theta_min", "theta_max", "h_max")


@dataclass(frozen=True)
class Rig:
    """The plant's parameters (the FMU's values for one run) and the controller's timing."""

    p: dict[str, float]
    h: float  # communication step [s]
    sample_period: float  # the controller's [s]; a multiple of h
    output_delay: int  # communication steps

    @property
    def per_sample(self) -> int:
        return max(1, round(self.sample_period / self.h)) if self.sample_period > 0 else 1

    def v_max(self) -> tuple[float, float]:
        return float(self.p["Vp_max"]), float(self.p["Vy_max"])


def _dead_band(ca: Any, w: Any, b: float, width: float) -> Any:
    """The dead band `w - sign(w) b` outside `[-b, b]`, 0 inside; with `width > 0` its corners
    rounded by softplus, `width log(1 + e^((w - b) / width)) - width log(1 + e^((-w - b) / width))`,
    which differs from it by at most `width log 2` (at the corners) and tends to it as the width
    goes to 0: IPOPT needs a slope where a motor sits inside the band."""
    if b <= 0:
        return w
    if width <= 0:
        return ca.if_else(ca.fabs(w) <= b, 0, w - b * ca.sign(w))

    def softplus(x: Any) -> Any:
        # log(1 + e^z) without overflow: max(z, 0) + log(1 + e^-|z|).
        z = x / width
        return width * (ca.fmax(z, 0) + ca.log1p(ca.exp(-ca.fabs(z))))

    return softplus(w - b) - softplus(-w - b)


def step_function(rig: Rig, width: float = 0.0) -> Any:
    """`F(s, u, t) -> s+`: the state `s = (theta, psi, dtheta, dpsi, w_p, w_y)` one communication
    step after `t` with the amplifier's output `u` held (the dead band's corners rounded over
    `width` volts, see `_dead_band`)."""
    import casadi as ca

    p, h = rig.p, rig.h
    s, u, t = ca.SX.sym("s", 6), ca.SX.sym("u", 2), ca.SX.sym("t")
    m, g, l = p["m"], p["g"], p["l"]  # noqa: E741
    ml2 = m * l * l
    mgl, inv_jp = m * g * l, 1.0 / (p["Jp"] + ml2)
    tau = (p["tau_p"], p["tau_y"])
    band = (p["dead_band_p"], p["dead_band_y"])

    def decay(dt: float) -> list[float]:
        return [math.exp(-dt / x) if x > 0 else 0.0 for x in tau]

    def lagged(w0: Any, factors: list[float]) -> list[Any]:
        return [u[i] + (w0[i] - u[i]) * factors[i] for i in range(2)]

    def thrust(w: list[Any]) -> list[Any]:
        return [_dead_band(ca, w[i], band[i], width) for i in range(2)]

    def accel(x: Any, dx: Any, v: list[Any], d: list[Any]) -> list[Any]:
        sn, cs = ca.sin(x[0]), ca.cos(x[0])
        pitch = p["Kpp"] * v[0] + p["Kpy"] * v[1] - mgl * cs - p["Dp"] * dx[0] - ml2 * dx[1] ** 2 * sn * cs
        yaw = p["Kyp"] * v[0] + p["Kyy"] * v[1] - p["Dy"] * dx[1] + 2 * ml2 * dx[1] * dx[0] * sn * cs
        return [pitch * inv_jp + d[0], yaw / (p["Jy"] + ml2 * cs * cs) + d[1]]

    def dist(at: Any) -> list[Any]:
        return [p["d_amp_theta"] * ca.sin(p["d_omega"] * at), p["d_amp_psi"] * ca.sin(p["d_omega"] * at)]

    x, dx, w0 = s[0:2], s[2:4], s[4:6]
    # An axis without lag follows the amplifier at once, from the step's first stage on.
    v0 = thrust([w0[i] if tau[i] > 0 else u[i] for i in range(2)])
    vh = thrust(lagged(w0, decay(0.5 * h)))
    wf = lagged(w0, decay(h))
    vf = thrust(wf)
    dm = dist(t + 0.5 * h)

    def stage(xs: Any, dxs: Any, v: list[Any], d: list[Any]) -> tuple[Any, Any]:
        return dxs, ca.vertcat(*accel(xs, dxs, v, d))

    k1x, k1v = stage(x, dx, v0, dist(t))
    k2x, k2v = stage(x + 0.5 * h * k1x, dx + 0.5 * h * k1v, vh, dm)
    k3x, k3v = stage(x + 0.5 * h * k2x, dx + 0.5 * h * k2v, vh, dm)
    k4x, k4v = stage(x + h * k3x, dx + h * k3v, vf, dist(t + h))
    xn = x + (k1x + 2 * (k2x + k3x) + k4x) * (h / 6)
    dxn = dx + (k1v + 2 * (k2v + k3v) + k4v) * (h / 6)
    return ca.Function("step", [s, u, t], [ca.vertcat(xn, dxn, *wf)])


def minimum_jerk(t: Any, start: float, duration: float, target: float) -> Any:
    """The controller's built-in reference (heli::reference), numpy or float."""
    import numpy as np

    r = np.clip((np.asarray(t, dtype=float) - start) / duration, 0.0, 1.0)
    return target * r**3 * (10 - 15 * r + 6 * r * r)
