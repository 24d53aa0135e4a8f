"""The main job: all four scenarios through the real FMUs, the claims that reproduce, the
outputs, and failure behaviour."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
from conftest import run_scenarios
from heli2dof.scenarios.metrics import total_variation, worst

# About 180 s on 2 cores: started first (conftest.py).
pytestmark = pytest.mark.long(180)

SCEN = ("S1", "S2", "S3", "S4")
LAWS = ("srasmc", "smc")
REQUIRED = ["time", "theta", "psi", "theta_d", "psi_d", "Vp", "Vy", "s_theta", "s_psi"]
# Stated bound for SRASMC's error after the move in every scenario (the paper's 0.4 % holds
# in S1-S3; S4 measures about 0.54 %, see report.md).
SRASMC_ERROR_BOUND_PCT = 0.6


@pytest.fixture(scope="module")
def metrics(results: Path) -> dict[tuple[str, str], dict]:
    data = json.loads((results / "metrics.json").read_text())
    return {(m["scenario"], m["law"]): m for m in data["runs"] if not m["variant"]}


def test_every_output_is_written(results: Path) -> None:
    for s in SCEN:
        assert (results / f"fig_{s}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (results / f"fig_{s}.png").stat().st_size > 20_000
        for law in LAWS:
            header = (results / f"{s}_{law}.csv").read_text().splitlines()[0].split(",")
            assert set(REQUIRED) <= set(header)
            if law == "srasmc":
                assert {"W_hat_1_1", "g_hat_2_2", "adapting"} <= set(header)
    report = (results / "report.md").read_text()
    assert "## Claims" in report and "## Beyond the paper" in report and "## Assumptions" in report
    for s in SCEN:
        assert f"fig_{s}.png" in report
    assert (results / "HeliClosedLoop.ssp").is_file()
    assert not list(results.glob(".staging-*"))


def test_csv_has_one_row_per_communication_point(results: Path) -> None:
    data = np.loadtxt(results / "S1_srasmc.csv", delimiter=",", skiprows=1)
    assert data.shape[0] == 10_001
    assert np.allclose(np.diff(data[:, 0]), 1e-3)


def test_all_main_runs_stay_bounded(metrics: dict) -> None:
    assert all(metrics[(s, law)]["bounded"] for s in SCEN for law in LAWS)


def test_srasmc_tracks_in_every_scenario(metrics: dict) -> None:
    for s in SCEN:
        e = worst(metrics[(s, "srasmc")], "max_error_after_move_pct")
        assert e < SRASMC_ERROR_BOUND_PCT, f"{s}: {e} %"
    for s in ("S1", "S2", "S3"):
        assert worst(metrics[(s, "srasmc")], "max_error_after_move_pct") < 0.4


def test_nominal_settling_near_0_8_s(metrics: dict) -> None:
    for s in ("S1", "S2"):
        for law in LAWS:
            assert worst(metrics[(s, law)], "settling_time_5pct_s") <= 0.85


def test_smc_chatters_many_times_more_than_srasmc(metrics: dict) -> None:
    for s in SCEN:
        ratio = total_variation(metrics[(s, "smc")]) / total_variation(metrics[(s, "srasmc")])
        assert ratio > 10, f"{s}: {ratio}"


def test_smc_pitch_error_under_parameter_variation_is_well_above_srasmcs(metrics: dict) -> None:
    for s in ("S3", "S4"):
        smc = metrics[(s, "smc")]["theta"]["max_error_after_move_pct"]
        srasmc = metrics[(s, "srasmc")]["theta"]["max_error_after_move_pct"]
        assert smc > 10 * srasmc and smc > 3.0, (s, smc, srasmc)


def test_claims_table_states_a_verdict_for_every_claim(results: Path) -> None:
    claims = json.loads((results / "metrics.json").read_text())["claims"]
    assert len(claims) == 10
    # Each claim is one statement, judged whole: no "partly".
    assert all(c["verdict"] in ("reproduces", "does not reproduce") for c in claims)
    assert all(c["why"] for c in claims if c["verdict"] != "reproduces")


def test_published_law_loses_step_tracking_and_freezing_restores_it(results: Path) -> None:
    runs = {m["run"]: m for m in json.loads((results / "metrics.json").read_text())["runs"]}
    assert worst(runs["S1_step_srasmc"], "max_error_after_move_pct") > 50
    assert worst(runs["S1_step_smc"], "max_error_after_move_pct") < 1
    for s in ("S1", "S2"):
        assert worst(runs[f"{s}_step_freeze_srasmc"], "max_error_after_move_pct") < 1


def test_command_line_overrides(tmp_path: Path, fmu_dir: Path) -> None:
    r = run_scenarios(tmp_path, fmu_dir, "--scenarios", "S1", "--laws", "srasmc", "--stop-time", "2", "--step", "2e-3",
                      "--no-variants", "--set", "controller.K_theta=30", "--csv", "full")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in tmp_path.glob("*.csv")) == ["S1_srasmc.csv"]
    data = np.loadtxt(tmp_path / "S1_srasmc.csv", delimiter=",", skiprows=1)
    assert data.shape[0] == 1001 and data[-1, 0] == 2.0
    spec = json.loads((tmp_path / "metrics.json").read_text())["specs"][0]
    assert spec["controller"]["K_theta"] == 30
    # A 2-s run cannot support claims about the paper's 10-s runs: each says so.
    claims = json.loads((tmp_path / "metrics.json").read_text())["claims"]
    assert len(claims) == 10 and all(c["verdict"] == "not evaluated" for c in claims)
    # The claims S1 SRASMC takes part in say that it is too short; every other one that its
    # runs are not in the job, naming them.
    for c in claims:
        assert ("shorter than the 10-s runs" in c["why"]) == (c["text"].startswith(("S1-S2", "All scenarios"))), c
        assert "which this job did not run (it ran S1 srasmc)" in c["why"], c
    # The report says what the job changed, in the assumptions and above the claims.
    report = (tmp_path / "report.md").read_text()
    assert "**This job changed the paper's set-up**: `--set controller.K_theta=30`, `--set step=0.002`, `--set stop_time=2.0`" in report
    assert "K = diag(20,20)" in report and "as changed by this job" in report
    assert "These verdicts are on runs this job modified" in (tmp_path / "claims.txt").read_text()


def test_a_job_with_one_law_leaves_the_claims_about_the_other_not_evaluated(tmp_path: Path, fmu_dir: Path) -> None:
    """`--laws srasmc`: a claim that needs SMC's runs is not judged on their absence."""
    r = run_scenarios(tmp_path, fmu_dir, "--scenarios", "S1,S2", "--laws", "srasmc", "--no-variants", "--csv", "none")
    assert r.returncode == 0, r.stderr
    claims = {c["text"]: c for c in json.loads((tmp_path / "metrics.json").read_text())["claims"]}
    chatter = claims["All scenarios: SRASMC control is smooth, SMC chatters"]
    assert chatter["verdict"] == "not evaluated" and "S1 smc" in chatter["why"] and "it ran S1 srasmc, S2 srasmc" in chatter["why"]
    assert claims["S1-S2: tracking error < 0.4 %"]["verdict"] == "not evaluated"
    assert claims["S4: SMC becomes unstable"]["verdict"] == "not evaluated"
    # Nothing of the paper's set-up was changed: no such note.
    assert "This job changed" not in (tmp_path / "report.md").read_text()


