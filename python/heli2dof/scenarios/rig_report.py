"""The rig effects in the report: what each one does to the tracking error, the control's total
variation and its content above 10 Hz for both laws; which of the paper's claims hold on the
laboratory rig; and how much noise, delay and lag each law tolerates in S1 before it misses the
paper's 0.4 % bound, found by bisection over real runs."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

from . import claims as claims_mod
from ..spec.config import RunSpec
from ..masters.cosim import RunResult
from .metrics import run_metrics, total_variation, worst

PRESET = "laboratory_rig"
BOUND_PCT = claims_mod.ERROR_CLAIM_PCT
SCENARIOS = ("S1", "S2", "S3", "S4")
LAWS = ("srasmc", "smc")
# Geometric bisection steps of a continuous level: the bracket shrinks by 2^-STEPS in log scale.
STEPS = 9


def rig_variants(data: dict[str, Any]) -> list[str]:
    return [name for name, v in data.get("variant", {}).items() if v.get("group") == "rig"]


def compensation_variants(data: dict[str, Any]) -> list[str]:
    """The variants in which the controller compensates the rig (docs/compensation.md)."""
    return [name for name, v in data.get("variant", {}).items() if v.get("group") == "compensation"]


def compensation_section(metrics: list[dict[str, Any]], variants: list[str], titles: dict[str, str],
                         figures: dict[str, str]) -> list[str]:
    """The compensated runs beside the preset's, per scenario and law: the error after the move
    against the reference tracked and against the paper's move, the error over the whole run, and
    the voltages' total variation and content above 10 Hz."""
    by = {(m["scenario"], m["variant"], m["law"]): m for m in metrics}
    lines = [
        "## The controller compensating the rig",
        "",
        f"The {PRESET} preset again, the controller now compensating what the rig adds (docs/compensation.md): a lead "
        "on the motors' lag, the law acting on the state its own model predicts over the loop's delay, and, where a "
        "variant sets it, a move stretched until its feedforward fits the amplifiers. The least error any controller "
        "could reach on this rig is `heli2dof limit`'s (docs/compensation.md, The physical limit).",
        "",
        "| variant | what it sets |",
        "|---|---|",
        *[f"| {v} | {titles.get(v, v)} |" for v in variants],
        "",
        "Max error after the move (the reference tracked; after the paper's 1-s move against the paper's reference, "
        "where the variant stretches it), max error over the whole run, total variation of both voltages [V], the "
        "larger RMS above 10 Hz [V]:",
        "",
        "| scenario | law | run | after the move | after the paper's move | whole run | total variation | above 10 Hz |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for scen in SCENARIOS:
        for law in LAWS:
            for v in [PRESET, *variants]:
                m = by.get((scen, v, law))
                if m is None:
                    continue
                unb = "" if m["bounded"] else " (unbounded)"
                lines.append(f"| {scen} | {law} | {v} | {_g(worst(m, 'max_error_after_move_pct'))}{unb} "
                             f"| {_g(worst(m, 'max_error_after_paper_move_pct'))} | {_g(worst(m, 'max_error_whole_run_pct'))} "
                             f"| {_g(total_variation(m))} | {_g(hf(m))} |")
    lines.append("")
    for v in variants:
        cells = [f"[{s}]({figures[f'rigfx_{v}_{s}']})" for s in SCENARIOS if f"rigfx_{v}_{s}" in figures]
        if cells:
            lines += [f"{v} in the paper's layout: " + ", ".join(cells) + ".", ""]
    return lines


def hf(m: dict[str, Any]) -> float:
    """The larger RMS above 10 Hz of the two voltages [V] (inf when unknown)."""
    vals = [m[ch].get("hf_rms_V") for ch in ("theta", "psi")]
    return max(float("inf") if v is None else float(v) for v in vals)


def passes(m: dict[str, Any]) -> bool:
    return bool(m["bounded"]) and worst(m, "max_error_after_move_pct") <= BOUND_PCT


# ---- thresholds -----------------------------------------------------------------------------

@dataclass(frozen=True)
class Sweep:
    name: str
    what: str
    unit: str
    lo: float
    hi: float
    integer: bool
    apply: Callable[[RunSpec, float], RunSpec]


def _with(spec: RunSpec, plant: dict[str, Any] | None = None, controller: dict[str, Any] | None = None) -> RunSpec:
    return replace(spec, variant="threshold", plant={**spec.plant, **(plant or {})},
                   controller={**spec.controller, **(controller or {})})


SWEEPS = [
    # Rates from the noisy angles by backward difference (no filter lag, which alone already
    # costs the 0.4 % bound: see rig_velocity_filter), so that the sweep measures the noise.
    Sweep("noise (rates differenced)", "white noise on both angles (std), rates by backward difference of the noisy angles",
          "rad", 1e-7, 1e-1, False,
          lambda s, x: _with(s, {"noise_theta": x, "noise_psi": x, "seed": 1}, {"velocity_source": "backward_difference"})),
    Sweep("noise (rates measured)", "white noise on both angles (std), rates from the plant without noise",
          "rad", 1e-7, 1e-1, False,
          lambda s, x: _with(s, {"noise_theta": x, "noise_psi": x, "seed": 1})),
    Sweep("delay", "output delay", "communication steps", 0, 256, True,
          lambda s, x: _with(s, controller={"output_delay": int(x)})),
    Sweep("lag", "motor lag time constant, both axes", "s", 1e-5, 1.0, False,
          lambda s, x: _with(s, {"tau_p": x, "tau_y": x})),
]


@dataclass
class Threshold:
    sweep: str
    what: str
    unit: str
    law: str
    largest_pass: float | None  # None: fails at the smallest level tried
    smallest_fail: float | None  # None: passes at the largest level tried
    tried: list[tuple[float, float, bool]] = field(default_factory=list)  # level, error %, pass


def threshold(sw: Sweep, base: RunSpec, sim: Callable[[RunSpec], RunResult], stage: Callable[[str], None]) -> Threshold:
    out = Threshold(sw.name, sw.what, sw.unit, base.law, None, None)

    def ok(x: float) -> bool:
        stage(f"threshold of {sw.name} for {base.law} in {base.scenario}: trying {x:.4g} {sw.unit}")
        m = run_metrics(sim(sw.apply(base, x)))
        good = passes(m)
        out.tried.append((x, worst(m, "max_error_after_move_pct"), good))
        return good

    lo, hi = sw.lo, sw.hi
    if not ok(lo):
        return out
    if sw.integer:
        # Exponential search for the first failure, then bisection on the integers.
        step = 1
        while lo + step <= hi and ok(lo + step):
            lo, step = lo + step, step * 2
        if lo + step > hi:
            if ok(hi):
                out.largest_pass = hi
                return out
            step = hi - lo
        f = lo + step
        while f - lo > 1:
            mid = (lo + f) // 2
            lo, f = (mid, f) if ok(mid) else (lo, mid)
        out.largest_pass, out.smallest_fail = lo, f
        return out
    if ok(hi):
        out.largest_pass = hi
        return out
    f = hi
    for _ in range(STEPS):
        mid = math.sqrt(lo * f)
        lo, f = (mid, f) if ok(mid) else (lo, mid)
    out.largest_pass, out.smallest_fail = lo, f
    return out


def thresholds(base: dict[str, RunSpec], sim: Callable[[RunSpec], RunResult], stage: Callable[[str], None]) -> list[Threshold]:
    """Every sweep for every law whose S1 run is in `base` (law -> the paper's S1 spec), each
    run through `sim` (a job's Co-Simulation runner)."""
    from ..masters.twoway import split_map

    # Each search is a chain of runs, independent of the others: two at a time.
    pairs = [(sw, law) for sw in SWEEPS for law in LAWS if law in base]
    return split_map(lambda p: threshold(p[0], base[p[1]], sim, stage), pairs)


@dataclass
class LeftOut:
    effect: str  # the rig variant whose settings were removed from the preset
    law: str
    max_error_pct: float
    bounded: bool
    hf_rms_V: float


def leave_one_out(data: dict[str, Any], base: dict[str, RunSpec], sim: Callable[[RunSpec], RunResult],
                  stage: Callable[[str], None]) -> list[LeftOut]:
    """S1 on the preset without one effect at a time (its variant's settings taken out of the
    preset's): which effects cost a law the preset."""
    variants = data.get("variant", {})
    preset = variants.get(PRESET)
    if preset is None:
        return []
    out = []
    effects = [v for v in rig_variants(data) if v != PRESET]
    for i, v in enumerate(effects):
        for law in LAWS:
            if law not in base:
                continue
            stage(f"S1 on {PRESET} without {v} ({i + 1}/{len(effects)}), {law}")
            tables = {t: {k: x for k, x in preset.get(t, {}).items() if k not in variants[v].get(t, {})}
                      for t in ("plant", "controller")}
            spec = _with(replace(base[law], variant=f"{PRESET}_without_{v}"), tables["plant"], tables["controller"])
            m = run_metrics(sim(spec))
            out.append(LeftOut(v, law, worst(m, "max_error_after_move_pct"), bool(m["bounded"]), hf(m)))
    return out


def leave_one_out_table(rows: list[LeftOut], by: dict[tuple[str, str, str], dict[str, Any]]) -> list[str]:
    out = ["| S1 on the preset without | SRASMC max err [%] | SMC max err [%] | SRASMC / SMC RMS above 10 Hz [V] |",
           "|---|---|---|---|"]
    full = {law: by.get(("S1", PRESET, law)) for law in LAWS}
    if all(full.values()):
        out.append(f"| (nothing: the whole preset) | {_g(worst(full['srasmc'], 'max_error_after_move_pct'))} "
                   f"| {_g(worst(full['smc'], 'max_error_after_move_pct'))} | {_g(hf(full['srasmc']))} / {_g(hf(full['smc']))} |")
    cell = {(r.effect, r.law): r for r in rows}
    for effect in dict.fromkeys(r.effect for r in rows):
        a, b = cell.get((effect, "srasmc")), cell.get((effect, "smc"))
        if a is None or b is None:
            continue
        mark = lambda r: _g(r.max_error_pct) + ("" if r.bounded else " (unbounded)") + (" (meets 0.4 %)" if r.bounded and r.max_error_pct <= BOUND_PCT else "")  # noqa: E731
        out.append(f"| {effect} | {mark(a)} | {mark(b)} | {_g(a.hf_rms_V)} / {_g(b.hf_rms_V)} |")
    return out


# ---- the tables ---------------------------------------------------------------------------

def _g(x: float | None, digits: int = 3) -> str:
    if x is None:
        return "-"
    return "never" if x == float("inf") else f"{x:.{digits}g}"


def effects_table(by: dict[tuple[str, str, str], dict[str, Any]], variants: list[str]) -> list[str]:
    """Per effect and law: the error after the move in each scenario, and the control's total
    variation and content above 10 Hz against the paper's runs (summed / largest over S1..S4)."""
    scen = [s for s in SCENARIOS if any((s, "", law) in by for law in LAWS)]
    head = " | ".join(f"max err {s} [%]" for s in scen)
    out = [f"| effect | law | {head} | TV of V [V] (x paper's) | RMS of V above 10 Hz [V] (x paper's) |",
           "|---|---|" + "---|" * len(scen) + "---|---|"]
    for v in ["", *variants]:
        for law in LAWS:
            rows = [by.get((s, v, law)) for s in scen]
            ref = [by.get((s, "", law)) for s in scen]
            if any(r is None for r in rows):
                continue
            errs = " | ".join(_g(worst(r, "max_error_after_move_pct")) + ("" if r["bounded"] else " (unbounded)") for r in rows)
            tv = sum(total_variation(r) for r in rows)
            tv0 = sum(total_variation(r) for r in ref if r is not None)
            h = max(hf(r) for r in rows)
            h0 = max(hf(r) for r in ref if r is not None)
            out.append(f"| {v or 'none (the paper)'} | {law} | {errs} | {_g(tv, 4)} ({_g(tv / tv0 if tv0 else None)}) "
                       f"| {_g(h)} ({_g(h / h0 if h0 else None)}) |")
    return out


def thresholds_table(ts: list[Threshold]) -> list[str]:
    out = ["| effect (S1, one at a time) | law | largest level meeting 0.4 % | smallest level missing it | runs |",
           "|---|---|---|---|---|"]
    for t in ts:
        lp = _g(t.largest_pass, 4) if t.largest_pass is not None else f"none (fails at {_g(t.tried[0][0], 3)})"
        sf = _g(t.smallest_fail, 4) if t.smallest_fail is not None else f"none up to {_g(t.tried[-1][0], 3)}"
        out.append(f"| {t.sweep}: {t.what} [{t.unit}] | {t.law} | {lp} | {sf} | {len(t.tried)} |")
    return out


def findings(by: dict[tuple[str, str, str], dict[str, Any]], variants: list[str], ts: list[Threshold],
             left_out: list[LeftOut]) -> list[str]:
    """Where SRASMC's advantage survives and where it does not, in words, from the numbers."""
    lines = ["### Where SRASMC's advantage survives", ""]
    for v in variants:
        s3 = (by.get(("S3", v, "srasmc")), by.get(("S3", v, "smc")))
        s1 = (by.get(("S1", v, "srasmc")), by.get(("S1", v, "smc")))
        if None in s3 or None in s1:
            continue
        if inert_here(by, v):
            lines.append(f"- **{v}**: changes no run of this job (every run equals the paper's to the bit: the effect "
                         "is never reached), so it shows nothing either way.")
            continue
        e_r, e_s = worst(s3[0], "max_error_after_move_pct"), worst(s3[1], "max_error_after_move_pct")
        h_r, h_s = hf(s1[0]), hf(s1[1])
        tv_r, tv_s = total_variation(s1[0]), total_variation(s1[1])
        robust = "keeps" if e_r < e_s else "loses"
        smooth = "keeps" if tv_r * claims_mod.CHATTER_RATIO <= tv_s else "loses"
        lines.append(
            f"- **{v}**: robustness {robust} its edge (S3 error after the move: SRASMC {_g(e_r)} %, SMC {_g(e_s)} %); "
            f"smoothness {smooth} it (S1 total variation SRASMC {_g(tv_r, 4)} V vs SMC {_g(tv_s, 4)} V; above 10 Hz "
            f"{_g(h_r)} V vs {_g(h_s)} V). S1 within 0.4 %: SRASMC {'yes' if passes(s1[0]) else 'no'}, "
            f"SMC {'yes' if passes(s1[1]) else 'no'}.")
    by_sweep: dict[str, dict[str, Threshold]] = {}
    for law, name in (("srasmc", "SRASMC"), ("smc", "SMC")):
        whole = by.get(("S1", PRESET, law))
        rows = [r for r in left_out if r.law == law]
        if whole is None or not rows:
            continue
        e0 = worst(whole, "max_error_after_move_pct")
        culprits = [r for r in rows if r.bounded and r.max_error_pct * 10 <= e0]
        if culprits:
            lines.append(f"- On the preset, {name}'s S1 error of {_g(e0)} % falls below a tenth without "
                         + " or without ".join(f"{r.effect} ({_g(r.max_error_pct)} %)" for r in culprits)
                         + ": those effects, not the others, cost it the preset.")
    for t in ts:
        by_sweep.setdefault(t.sweep, {})[t.law] = t
    for name, laws in by_sweep.items():
        if set(laws) != set(LAWS):
            continue
        a, b = laws["srasmc"], laws["smc"]
        va = -1.0 if a.largest_pass is None else a.largest_pass
        vb = -1.0 if b.largest_pass is None else b.largest_pass
        who = "SRASMC" if va > vb else "SMC" if vb > va else "neither law"
        lines.append(f"- {name}: {who} tolerates more before missing 0.4 % in S1 "
                     f"(SRASMC up to {_g(a.largest_pass, 4)}, SMC up to {_g(b.largest_pass, 4)} {a.unit}).")
    lines.append("")
    return lines


def inert_here(by: dict[tuple[str, str, str], dict[str, Any]], variant: str) -> bool:
    """Whether every run of `variant` has the metrics of the paper's run it varies (both axes):
    an effect that is never reached (a stop the beam never comes near) changes nothing."""
    pairs = [(m, by.get((s, "", law))) for (s, v, law), m in by.items() if v == variant]
    return bool(pairs) and all(p is not None and m["theta"] == p["theta"] and m["psi"] == p["psi"] for m, p in pairs)


def in_short(by: dict[tuple[str, str, str], dict[str, Any]], variants: list[str], ts: list[Threshold]) -> list[str]:
    """The answer in three sentences, from the same criteria as the findings below."""
    robust: dict[bool, list[str]] = {True: [], False: []}
    smooth: dict[bool, list[str]] = {True: [], False: []}
    inert = [v for v in variants if inert_here(by, v)]
    for v in variants:
        r3, s3, r1, s1 = (by.get(k) for k in (("S3", v, "srasmc"), ("S3", v, "smc"), ("S1", v, "srasmc"), ("S1", v, "smc")))
        if None in (r3, s3, r1, s1) or v in inert:
            continue
        robust[worst(r3, "max_error_after_move_pct") < worst(s3, "max_error_after_move_pct")].append(v)
        smooth[total_variation(r1) * claims_mod.CHATTER_RATIO <= total_variation(s1)].append(v)
    if not robust[True] and not robust[False]:
        return []
    say = lambda xs: ", ".join(xs) if xs else "none"  # noqa: E731
    lines = ["**In short.**",
             f"SRASMC's robustness edge (a smaller S3 error than SMC's under the parameter variation) survives "
             f"{say(robust[True])}, and is lost with {say(robust[False])}.",
             f"Its smoothness edge (at least {claims_mod.CHATTER_RATIO:g}x less total variation than SMC in S1) survives "
             f"{say(smooth[True])}, and is lost with {say(smooth[False])}."]
    if inert:
        lines.append(f"{say(inert)} changes no run here: its runs equal the paper's to the bit (the effect is never "
                     "reached, e.g. the beam never comes near a stop), so it says nothing about either edge.")
    more = {t.sweep: t for t in ts if t.law == "smc"}
    fewer = [t.sweep for t in ts if t.law == "srasmc" and t.sweep in more
             and (t.largest_pass or 0.0) < (more[t.sweep].largest_pass or 0.0)]
    if ts:
        lines.append(f"In S1, SMC tolerates more than SRASMC of: {say(fewer)} (thresholds below).")
    return [" ".join(lines), ""]


def preset_claims(by: dict[tuple[str, str, str], dict[str, Any]], specs: list[RunSpec]) -> list[claims_mod.Claim]:
    m = {(s, law): r for (s, v, law), r in by.items() if v == PRESET}
    sp = {(s.scenario, s.law): s for s in specs if s.variant == PRESET}
    return claims_mod.evaluate(m, sp) if m else []


def section(metrics: list[dict[str, Any]], specs: list[RunSpec], variants: list[str], titles: dict[str, str],
            ts: list[Threshold], figures: dict[str, str], claims_table: Callable[[list[claims_mod.Claim]], list[str]],
            left_out: list[LeftOut] | None = None) -> list[str]:
    by = {(m["scenario"], m["variant"], m["law"]): m for m in metrics}
    lines = [
        "## Rig effects",
        "",
        "The paper's simulations have no actuator limits per axis, no motor dynamics, no encoders, no noise, no delay, "
        "no sampling and no stops. Here each effect of a real 2-DOF helicopter rig is switched on alone, then all "
        f"together (`{PRESET}`), in S1..S4 with both laws. The sensors are outputs of the plant FMU (`*_meas`, beside "
        "the true states, which judge the result); the rate estimate, the sample period and the delay belong to the "
        "controller FMU, as they do to a rig's software. Where each number comes from: docs/rig.md.",
        "",
        *in_short(by, variants, ts),
        "| variant | what it sets |",
        "|---|---|",
        *[f"| {v} | {titles.get(v, v)} |" for v in variants],
        "",
        "### What each effect does",
        "",
        "Max error after the move (the true angle against the reference), the total variation of both voltages summed "
        "over the scenarios, and the larger RMS of the voltages above 10 Hz (Welch spectrum) over the scenarios; in "
        "brackets the ratio to the same law's run without rig effects.",
        "",
        *effects_table(by, variants),
        "",
    ]
    pc = preset_claims(by, specs)
    if pc:
        lines += [f"### The paper's claims on the {PRESET} preset", "", *claims_table(pc), ""]
    if ts:
        lines += [
            "### How much each law tolerates (S1)",
            "",
            "The largest level of one effect at which a law still meets the paper's 0.4 % bound in S1 (the error after "
            f"the move, both channels), by geometric bisection over runs ({STEPS} halvings of the bracket in log scale) "
            "or, for the delay, an exponential search and integer bisection. It assumes pass/fail changes once along "
            "the level; every level tried is in metrics.json (`rig_thresholds`). The noise is seed 1 in every run.",
            "",
            *thresholds_table(ts),
            "",
        ]
    if left_out:
        lines += [
            "### Which effects cost the preset (S1)",
            "",
            f"S1 on the {PRESET} preset with one effect taken out at a time (its variant's settings removed, the rest kept).",
            "",
            *leave_one_out_table(left_out, by),
            "",
        ]
    lines += findings(by, variants, ts, left_out or [])
    for key in sorted(figures):
        if key.startswith("rig_"):
            lines += [f"![{key}]({figures[key]})", ""]
    each = [v for v in variants if v != PRESET]
    linked = [(v, [(s, figures[f"rigfx_{v}_{s}"]) for s in SCENARIOS if f"rigfx_{v}_{s}" in figures]) for v in each]
    linked = [(v, figs) for v, figs in linked if figs]
    if linked:
        lines += ["Each effect alone, in the same layout:", "", "| effect | " + " | ".join(SCENARIOS) + " |",
                  "|---|" + "---|" * len(SCENARIOS)]
        for v, figs in linked:
            cells = dict(figs)
            lines.append(f"| {v} | " + " | ".join(f"[{s}]({cells[s]})" if s in cells else "" for s in SCENARIOS) + " |")
        lines.append("")
    return lines


def figure_jobs(results: list[RunResult], variants: list[str], compensating: frozenset[str] = frozenset()) -> list[tuple[str, str, Callable[[Path], None]]]:
    """The paper's figure layout for every rig variant and scenario: the preset's as `rig_S{n}`
    (shown in the report), each effect's as `rigfx_{variant}_S{n}` (linked from it)."""
    from . import figures

    by = {(r.spec.scenario, r.spec.variant, r.spec.law): r for r in results}
    jobs: list[tuple[str, str, Callable[[Path], None]]] = []
    for v in variants:
        for s in SCENARIOS:
            runs = {law: by[(s, v, law)] for law in LAWS if (s, v, law) in by}
            if not runs:
                continue
            if v == PRESET:
                key, name, title = f"rig_{s}", f"fig_rig_{s}.png", f"{s} on the laboratory rig (every effect at its preset; docs/rig.md)"
            elif v in compensating:
                key, name, title = f"rigfx_{v}_{s}", f"fig_{v}_{s}.png", f"{s} on the laboratory rig, the controller compensating it: {v}"
            else:
                key, name, title = f"rigfx_{v}_{s}", f"fig_{v}_{s}.png", f"{s} with one rig effect: {v}"
            jobs.append((key, name, lambda p, runs=runs, title=title: figures.scenario_figure(runs, title, p)))
    return jobs


def summary_job(metrics: list[dict[str, Any]], variants: list[str]) -> tuple[str, str, Callable[[Path], None]] | None:
    from . import figures

    by = {(m["scenario"], m["variant"], m["law"]): m for m in metrics}
    if not any((s, v, law) in by for s in SCENARIOS for v in variants for law in LAWS):
        return None
    return ("rig_summary", "fig_rig_effects.png", lambda p: figures.rig_summary_figure(by, ["", *variants], BOUND_PCT, p))
