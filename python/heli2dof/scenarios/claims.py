"""The paper's section-4 claims, checked against measured metrics."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..spec.config import RunSpec
from .metrics import total_variation, worst

SETTLING_CLAIM_S = 0.8
SETTLING_TOLERANCE_S = 0.05  # the claim is read off a figure: 0.8 s means "about 0.8 s"
ERROR_CLAIM_PCT = 0.4
OVERSHOOT_ZERO_PCT = 0.1
SMC_S3_ERROR_CLAIM_PCT = 16.0
CHATTER_RATIO = 10.0
# Our reading of the paper's simulations (docs/decisions.md, References): 10-s runs. A claim is
# judged only on runs that cover them; a shorter run says so instead of passing by default.
PAPER_RUN_S = 10.0


@dataclass
class Claim:
    text: str
    measured: str
    verdict: str  # "reproduces" | "does not reproduce" | "not evaluated"
    why: str = ""


def _fmt(x: float, unit: str = "") -> str:
    return "never" if x == float("inf") else f"{x:.3g}{unit}"


def _per_run(values: dict[tuple[str, str], float], unit: str) -> str:
    return "; ".join(f"{s} {law}: {_fmt(v, unit)}" for (s, law), v in values.items())


def _disturbed(spec: RunSpec | None) -> bool:
    return spec is not None and any(float(spec.plant.get(k, 0.0)) != 0.0 for k in ("d_amp_theta", "d_amp_psi"))


def _uncovered(m: dict[tuple[str, str], dict[str, Any]], keys: list[tuple[str, str]]) -> str:
    """Why these runs cannot support a claim about the paper's simulations, or ''."""
    short = [f"{s} {law} ({m[(s, law)]['stop_time_s']:g} s)" for s, law in keys if m[(s, law)]["stop_time_s"] < PAPER_RUN_S - 1e-9]
    if short:
        return (f"the runs {', '.join(short)} are shorter than the {PAPER_RUN_S:g}-s runs the claim is about; "
                "run with --stop-time 10 or longer")
    return ""


def evaluate(m: dict[tuple[str, str], dict[str, Any]], specs: dict[tuple[str, str], RunSpec] | None = None) -> list[Claim]:
    """`m[(scenario, law)]` holds the metrics of the paper's main runs, `specs` their settings
    (explanations speak of what the runs actually had). Every claim is in the list: one whose
    runs are not all in the job, or are too short, is "not evaluated", with the reason."""
    return [_claim(m, specs or {}, text, keys, judge) for text, keys, judge in _CLAIMS]


def _claim(m: dict[tuple[str, str], dict[str, Any]], specs: dict[tuple[str, str], RunSpec], text: str,
           keys: list[tuple[str, str]], judge: Any) -> Claim:
    have = [k for k in keys if k in m]
    missing = [k for k in keys if k not in m]
    reasons = []
    if missing:
        ran = ", ".join(f"{s} {law}" for s, law in sorted(m)) or "no run of the paper's scenarios"
        reasons.append(f"the claim is about {', '.join(f'{s} {law}' for s, law in missing)}, which this job did not run "
                       f"(it ran {ran}); run them with --scenarios and --laws")
    short = _uncovered(m, have)
    if short:
        reasons.append(short)
    if reasons:
        why = "; ".join(reasons)
        return Claim(text, "", "not evaluated", why[0].upper() + why[1:] + ".")
    return judge(m, specs, keys)


def _settling(m: dict[tuple[str, str], dict[str, Any]], specs: dict[tuple[str, str], RunSpec], keys: list[tuple[str, str]]) -> Claim:
    ts = {k: worst(m[k], "settling_time_5pct_s") for k in keys}
    ts2 = {k: worst(m[k], "settling_time_2pct_s") for k in keys}
    ok = all(v <= SETTLING_CLAIM_S + SETTLING_TOLERANCE_S for v in ts.values())
    mj = all(m[k]["reference"] == "minimum_jerk" and abs(m[k]["ref_duration_s"] - 1.0) < 1e-12 for k in keys)
    note = ("With our 1-s minimum-jerk reference the settling time is set by the reference itself "
            "(it enters the 5 % band at 0.78 s); the paper does not state its reference, so this "
            "agreement is by construction, not evidence.") if mj else ""
    return Claim(
        "S1-S2: both controllers settle in 0.8 s",
        "; ".join(f"{s} {law}: {_fmt(ts[(s, law)], ' s')} (5 %), {_fmt(ts2[(s, law)], ' s')} (2 %)" for s, law in keys),
        "reproduces" if ok else "does not reproduce",
        note if ok else "Outside the 5 % band after 0.85 s in " + ", ".join(
            f"{s} {law}" for (s, law), v in ts.items() if v > SETTLING_CLAIM_S + SETTLING_TOLERANCE_S) + ".",
    )