def test_user_scenario_file_adds_a_scenario(tmp_path: Path, fmu_dir: Path) -> None:
    extra = tmp_path / "mine.toml"
    extra.write_text('[scenario.S5]\ntitle = "heavier"\nplant_scale = { m = 1.5 }\nstop_time = 1.0\n')
    out = tmp_path / "out"
    r = run_scenarios(out, fmu_dir, "--scenario-file", str(extra), "--scenarios", "S5", "--no-variants")
    assert r.returncode == 0, r.stderr
    assert (out / "S5_srasmc.csv").is_file() and (out / "S5_smc.csv").is_file()


def test_failing_fmu_call_gives_a_clear_error_and_no_partial_results(tmp_path: Path, fmu_dir: Path) -> None:
    """A value inside every declared range that the FMUs cannot compute with (a yaw rate whose
    square overflows): the controller refuses to output a non-finite voltage at t = 0."""
    (tmp_path / "keep.txt").write_text("earlier results")
    r = run_scenarios(tmp_path, fmu_dir, "--scenarios", "S1,S2", "--no-variants", "--set", "plant.dpsi0=1e200")
    assert r.returncode == 1
    assert "Heli2DofController" in r.stderr and "fmi2GetReal" in r.stderr and "no finite control output" in r.stderr
    assert "No results were written" in r.stderr and "Traceback" not in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]


