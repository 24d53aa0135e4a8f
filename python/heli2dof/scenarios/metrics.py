"""Performance figures of one closed-loop run."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..masters.cosim import RunResult

CHANNELS = (("theta", "theta_target", "Vp"), ("psi", "psi_target", "Vy"))
HF_CUTOFF_HZ = 10.0  # above the closed loop's bandwidth: what is here is chattering or noise
BOUND_ANGLE = 10.0  # rad: beyond this the beam has spun around; call the run unbounded
REFERENCE_KINDS = {1: "minimum_jerk", 2: "step", 3: "sine", 4: "external"}


def settling_time(t: np.ndarray, x: np.ndarray, target: float, band: float, t0: float) -> float | None:
    """Time from the start of the move after which |x - target| stays within band*|target|."""
    outside = np.abs(x - target) > band * abs(target)
    if not outside.any():
        return 0.0
    last = int(np.flatnonzero(outside)[-1])
    if last + 1 >= len(t):
        return None
    return float(t[last + 1] - t0)


def hf_rms(t: np.ndarray, u: np.ndarray, cutoff: float = HF_CUTOFF_HZ) -> float | None:
    """RMS of the part of `u` above `cutoff` Hz: Welch's estimate of the power spectral density
    (2-s Hann segments, linear trend removed), integrated from the cut-off to the Nyquist
    frequency. None when the run is too short or not uniformly sampled to say."""
    from scipy.signal import welch

    dt = np.diff(t)
    if len(t) < 64 or not np.all(np.isfinite(u)) or np.ptp(dt[:-1] if len(dt) > 1 else dt) > 1e-9 * dt[0]:
        return None
    fs = 1.0 / float(dt[0])
    f, p = welch(u, fs=fs, nperseg=min(len(u), int(round(2.0 * fs))), detrend="linear")
    df = float(f[1] - f[0])
    return float(np.sqrt(np.sum(p[f > cutoff]) * df))


def run_metrics(r: RunResult) -> dict[str, Any]:
    c = r.columns
    t = c["time"]
    p = r.controller_params
    kind = REFERENCE_KINDS.get(int(p["reference"]), "?")
    t0 = p["ref_start"]
    # The move the controller tracks (a feasible reference stretches ref_duration); the paper's
    # move is ref_duration's, and the error against it is reported beside.
    used = p.get("ref_duration_used", p["ref_duration"])
    stretched = kind == "minimum_jerk" and used != p["ref_duration"]
    t_end_move = t0 + (used if kind == "minimum_jerk" else 0.0)
    # Steps are judged after the same 1-s window as the minimum-jerk move.
    after = t >= t0 + max(p["ref_duration"], 1.0) if kind == "step" else t >= t_end_move
    finite = all(bool(np.isfinite(c[k]).all()) for k in ("theta", "psi", "dtheta", "dpsi", "Vp", "Vy"))
    bounded = finite and float(np.max(np.abs(np.r_[c["theta"], c["psi"]]))) < BOUND_ANGLE
    out: dict[str, Any] = {
        "run": r.spec.name,
        "scenario": r.spec.scenario,
        "variant": r.spec.variant,
        "law": r.spec.law,
        "reference": kind,
        "ref_duration_s": float(p["ref_duration"]),
        "ref_duration_used_s": float(used),
        "theta_target": float(p["theta_target"]),
        "psi_target": float(p["psi_target"]),
        "stop_time_s": float(t[-1]),
        "bounded": bounded,
        "saturated_fraction": float(np.mean(c["saturated"])),
        "refused_updates": int(c["refused_updates"][-1]),
    }
    dt = np.diff(t)
    for x_name, target_name, u_name in CHANNELS:
        x = c[x_name]
        xd = c[f"{x_name}_d"]
        target = p[target_name]
        amp = abs(target) if target != 0 else 1.0
        e = x - xd
        ch: dict[str, Any] = {}
        if kind in ("minimum_jerk", "step") and target != 0:
            ch["settling_time_2pct_s"] = settling_time(t, x, target, 0.02, t0)
            ch["settling_time_5pct_s"] = settling_time(t, x, target, 0.05, t0)
            ch["overshoot_pct"] = float(max(0.0, np.max(np.sign(target) * (x - target))) / amp * 100)
        ch["max_error_after_move_pct"] = float(np.max(np.abs(e[after])) / amp * 100) if after.any() else None
        if stretched:
            # Against the paper's move: the same minimum jerk over ref_duration, judged after it.
            r = np.clip((t - t0) / p["ref_duration"], 0.0, 1.0)
            late = t >= t0 + p["ref_duration"]
            e_paper = x - target * r**3 * (10 - 15 * r + 6 * r * r)
            ch["max_error_after_paper_move_pct"] = float(np.max(np.abs(e_paper[late])) / amp * 100) if late.any() else None
        else:
            ch["max_error_after_paper_move_pct"] = ch["max_error_after_move_pct"]
        # The move included: where a move cannot be followed (S3/S4's yaw on the rig) this is
        # the figure the physical limit bounds from below.
        ch["max_error_whole_run_pct"] = float(np.max(np.abs(e)) / amp * 100)
        if stretched:
            ch["max_error_whole_run_paper_pct"] = float(np.max(np.abs(e_paper)) / amp * 100)
        else:
            ch["max_error_whole_run_paper_pct"] = ch["max_error_whole_run_pct"]
        ch["rms_error_after_move_pct"] = float(np.sqrt(np.mean(e[after] ** 2)) / amp * 100) if after.any() else None
        ch["final_error_pct"] = float(abs(e[-1]) / amp * 100)
        ch["iae_rad_s"] = float(np.sum(0.5 * (np.abs(e[1:]) + np.abs(e[:-1])) * dt))
        u = c[u_name]
        ch["peak_abs_voltage_V"] = float(np.max(np.abs(u)))
        ch["total_variation_V"] = float(np.sum(np.abs(np.diff(u))))
        ch["hf_rms_V"] = hf_rms(t, u)
        out[x_name] = ch
    return out


def worst(m: dict[str, Any], key: str) -> float:
    """The worse of the two channels; a missing figure (never settled) counts as infinite."""
    vals = [m[ch].get(key) for ch in ("theta", "psi")]
    return max(float("inf") if v is None else float(v) for v in vals)


def total_variation(m: dict[str, Any]) -> float:
    return float(m["theta"]["total_variation_V"] + m["psi"]["total_variation_V"])