def _error(m: dict[tuple[str, str], dict[str, Any]], specs: dict[tuple[str, str], RunSpec], keys: list[tuple[str, str]]) -> Claim:
    err = {k: worst(m[k], "max_error_after_move_pct") for k in keys}
    ok = all(v < ERROR_CLAIM_PCT for v in err.values())
    return Claim("S1-S2: tracking error < 0.4 %", _per_run(err, " %"), "reproduces" if ok else "does not reproduce",
                 "" if ok else "The largest error after the move exceeds 0.4 % of the move amplitude in " + ", ".join(
                     f"{s} {law}" for (s, law), v in err.items() if v >= ERROR_CLAIM_PCT) + ".")


def _overshoot(m: dict[tuple[str, str], dict[str, Any]], specs: dict[tuple[str, str], RunSpec], keys: list[tuple[str, str]]) -> Claim:
    ov = {k: worst(m[k], "overshoot_pct") for k in keys}
    ok = all(v < OVERSHOOT_ZERO_PCT for v in ov.values())
    if ok:
        return Claim("S1-S2: zero overshoot", _per_run(ov, " %"), "reproduces")
    over = [k for k in keys if ov[k] >= OVERSHOOT_ZERO_PCT]
    parts = []
    ripple = [k for k in over if _disturbed(specs.get(k))]
    transient = [k for k in over if not _disturbed(specs.get(k))]
    if ripple:
        parts.append(", ".join(f"{s} {law} ({ov[(s, law)]:.3g} %)" for s, law in ripple) + ": these runs have the "
                     "sinusoidal disturbance, and the figure (the largest excursion beyond the target after it is first "
                     "reached) is its ripple, the same size as the tracking error, not a transient overshoot")
    if transient:
        parts.append(", ".join(f"{s} {law} ({ov[(s, law)]:.3g} %, {m[(s, law)]['reference']} reference)" for s, law in transient)
                     + ": no disturbance, so this is a real overshoot of the move")
    return Claim("S1-S2: zero overshoot", _per_run(ov, " %"), "does not reproduce",
                 f"Above {OVERSHOOT_ZERO_PCT:g} % in " + "; ".join(parts) + ".")


def _s3_srasmc(m: dict[tuple[str, str], dict[str, Any]], specs: dict[tuple[str, str], RunSpec], keys: list[tuple[str, str]]) -> Claim:
    e = worst(m[keys[0]], "max_error_after_move_pct")
    ts = worst(m[keys[0]], "settling_time_5pct_s")
    ok = e < ERROR_CLAIM_PCT and ts <= SETTLING_CLAIM_S + SETTLING_TOLERANCE_S
    return Claim("S3: SRASMC keeps its nominal performance", f"max error after the move {_fmt(e, ' %')}, settling (5 %) {_fmt(ts, ' s')}",
                 "reproduces" if ok else "does not reproduce",
                 "" if ok else "SRASMC's error or settling time under parameter variation is outside the nominal bounds.")


def _s3_smc_degrades(m: dict[tuple[str, str], dict[str, Any]], specs: dict[tuple[str, str], RunSpec], keys: list[tuple[str, str]]) -> Claim:
    e = worst(m[keys[0]], "max_error_after_move_pct")
    degraded = e > 5 * ERROR_CLAIM_PCT
    return Claim("S3: SMC degrades significantly",
                 f"max error after the move {_fmt(e, ' %')} (5x the nominal bound: {5 * ERROR_CLAIM_PCT:g} %)",
                 "reproduces" if degraded else "does not reproduce",
                 "" if degraded else "SMC keeps tracking within 5x the nominal bound under the parameter variation of these runs.")


def _s3_smc_16(m: dict[tuple[str, str], dict[str, Any]], specs: dict[tuple[str, str], RunSpec], keys: list[tuple[str, str]]) -> Claim:
    mt = m[keys[0]]
    e = worst(mt, "max_error_after_move_pct")
    et, ep = mt["theta"]["final_error_pct"], mt["psi"]["final_error_pct"]
    ok = e > SMC_S3_ERROR_CLAIM_PCT
    return Claim("S3: SMC's tracking error exceeds 16 %",
                 f"max error after the move {_fmt(e, ' %')} (final: pitch {et:.3g} %, yaw {ep:.3g} %)",
                 "reproduces" if ok else "does not reproduce",
                 "" if ok else
                 "Below 16 %. SMC's steady pitch offset comes from the smaller real control gain (thrust gains x0.8 over "
                 "doubled inertias) against the unchanged gravity term, so it is roughly a fixed angle and its size relative "
                 f"to the reference depends on the reference amplitude ({mt['theta_target']:g} rad pitch here), which the "
                 "paper does not state.")