def test_unknown_scenario_is_a_usage_error(tmp_path: Path, fmu_dir: Path) -> None:
    r = run_scenarios(tmp_path, fmu_dir, "--scenarios", "S9")
    assert r.returncode == 2 and "scenario 'S9' is not defined" in r.stderr


def test_report_compares_model_exchange_with_the_cosimulation(results: Path) -> None:
    data = json.loads((results / "metrics.json").read_text())
    rows = {d["scenario"]: d for d in data["interfaces"] if d["interface"].startswith("FMI 2 ME")}
    assert sorted(rows) == list(SCEN)
    for d in data["interfaces"]:
        if d["interface"] == "FMI 3 CS":
            # The same binary behind the other ABI: bit for bit.
            assert all(v == 0.0 for v in d["max_abs"].values()) and d["note"].startswith("bit-identical"), d
        elif d["interface"].startswith("FMI 3 ME"):
            assert d["note"].startswith("identical to FMI 2 ME"), d
    for s, d in rows.items():
        # The continuous-time loop is close to the 1-ms co-simulation, but not identical: the
        # co-simulation holds the voltage over each step.
        assert 1e-8 < d["max_abs"]["theta"] < 1e-3, (s, d["max_abs"])
        assert d["fine_max_abs"]["theta"] < d["max_abs"]["theta"], s
        assert d["interface"].startswith("FMI 2 ME")
    # The reason is measured, not assumed: in S1 (no adaptation outside the dead zone) the
    # difference is first order in the step.
    assert "first order in the step" in rows["S1"]["note"]
    report = (results / "report.md").read_text()
    assert "## Interfaces" in report and report.count("| FMI 2 ME") == 4 and report.count("| FMI 3 CS |") == 4
    assert "![interfaces](fig_interfaces.png)" in report
    assert (results / "fig_interfaces.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_model_exchange_interface_runs_the_scenarios(tmp_path: Path, fmu_dir: Path, results: Path) -> None:
    r = run_scenarios(tmp_path, fmu_dir, "--interface", "me", "--no-variants", "--scenarios", "S1,S3", "--csv", "full")
    assert r.returncode == 0, r.stderr
    me = json.loads((tmp_path / "metrics.json").read_text())
    assert me["interface"] == "me" and {m["run"] for m in me["runs"]} == {"S1_srasmc", "S3_srasmc"}
    assert "through their Model Exchange interface" in (tmp_path / "report.md").read_text()
    cs = {m["run"]: m for m in json.loads((results / "metrics.json").read_text())["runs"]}
    for m in me["runs"]:
        # Same claims-level answer through both interfaces (the paper's 0.4 % bound), with
        # errors within 0.01 percentage points of each other (the 1-ms hold is the difference).
        a, b = worst(m, "max_error_after_move_pct"), worst(cs[m["run"]], "max_error_after_move_pct")
        assert a < 0.4 and b < 0.4 and abs(a - b) < 0.01, (m["run"], a, b)
    a = np.loadtxt(tmp_path / "S3_srasmc.csv", delimiter=",", skiprows=1)
    assert a.shape[0] == 10_001
    # FMI 3.0 Co-Simulation writes the same CSVs as FMI 2.0, bit for bit.
    out3 = tmp_path / "fmi3"
    r = run_scenarios(out3, fmu_dir, "--fmi", "3", "--no-variants", "--scenarios", "S2", "--csv", "full")
    assert r.returncode == 0, r.stderr
    for law in LAWS:
        assert (out3 / f"S2_{law}.csv").read_bytes() == (results / f"S2_{law}.csv").read_bytes()
    assert "FMI 3.0 FMUs" in (out3 / "report.md").read_text()
    r = run_scenarios(tmp_path / "x", fmu_dir, "--interface", "me", "--laws", "smc")
    assert r.returncode == 2 and "--laws smc with --interface me" in r.stderr and not (tmp_path / "x").exists()


RIG = ["rig_amplifiers", "rig_lag", "rig_dead_band", "rig_encoders", "rig_velocity_filter", "rig_noise", "rig_delay",
       "rig_sampling", "rig_pitch_stop", "laboratory_rig"]


def test_default_run_answers_the_rig_question(results: Path) -> None:
    data = json.loads((results / "metrics.json").read_text())
    by = {(m["scenario"], m["variant"], m["law"]): m for m in data["runs"]}
    for v in RIG:
        for s in SCEN:
            for law in LAWS:
                assert (s, v, law) in by, (s, v, law)
                header = (results / f"{s}_{v}_{law}.csv").read_text().splitlines()[0].split(",")
                assert {"theta_meas", "psi_meas", "dtheta_meas", "dpsi_meas"} <= set(header)
    # The effects act: the preset changes every run, a stop that is never reached changes none.
    for s in SCEN:
        for law in LAWS:
            assert by[(s, "laboratory_rig", law)]["theta"] != by[(s, "", law)]["theta"]
            assert by[(s, "rig_pitch_stop", law)]["theta"] == by[(s, "", law)]["theta"]
            assert by[(s, "", law)]["theta"]["hf_rms_V"] > 0
    # SMC chatters above 10 Hz, SRASMC hardly (the paper's smoothness claim, in a spectrum).
    assert by[("S1", "", "smc")]["theta"]["hf_rms_V"] > 10 * by[("S1", "", "srasmc")]["theta"]["hf_rms_V"]
    # Thresholds: every sweep for both laws, bracketing a pass and a fail with runs that did.
    ts = data["rig_thresholds"]
    assert {(t["sweep"], t["law"]) for t in ts} == {(n, law) for n in ("noise (rates differenced)", "noise (rates measured)",
                                                                         "delay", "lag") for law in LAWS}
    for t in ts:
        tried = {level: ok for level, _, ok in t["tried"]}
        if t["largest_pass"] is not None:
            assert tried[t["largest_pass"]], t
        if t["smallest_fail"] is not None:
            assert not tried[t["smallest_fail"]], t
        if t["largest_pass"] is not None and t["smallest_fail"] is not None:
            assert t["largest_pass"] < t["smallest_fail"]
            if t["sweep"] == "delay":
                assert t["smallest_fail"] == t["largest_pass"] + 1
            else:
                assert t["smallest_fail"] / t["largest_pass"] < 1.1, t
        # A delay, lag or noise of zero is the paper's run, which meets the bound in S1.
        assert t["largest_pass"] is not None, t
    report = (results / "report.md").read_text()
    section = report[report.index("## Rig effects"):]
    for v in RIG:
        assert f"| {v} | srasmc |" in section and f"| {v} | smc |" in section
        assert f"**{v}**" in section
    assert "### The paper's claims on the laboratory_rig preset" in section
    # On the preset SRASMC stays bounded in S4 but misses the bound by orders of magnitude: two
    # claims, two verdicts, none of them "partly".
    preset = section[section.index("### The paper's claims on the laboratory_rig preset"):]
    assert "| S4: SRASMC preserves stability | bounded: True | **reproduces** |" in preset
    assert re.search(r"\| S4: SRASMC preserves its nominal performance \(error < 0.4 %\) \| [^|]+ \| \*\*does not reproduce\*\* \| "
                     r"The error after the move is [0-9.]+x the nominal", preset), preset[:2000]
    assert "partly" not in report
    assert section.count("| noise (rates measured):") == 2 and section.count("| lag:") == 2
    for name in ["fig_rig_S1.png", "fig_rig_S2.png", "fig_rig_S3.png", "fig_rig_S4.png", "fig_rig_effects.png"]:
        assert f"]({name})" in section
        assert (results / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The rig runs stay out of the paper's sections.
    assert "laboratory_rig" not in report[:report.index("## Rig effects")]


def test_rig_preset_runs_bit_identically_through_fmi3(tmp_path: Path, fmu_dir: Path, results: Path) -> None:
    r = run_scenarios(tmp_path, fmu_dir, "--fmi", "3", "--variants", "laboratory_rig", "--scenarios", "S1",
                      "--csv", "full", "--no-thresholds", "--no-interfaces")
    assert r.returncode == 0, r.stderr
    for law in LAWS:
        assert (tmp_path / f"S1_laboratory_rig_{law}.csv").read_bytes() == (results / f"S1_laboratory_rig_{law}.csv").read_bytes()
    got = json.loads((tmp_path / "metrics.json").read_text())
    assert got["rig_thresholds"] == [] and got["interfaces"] == []
    assert "through all four interfaces" not in (tmp_path / "report.md").read_text()
    assert not (tmp_path / "fig_interfaces.png").exists()
    assert "through all four interfaces" in (results / "report.md").read_text()
    # Model Exchange leaves the rig variants out rather than failing on them.
    from heli2dof.scenarios.job import parse_args, prepare

    _, specs = prepare(parse_args(["--interface", "me", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "me")]))
    variants = {s.variant for s in specs}
    assert "transposed" in variants and not variants & set(RIG)
    _, specs = prepare(parse_args(["--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "cs")]))
    assert set(RIG) <= {s.variant for s in specs}


def test_work_split_with_a_forked_child_comes_back_in_order_and_its_failures_are_raised_here(tmp_path: Path) -> None:
    from heli2dof.masters.twoway import split_map
    from heli2dof.scenarios.writer import draw_all

    assert split_map(lambda x: (x, os.getpid()), []) == []
    got = split_map(lambda x: (x * x, os.getpid()), list(range(7)))
    assert [v for v, _ in got] == [x * x for x in range(7)]
    two = (os.cpu_count() or 1) > 1 and hasattr(os, "fork")
    # Where it can, one child takes the odd-indexed items; this process the others.
    assert {pid for _, pid in got[0::2]} == {os.getpid()}
    assert {pid for _, pid in got[1::2]} == ({got[1][1]} if two else {os.getpid()}) and (got[1][1] != os.getpid()) == two

    def fails_at(bad: int, exc: BaseException) -> Callable[[int], int]:
        def fn(x: int) -> int:
            if x == bad:
                raise exc
            return x
        return fn

    with pytest.raises(ValueError, match="no data"):  # the child's own exception, raised here
        split_map(fails_at(3, ValueError("no data")), list(range(5)))

    class Unpicklable(Exception):
        def __reduce__(self):  # type: ignore[no-untyped-def]
            raise TypeError("not this one")

    with pytest.raises(RuntimeError if two else Unpicklable, match="Unpicklable: lost"):
        split_map(fails_at(1, Unpicklable("lost")), list(range(4)))

    def ok(path: Path) -> None:
        path.write_text(path.name)

    stages: list[str] = []
    draw_all([(f"f{i}.png", tmp_path / f"f{i}.png", ok) for i in range(5)], stages.append)
    assert sorted(p.read_text() for p in tmp_path.iterdir()) == [f"f{i}.png" for i in range(5)]
    # The child says its own stages; this process's list holds its own.
    assert stages == [f"figure {i}/5: f{i - 1}.png" for i in (range(1, 6, 2) if two else range(1, 6))]


def test_the_readme_figure_is_what_the_default_job_draws(results: Path) -> None:
    """The README shows docs/img/fig_S3.png as what `cargo xtask scenarios` draws: it must be the
    job's own figure, byte for byte, so that a change of the model or the figures shows there too
    (copy results/fig_S3.png over it when the job's figure changes for a reason)."""
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    assert "](docs/img/fig_S3.png)" in readme
    shown = Path(__file__).resolve().parents[2] / "docs" / "img" / "fig_S3.png"
    assert shown.read_bytes() == (results / "fig_S3.png").read_bytes()
