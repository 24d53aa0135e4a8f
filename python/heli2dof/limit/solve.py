"""The optimal-control problem and its solution: direct multiple shooting over the controller's
samples, IPOPT through CasADi.

Decision variables: one command per sample (what any digital controller on the rig can choose),
held over `sample_period` and reaching the amplifier `output_delay` steps late (0 V before the
first arrives), within the amplifiers' limits; the states at the sample nodes, joined by the plant
FMU's own step (`model.step_function`). The objective is the worst tracking error in % of each
axis' move, over the chosen window, as an epigraph variable `gamma` (`|e_i(t_j)| <= gamma
|target_i| / 100` at every communication point `t_j` of the window), plus a vanishing penalty on
the commands' changes that picks, among the voltage sequences with the same worst error, the
least jagged one. Noise and the encoders' quantisation are left out: they are not the plant's to
beat, and any controller pays them on top."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from .model import Rig, minimum_jerk, step_function

MEASURES = ("after_move", "whole_run")
# The penalty on the commands' changes [per V^2, against gamma in %]: small enough to move the
# optimum's gamma by well under 1e-6 %.
SMOOTHING = 1e-9
# Samples per shooting interval: the states are decision variables every SAMPLES_PER_NODE
# samples (10 ms), well inside the open-loop pitch axis' time constant (about 1 s).
SAMPLES_PER_NODE = 5
# The dead band's rounding in the continuation [V]: the last differs from the exact dead band by
# at most 0.0007 V, at its corners.
DEAD_BAND_WIDTHS = (0.001,)


@dataclass(frozen=True)
class Task:
    """One problem: the rig, the reference (the controller's built-in minimum-jerk move), the
    horizon and the measure."""

    rig: Rig
    stop_time: float
    ref_start: float
    ref_duration: float
    target: tuple[float, float]
    measure: str


@dataclass(frozen=True)
class Solution:
    gamma_pct: float  # the optimum's worst error [% of the move]
    commands: np.ndarray  # (K, 2): one per sample
    applied: np.ndarray  # (M, 2): the amplifier's output over each communication step
    time: np.ndarray  # (M + 1,)
    angles: np.ndarray  # (M + 1, 2): theta, psi as the optimiser's model has them
    status: str
    iterations: int
    seconds: float
    nodes: np.ndarray  # (6, N + 1): the shooting nodes' states (a warm start)


def applied_voltages(commands: np.ndarray, steps: int, per_sample: int, delay: int) -> np.ndarray:
    """What the amplifier holds over each communication step: the command of the last sample
    at or before the point `delay` steps earlier, 0 V before the first arrives."""
    out = np.zeros((steps, 2))
    for j in range(delay, steps):
        out[j] = commands[min((j - delay) // per_sample, len(commands) - 1)]
    return out


def hover(p: dict[str, float], theta: float) -> np.ndarray:
    """The voltages that hold the beam at rest at `theta` (g0 u = -f0)."""
    a = np.array([[p["Kpp"], p["Kpy"]], [p["Kyp"], p["Kyy"]]])
    return np.linalg.solve(a, [p["m"] * p["g"] * p["l"] * np.cos(theta), 0.0])


def solve(task: Task, progress: Callable[[str], None] | None = None) -> Solution:
    """The optimum of `task`. The dead band's kink gives IPOPT no slope where a motor sits inside
    it (at the start, both do), so a rig with one is solved by continuation: without the dead
    band first, then with its corners rounded over DEAD_BAND_WIDTHS volts, each solve starting
    from the last one's optimum; the last width is so small that the FMU's exact dead band gives
    the same error (the replay checks it)."""
    band = task.rig.p["dead_band_p"] > 0 or task.rig.p["dead_band_y"] > 0
    if not band:
        return _solve(task, None, 0.0)
    smooth = replace(task, rig=replace(task.rig, p={**task.rig.p, "dead_band_p": 0.0, "dead_band_y": 0.0}))
    sol = _solve(smooth, None, 0.0)
    iterations, seconds = sol.iterations, sol.seconds
    for width in DEAD_BAND_WIDTHS:
        if progress is not None:
            progress(f"dead band rounded over {width:g} V")
        sol = _solve(task, sol, width)
        iterations, seconds = iterations + sol.iterations, seconds + sol.seconds
    return replace(sol, iterations=iterations, seconds=seconds)


def _solve(task: Task, start: Solution | None, width: float) -> Solution:
    import casadi as ca

    rig = task.rig
    h, P, d = rig.h, rig.per_sample, rig.output_delay
    steps = int(round(task.stop_time / h))
    K = -(-(steps - d) // P)  # samples whose command reaches the amplifier within the run
    F = step_function(rig, width)
    # The first `d` steps run at 0 V from the initial state: no controller acts on them.
    s0 = np.array([rig.p["theta0"], rig.p["psi0"], rig.p["dtheta0"], rig.p["dpsi0"], 0.0, 0.0])
    s = ca.DM(s0)
    lead_in = [np.array(s).ravel()]
    for j in range(d):
        s = F(s, ca.DM.zeros(2), j * h)
        lead_in.append(np.array(s).ravel())
    # One shooting interval: Q samples of P steps each from node n at t0 = (d + n Q P) h.
    Q = SAMPLES_PER_NODE
    N = -(-K // Q)
    K = N * Q  # commands past the run's end change nothing that is measured
    sk, uk, tk = ca.SX.sym("s", 6), ca.SX.sym("u", 2 * Q), ca.SX.sym("t")
    states, x = [], sk
    for q in range(Q):
        for i in range(P):
            x = F(x, uk[2 * q:2 * q + 2], tk + (q * P + i) * h)
            states.append(x)
    G = ca.Function("interval", [sk, uk, tk], [ca.vertcat(*states)]).map(N, "serial")

    opti = ca.Opti()
    S = opti.variable(6, N + 1)
    U = opti.variable(2, K)
    gamma = opti.variable()
    t0 = (d + np.arange(N) * Q * P) * h
    # (2 Q, N): each interval's Q commands, column by column.
    Ublocks = ca.reshape(U, 2 * Q, N)
    out = G(S[:, :N], Ublocks, ca.DM(t0).T)  # (6 Q P, N)
    opti.subject_to(S[:, 0] == ca.DM(lead_in[-1]))
    opti.subject_to(out[6 * (Q * P - 1):6 * Q * P, :] == S[:, 1:])
    vmax = rig.v_max()
    for i in range(2):
        opti.subject_to(opti.bounded(-vmax[i], U[i, :], vmax[i]))
    # Every communication point after the lead-in: row i of each interval's block.
    L = Q * P
    t_pts = (d + np.arange(N)[None, :] * L + np.arange(1, L + 1)[:, None]) * h  # (L, N)
    ref = [minimum_jerk(t_pts, task.ref_start, task.ref_duration, task.target[a]) for a in range(2)]
    if task.measure == "after_move":
        inside = t_pts >= task.ref_start + task.ref_duration - 1e-12
    else:
        inside = np.ones_like(t_pts, dtype=bool)
    inside &= t_pts <= task.stop_time + 1e-12
    flat = np.flatnonzero(inside.T.ravel())  # column-major: interval n, then step i
    for a in range(2):
        angle = ca.vec(out[[6 * i + a for i in range(L)], :])
        err = (angle[flat.tolist()] - ca.DM(ref[a].T.ravel()[flat])) * (100.0 / abs(task.target[a]))
        opti.subject_to(opti.bounded(-gamma, err, gamma))
    if rig.p.get("pitch_stop"):
        pitch = ca.vec(out[[6 * i for i in range(L)], :])
        opti.subject_to(opti.bounded(rig.p["theta_min"], pitch, rig.p["theta_max"]))
    opti.subject_to(gamma >= 0)
    du = U[:, 1:] - U[:, :-1]
    opti.minimize(gamma + SMOOTHING * ca.sumsqr(du))
    # A start on the reference, the motors at the hover voltages of the way.
    nodes = np.r_[t0, t0[-1] + L * h]
    guess = np.zeros((6, N + 1))
    for a in range(2):
        guess[a] = minimum_jerk(nodes, task.ref_start, task.ref_duration, task.target[a])
        guess[2 + a] = np.gradient(guess[a], L * h)
    vm = np.array(vmax)[:, None]
    hv = np.clip(np.array([hover(rig.p, th) for th in guess[0]]).T, -vm, vm)
    guess[4:] = hv
    ts = (d + np.arange(K) * P) * h
    th_s = minimum_jerk(ts, task.ref_start, task.ref_duration, task.target[0])
    if start is None:
        opti.set_initial(S, guess)
        opti.set_initial(U, np.clip(np.array([hover(rig.p, th) for th in th_s]).T, -vm, vm))
        opti.set_initial(gamma, 100.0)
    else:
        opti.set_initial(S, start.nodes)
        opti.set_initial(U, start.commands.T)
        opti.set_initial(gamma, max(start.gamma_pct, 1e-3))
    opti.solver("ipopt", {"print_time": False, "expand": False},
                {"print_level": 0, "sb": "yes", "tol": 1e-9, "max_iter": 3000, "mu_strategy": "adaptive"})
    started = time.perf_counter()
    try:
        sol = opti.solve()
        status = "solved"
        val = sol.value
    except RuntimeError:
        status = str(opti.stats().get("return_status", "failed"))
        if status in ("NonIpopt_Exception_Thrown", "User_Requested_Stop"):
            # A Ctrl-C or SIGTERM (KeyboardInterrupt, raised when IPOPT calls back into Python)
            # ends the command, as it does anywhere else: it is not an optimum.
            raise KeyboardInterrupt(status) from None
        # Not converged to the tolerance: report what IPOPT reached, and say so.
        val = opti.debug.value
    seconds = time.perf_counter() - started
    commands = np.array(val(U)).reshape(2, K).T
    block = np.array(val(out)).reshape(6 * L, N)
    angles = np.empty((1 + d + N * L, 2))
    angles[: d + 1] = np.array(lead_in)[:, :2]
    for i in range(L):
        angles[d + 1 + i:: L][:N] = block[6 * i:6 * i + 2].T
    angles = angles[: steps + 1]
    return Solution(
        gamma_pct=float(val(gamma)),
        commands=commands,
        applied=applied_voltages(commands, steps, P, d),
        time=np.arange(steps + 1) * h,
        angles=angles,
        status=status,
        iterations=int(opti.stats().get("iter_count", -1)),
        seconds=seconds,
        nodes=np.array(val(S)).reshape(6, N + 1),
    )


def worst_error_pct(t: np.ndarray, angles: np.ndarray, task: Task) -> float:
    """The measure itself, from a trajectory: what the replay is checked with."""
    if task.measure == "after_move":
        keep = t >= task.ref_start + task.ref_duration - 1e-12
    else:
        keep = np.ones_like(t, dtype=bool)
    worst = 0.0
    for a in range(2):
        r = minimum_jerk(t[keep], task.ref_start, task.ref_duration, task.target[a])
        worst = max(worst, float(np.max(np.abs(angles[keep, a] - r)) * 100 / abs(task.target[a])))
    return worst