def _s4_srasmc_stable(m: dict[tuple[str, str], dict[str, Any]], specs: dict[tuple[str, str], RunSpec], keys: list[tuple[str, str]]) -> Claim:
    mt = m[keys[0]]
    return Claim("S4: SRASMC preserves stability", f"bounded: {mt['bounded']}",
                 "reproduces" if mt["bounded"] else "does not reproduce",
                 "" if mt["bounded"] else "SRASMC leaves the bounded range in S4.")


def _s4_srasmc_performance(m: dict[tuple[str, str], dict[str, Any]], specs: dict[tuple[str, str], RunSpec], keys: list[tuple[str, str]]) -> Claim:
    mt = m[keys[0]]
    e = worst(mt, "max_error_after_move_pct")
    ok = mt["bounded"] and e < ERROR_CLAIM_PCT
    return Claim("S4: SRASMC preserves its nominal performance (error < 0.4 %)", f"max error after the move {_fmt(e, ' %')}",
                 "reproduces" if ok else "does not reproduce",
                 "" if ok else (f"The error after the move is {e / ERROR_CLAIM_PCT:.3g}x the nominal 0.4 % bound under parameter "
                                "variation plus disturbance." if mt["bounded"] else "SRASMC leaves the bounded range in S4."))


def _s4_smc(m: dict[tuple[str, str], dict[str, Any]], specs: dict[tuple[str, str], RunSpec], keys: list[tuple[str, str]]) -> Claim:
    mt = m[keys[0]]
    e = worst(mt, "max_error_after_move_pct")
    unstable = not mt["bounded"]
    spec = specs.get(keys[0])
    eta = float(spec.controller.get("eta", 1.0)) if spec else 1.0
    d = max(abs(float(spec.plant.get(k, 0.0))) for k in ("d_amp_theta", "d_amp_psi")) if spec else 0.0
    return Claim("S4: SMC becomes unstable", f"bounded: {mt['bounded']}, max error after the move {_fmt(e, ' %')}",
                 "reproduces" if unstable else "does not reproduce",
                 "" if unstable else
                 f"SMC stays bounded and keeps tracking with a steady offset: eta = {eta:g} "
                 f"{'exceeds' if eta > d else 'does not exceed'} the disturbance amplitude {d:g} rad/s2, and the "
                 "switching term plus K s dominate the model error of this plant at these amplitudes; nothing in "
                 "eq. (4) with the +-24 V limit makes it diverge here.")


def _chatter(m: dict[tuple[str, str], dict[str, Any]], specs: dict[tuple[str, str], RunSpec], keys: list[tuple[str, str]]) -> Claim:
    scen = [s for s in ("S1", "S2", "S3", "S4") if (s, "srasmc") in keys and (s, "smc") in keys]
    ratios = {s: total_variation(m[(s, "smc")]) / max(total_variation(m[(s, "srasmc")]), 1e-12) for s in scen}
    ok = bool(ratios) and all(r >= CHATTER_RATIO for r in ratios.values())
    return Claim("All scenarios: SRASMC control is smooth, SMC chatters",
                 "total variation of V, SMC / SRASMC: " + "; ".join(f"{s} {r:.0f}x" for s, r in ratios.items()),
                 "reproduces" if ok else "does not reproduce",
                 "" if ok else f"SMC's total variation is less than {CHATTER_RATIO:.0f}x SRASMC's in some scenario.")


_NOMINAL = [(s, law) for s in ("S1", "S2") for law in ("srasmc", "smc")]
_CLAIMS: list[tuple[str, list[tuple[str, str]], Any]] = [
    ("S1-S2: both controllers settle in 0.8 s", _NOMINAL, _settling),
    ("S1-S2: tracking error < 0.4 %", _NOMINAL, _error),
    ("S1-S2: zero overshoot", _NOMINAL, _overshoot),
    ("S3: SRASMC keeps its nominal performance", [("S3", "srasmc")], _s3_srasmc),
    ("S3: SMC degrades significantly", [("S3", "smc")], _s3_smc_degrades),
    ("S3: SMC's tracking error exceeds 16 %", [("S3", "smc")], _s3_smc_16),
    ("S4: SRASMC preserves stability", [("S4", "srasmc")], _s4_srasmc_stable),
    ("S4: SRASMC preserves its nominal performance (error < 0.4 %)", [("S4", "srasmc")], _s4_srasmc_performance),
    ("S4: SMC becomes unstable", [("S4", "smc")], _s4_smc),
    ("All scenarios: SRASMC control is smooth, SMC chatters",
     [(s, law) for s in ("S1", "S2", "S3", "S4") for law in ("srasmc", "smc")], _chatter),
]
