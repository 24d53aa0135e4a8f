"""The paper's section-4 claims, checked against measured metrics."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .metrics import total_variation, worst

SETTLING_CLAIM_S = 0.8
SETTLING_TOLERANCE_S = 0.05  # the claim is read off a figure: 0.8 s means "about 0.8 s"
ERROR_CLAIM_PCT = 0.4
OVERSHOOT_ZERO_PCT = 0.1
SMC_S3_ERROR_CLAIM_PCT = 16.0
CHATTER_RATIO = 10.0


@dataclass
class Claim:
    text: str
    measured: str
    verdict: str  # "reproduces" | "does not reproduce" | "partly"
    why: str = ""


def _fmt(x: float, unit: str = "") -> str:
    return "never" if x == float("inf") else f"{x:.3g}{unit}"


def _per_run(values: dict[tuple[str, str], float], unit: str) -> str:
    return "; ".join(f"{s} {law}: {_fmt(v, unit)}" for (s, law), v in values.items())


def evaluate(m: dict[tuple[str, str], dict[str, Any]]) -> list[Claim]:
    """`m[(scenario, law)]` holds the metrics of the paper's main runs."""
    claims: list[Claim] = []
    have = lambda s, law: (s, law) in m  # noqa: E731

    nominal = [(s, law) for s in ("S1", "S2") for law in ("srasmc", "smc") if have(s, law)]
    if nominal:
        ts = {k: worst(m[k], "settling_time_5pct_s") for k in nominal}
        ts2 = {k: worst(m[k], "settling_time_2pct_s") for k in nominal}
        ok = all(v <= SETTLING_CLAIM_S + SETTLING_TOLERANCE_S for v in ts.values())
        claims.append(Claim(
            "S1-S2: both controllers settle in 0.8 s",
            "; ".join(f"{s} {law}: {_fmt(ts[(s, law)], ' s')} (5 %), {_fmt(ts2[(s, law)], ' s')} (2 %)" for s, law in nominal),
            "reproduces" if ok else "does not reproduce",
            "With our 1-s minimum-jerk reference the settling time is set by the reference itself "
            "(it enters the 5 % band at 0.78 s); the paper does not state its reference, so this "
            "agreement is by construction, not evidence." if ok else
            "A controller stays outside the 5 % band longer than 0.85 s.",
        ))
        err = {k: worst(m[k], "max_error_after_move_pct") for k in nominal}
        ok = all(v < ERROR_CLAIM_PCT for v in err.values())
        claims.append(Claim(
            "S1-S2: tracking error < 0.4 %",
            _per_run(err, " %"),
            "reproduces" if ok else "does not reproduce",
            "" if ok else "The largest error after the move exceeds 0.4 % of the move amplitude.",
        ))
        ov = {k: worst(m[k], "overshoot_pct") for k in nominal}
        ok = all(v < OVERSHOOT_ZERO_PCT for v in ov.values())
        claims.append(Claim(
            "S1-S2: zero overshoot",
            _per_run(ov, " %"),
            "reproduces" if ok else "does not reproduce",
            "" if ok else "Above {:g} % in {}. The figure is the largest excursion beyond the target after it is first "
            "reached, so under the S2 disturbance it is the disturbance ripple (the same size as the tracking "
            "error), not a transient overshoot; without disturbance the overshoot is {}.".format(
                OVERSHOOT_ZERO_PCT,
                ", ".join(f"{s} {law} ({ov[(s, law)]:.3g} %)" for s, law in nominal if ov[(s, law)] >= OVERSHOOT_ZERO_PCT),
                "zero" if all(ov[k] < OVERSHOOT_ZERO_PCT for k in nominal if k[0] == "S1") else "also non-zero"),
        ))

    if have("S3", "srasmc"):
        e = worst(m[("S3", "srasmc")], "max_error_after_move_pct")
        ts = worst(m[("S3", "srasmc")], "settling_time_5pct_s")
        ok = e < ERROR_CLAIM_PCT and ts <= SETTLING_CLAIM_S + SETTLING_TOLERANCE_S
        claims.append(Claim(
            "S3: SRASMC keeps its nominal performance",
            f"max error after the move {_fmt(e, ' %')}, settling (5 %) {_fmt(ts, ' s')}",
            "reproduces" if ok else "does not reproduce",
            "" if ok else "SRASMC's error or settling time under parameter variation is outside the nominal bounds.",
        ))
    if have("S3", "smc"):
        mt = m[("S3", "smc")]
        e = worst(mt, "max_error_after_move_pct")
        et, ep = mt["theta"]["final_error_pct"], mt["psi"]["final_error_pct"]
        ok = e > SMC_S3_ERROR_CLAIM_PCT
        degraded = e > 5 * ERROR_CLAIM_PCT
        claims.append(Claim(
            "S3: SMC degrades significantly, tracking error > 16 %",
            f"max error after the move {_fmt(e, ' %')} (final: pitch {et:.3g} %, yaw {ep:.3g} %)",
            "reproduces" if ok else ("partly" if degraded else "does not reproduce"),
            "" if ok else
            "SMC does degrade (a steady pitch offset), but below 16 %: the offset comes from the "
            "0.4x smaller real control gain against the unchanged gravity term, so it is roughly a "
            "fixed angle and its size relative to the reference depends on the reference amplitude "
            "(0.3 rad here), which the paper does not state.",
        ))
    if have("S4", "srasmc"):
        mt = m[("S4", "srasmc")]
        e = worst(mt, "max_error_after_move_pct")
        ok = mt["bounded"] and e < ERROR_CLAIM_PCT
        claims.append(Claim(
            "S4: SRASMC preserves stability and performance",
            f"bounded: {mt['bounded']}, max error after the move {_fmt(e, ' %')}",
            "reproduces" if ok else ("partly" if mt["bounded"] else "does not reproduce"),
            "" if ok else "SRASMC stays bounded but its error exceeds the nominal 0.4 % bound under parameter variation plus disturbance.",
        ))
    if have("S4", "smc"):
        mt = m[("S4", "smc")]
        e = worst(mt, "max_error_after_move_pct")
        unstable = not mt["bounded"]
        claims.append(Claim(
            "S4: SMC becomes unstable",
            f"bounded: {mt['bounded']}, max error after the move {_fmt(e, ' %')}",
            "reproduces" if unstable else "does not reproduce",
            "" if unstable else
            "SMC stays bounded and keeps tracking with a steady offset: eta = 1 exceeds the "
            "disturbance bound 0.75 and the switching term plus K s dominate the model error of "
            "this plant at these amplitudes; nothing in eq. (4) with +-24 V makes it diverge here.",
        ))
    scen = [s for s in ("S1", "S2", "S3", "S4") if have(s, "srasmc") and have(s, "smc")]
    if scen:
        ratios = {s: total_variation(m[(s, "smc")]) / max(total_variation(m[(s, "srasmc")]), 1e-12) for s in scen}
        ok = all(r >= CHATTER_RATIO for r in ratios.values())
        claims.append(Claim(
            "All scenarios: SRASMC control is smooth, SMC chatters",
            "total variation of V, SMC / SRASMC: " + "; ".join(f"{s} {r:.0f}x" for s, r in ratios.items()),
            "reproduces" if ok else "does not reproduce",
            "" if ok else f"SMC's total variation is less than {CHATTER_RATIO:.0f}x SRASMC's in some scenario.",
        ))
    return claims
