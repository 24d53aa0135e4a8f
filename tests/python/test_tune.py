"""`heli2dof tune`: every spec mistake is one line and exit 2 with nothing written; the same seed
gives the same trials and design, an interrupted tuning resumes to exactly that; the chosen
design runs in every route (fmpy master, native runner, SSP under fmpy and under our master)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from heli2dof.tune.cli import main as tune_main

# About 200 s on 2 cores: started first (conftest.py).
pytestmark = pytest.mark.long(200)

ROOT = Path(__file__).resolve().parents[2]

SMALL = """
title = "small"
{law}
variant = "laboratory_rig"
scenarios = ["S1", "S3"]
seed = {seed}
stop_time = 4.0

[[parameter]]
name = "K"
parameters = ["K_theta", "K_psi"]
range = [2.0, 40.0]
scale = "log"

[[parameter]]
parameter = "c_theta"
range = [2.0, 20.0]

[[parameter]]
parameter = "projection"

[constraints]
max_time_saturated = 0.9

[optimizer]
trials = {trials}
batch = 8

[verify]
scenarios = {verify}
"""


def small_spec(tmp: Path, seed: int = 7, trials: int | str = 24, verify: bool = False, name: str = "small.toml",
               law: str = 'law = "srasmc"') -> Path:
    p = tmp / name
    p.write_text(SMALL.format(seed=seed, trials=trials, verify="true" if verify else "false", law=law))
    return p


def run_tune(*args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "heli2dof.tune", *args, "--no-progress"], capture_output=True, text=True,
                          cwd=ROOT, timeout=timeout)


K_ONLY = "[[parameter]]\nparameter = 'K_theta'\nrange = [1.0, 2.0]"
BAD = [
    ("titel = 'x'", "spec.titel: unknown key (did you mean 'title'?)"),
    ("scenarios = ['S9']", "scenarios: unknown scenario 'S9'"),
    ("variant = 'lab_rig'", "variant = 'lab_rig': unknown"),
    ("law = 'pid'", "law = 'pid': unknown"),
    ("[[parameter]]\nparameter = 'K_thta'\nrange = [1.0, 2.0]", "Heli2DofController has no variable 'K_thta' (did you mean 'K_theta'?)"),
    ("[[parameter]]\nparameter = 'K_theta'\nrange = [5.0, 2.0]", "parameter[0].range = [5.0, 2.0]: empty"),
    ("[[parameter]]\nparameter = 'K_theta'\nrange = [0.0, 2.0]\nscale = 'log'", "a log scale needs LOW > 0"),
    ("[[parameter]]\nparameter = 'K_theta'\nrange = [1.0, 2.0]\nscale = 'cubic'", "parameter[0].scale = 'cubic': unknown"),
    ("[[parameter]]\nparameter = 'projection'\nrange = [0.0, 1.0]", "projection is Boolean; give choices"),
    ("[[parameter]]\nparameter = 'theta'\nrange = [0.0, 1.0]", "'theta' is not settable"),
    ("[[parameter]]\nparameter = 'K_theta'\nrange = [1.0, 2.0]\n[optimizer]\nsampler = 'cmaes'", "optimizer.sampler = 'cmaes': unknown"),
    ("[[parameter]]\nparameter = 'K_theta'\nrange = [1.0, 2.0]\n[optimizer]\ntrials = 0", "optimizer.trials = 0: expected an integer >= 1"),
    ("[[parameter]]\nparameter = 'K_theta'\nrange = [1.0, 2.0]\n[objectives]\ntracking = 'iae'", "objectives.tracking = 'iae': unknown"),
    ("[[parameter]]\nparameter = 'K_theta'\nrange = [1.0, 2.0]\n[constraints]\nmax_time_saturated = 2.0", "a fraction of the run"),
    ("law = 'smc'\n[[parameter]]\nparameter = 'projection'", "projection acts on SRASMC's adaptation; SMC has none"),
    ("law = 'smc'\n[[parameter]]\nparameter = 'Gamma2_1'\nrange = [0.1, 1.0]", "Gamma2_1 acts on SRASMC's adaptation"),
    ("law = 'smc'\nlaws = ['smc']", "give law = \"NAME\" or laws = [\"NAME\", ...], not both"),
    ("laws = ['smc', 'pid']", "laws = 'pid': unknown"),
    ("laws = []", "laws = []: expected a non-empty list of distinct laws"),
    ("laws = ['smc', 'smc']", "expected a non-empty list of distinct laws"),
    (f"laws = ['srasmc', 'smc']\n{K_ONLY}\n[optimizer]\ntrials = {{ srasmc = 8 }}", "optimizer.trials: no budget for smc"),
    (f"laws = ['srasmc', 'smc']\n{K_ONLY}\n[optimizer]\ntrials = {{ srasmc = 8, smc = 8, pid = 2 }}",
     "optimizer.trials.pid: not a law of this spec"),
    (f"laws = ['srasmc', 'smc']\n{K_ONLY}\n[optimizer]\ntrials = {{ srasmc = 8, smc = 0 }}",
     "optimizer.trials.smc = 0: expected an integer >= 1"),
    ("laws = ['srasmc', 'smc']\n[[parameter]]\nparameter = 'sigma'\nrange = [0.01, 0.1]",
     "none of the tuned parameters acts on SMC"),
    ("[[parameter]]\nparameter = 'K_theta'\nrange = [1.0, 2.0]\n[verify]\nstudies = ['sobol']", "verify.studies = 'sobol': unknown"),
    ("", "parameter: a tuning needs at least one [[parameter]]"),
    (f"{K_ONLY}\n[objectives]\nchoose = 'best'", "objectives.choose = 'best': unknown; allowed: knee, accurate"),
    ("extends = 'nope.toml'", "extends = 'nope.toml': no such file"),
    ("extends = 'bad.toml'", "extends = 'bad.toml': "),
    ("extends = 3", "extends = 3: expected the path of a tuning spec"),
]


@pytest.mark.parametrize("text,needle", BAD)
def test_a_bad_spec_is_one_line_exit_2_and_writes_nothing(tmp_path: Path, fmu_dir: Path, capsys: pytest.CaptureFixture[str],
                                                          text: str, needle: str) -> None:
    spec = tmp_path / "bad.toml"
    spec.write_text(text + "\n")
    out = tmp_path / "out"
    code = tune_main([str(spec), "--out", str(out), "--fmu-dir", str(fmu_dir), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and needle in err, err
    assert err.startswith("heli2dof tune: ") and "Traceback" not in err
    assert not out.exists()


def test_bad_arguments_are_one_line_exit_2(tmp_path: Path, fmu_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = small_spec(tmp_path)
    full = tmp_path / "full"
    full.mkdir()
    (full / "x").write_text("")
    for args, needle in ((["--workers", "0"], "--workers 0: must be >= 1"),
                         (["--resume"], "holds no tuning"),
                         (["--scheduler", "localhost:1"], "expected an address like tcp://HOST:PORT"),
                         (["--trials", "0"], "--trials 0: budget '0' is not a whole number of trials; allowed: 1 to 100000"),
                         (["--trials", "smc=4"], "--trials smc=4: 'smc' is not a law this spec tunes"),
                         (["--trials", "srasmc=many"], "--trials srasmc=many: the budget of srasmc 'many' is not a whole number")):
        code = tune_main([str(spec), "--out", str(tmp_path / "o"), "--fmu-dir", str(fmu_dir), *args])
        err = capsys.readouterr().err.strip()
        assert code == 2 and len(err.splitlines()) == 1 and needle in err, err
        assert not (tmp_path / "o").exists()
    assert tune_main([str(spec), "--out", str(full), "--fmu-dir", str(fmu_dir)]) == 2
    assert "is not an empty folder" in capsys.readouterr().err
    assert tune_main(["no_such_tuning", "--fmu-dir", str(fmu_dir)]) == 2
    assert "not a shipped tuning; shipped: laboratory_rig" in capsys.readouterr().err


def test_the_chosen_design_is_the_smoothest_meeting_the_bound_else_the_knee_or_the_most_accurate(
        tmp_path: Path, fmu_dir: Path) -> None:
    import dataclasses

    from heli2dof.spec.config import DEFAULT_SCENARIOS
    from heli2dof.tune.results import Row, choose
    from heli2dof.tune.spec import load_spec
    from heli2dof.spec.validate import Catalogue

    cat = Catalogue.load(fmu_dir / "Heli2DofPlant.fmu", fmu_dir / "Heli2DofController.fmu")
    spec = load_spec(small_spec(tmp_path), cat, DEFAULT_SCENARIOS)[0]
    row = lambda n, e, tv, ok=True: Row("srasmc", n, {}, e, tv, ok, 0, 0.0, 1.0)  # noqa: E731
    # A front of four (the infeasible trial 9 would be the most accurate and the smoothest).
    rs = [row(0, 30.0, 100.0), row(1, 10.0, 300.0), row(2, 5.0, 2000.0), row(3, 2.0, 9000.0), row(4, 40.0, 5000.0),
          row(9, 0.1, 1.0, ok=False)]
    assert spec.choose == "knee" and spec.bound == 0.4
    assert choose(spec, rs)[0].number == 1 and "knee" in choose(spec, rs)[1]
    assert choose(dataclasses.replace(spec, choose="accurate"), rs)[0].number == 3
    # With the bound met by two designs, the smoother of them, whatever choose's default says of knees.
    met = dataclasses.replace(spec, bound=6.0)
    assert choose(met, rs)[0].number == 2 and "meets the 6 % bound" in choose(met, rs)[1]
    assert choose(dataclasses.replace(met, choose="accurate"), rs)[0].number == 3
    assert choose(spec, [row(9, 0.1, 1.0, ok=False)]) == (None, "no feasible trial")


def trials_of(out: Path) -> list[dict]:
    import pyarrow.parquet as pq

    return pq.read_table(out / "trials.parquet").to_pylist()


def told(out: Path) -> int:
    """Trials told so far, read from the journal the way a second process would."""
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    optuna.logging.set_verbosity(optuna.logging.ERROR)
    try:
        study = optuna.load_study(study_name="heli2dof-tune-srasmc", storage=JournalStorage(JournalFileBackend(str(out / "optuna.log"))))
    except Exception:
        return 0
    return sum(t.state.name == "COMPLETE" for t in study.get_trials(deepcopy=False))


def test_the_same_seed_gives_the_same_trials_and_an_interrupted_tuning_resumes_to_them(tmp_path: Path) -> None:
    spec = small_spec(tmp_path, trials=96)
    a = tmp_path / "a"
    r = run_tune(str(spec), "--out", str(a))
    assert r.returncode == 0, r.stderr
    ta = trials_of(a)
    assert len(ta) == 96 and all(t["state"] == "COMPLETE" for t in ta)
    # Interrupted once some batches are told, then resumed.
    b = tmp_path / "b"
    p = subprocess.Popen([sys.executable, "-m", "heli2dof.tune", str(spec), "--out", str(b), "--no-progress"],
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while told(b) < 24 and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert p.poll() is None, "finished before it could be interrupted"
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.kill(p.pid, signal.SIGKILL)
            p.wait(timeout=30)
    assert p.returncode == 130, err
    assert "interrupted;" in err and "--resume" in err and "Traceback" not in err
    n = told(b)
    assert 24 <= n < 96
    assert not (b / "trials.parquet").exists() and not (b / "tuned.toml").exists()
    r = run_tune(str(spec), "--out", str(b), "--resume")
    assert r.returncode == 0, r.stderr
    assert f"resuming SRASMC: {n} trials told" in r.stderr, r.stderr
    tb = trials_of(b)
    keys = ["trial", "K", "c_theta", "projection", "tracking_max_error_pct", "smoothness_total_variation_V", "feasible"]
    assert [[t[k] for k in keys] for t in tb] == [[t[k] for k in keys] for t in ta]
    design = lambda d: tomllib.loads((d / "tuned.toml").read_text())  # noqa: E731
    assert design(a) == design(b)
    # A different seed is a different search (so the equality above is not a constant).
    c = tmp_path / "c"
    r = run_tune(str(small_spec(tmp_path, seed=8, trials=96, name="other.toml")), "--out", str(c))
    assert r.returncode == 0, r.stderr
    assert [t["K"] for t in trials_of(c)] != [t["K"] for t in ta]
    # Resuming a finished tuning runs nothing and writes the same results.
    r = run_tune(str(spec), "--out", str(a), "--resume")
    assert r.returncode == 0 and "0 trials run" in r.stderr, r.stderr
    assert [[t[k] for k in keys] for t in trials_of(a)] == [[t[k] for k in keys] for t in ta]


@pytest.fixture(scope="module")
def tuned(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> Path:
    """A verified tuning of both laws (SMC tunes K and c_theta; projection is SRASMC's alone)."""
    tmp = tmp_path_factory.mktemp("tuned")
    out = tmp / "out"
    spec = small_spec(tmp, trials="{ srasmc = 16, smc = 8 }", verify=True, law='laws = ["srasmc", "smc"]')
    # Smoothness as the voltages' RMS above 10 Hz (the report's measure) rather than the total variation.
    spec.write_text(spec.read_text() + '\n[objectives]\nsmoothness = "hf_rms"\n')
    r = run_tune(str(spec), "--out", str(out), "--fmu-dir", str(fmu_dir))
    assert r.returncode == 0, r.stderr
    return out


def test_the_results_say_what_was_chosen_and_why(tuned: Path) -> None:
    md = (tuned / "tune.md").read_text()
    assert "## Headline" in md and "**Chosen design**" in md and "### Verification" in md
    assert "| SRASMC | " in md and "| SMC | " in md and "## SRASMC" in md and "## SMC" in md
    rows = trials_of(tuned)
    assert len(rows) == 24 and [r["law"] for r in rows] == ["srasmc"] * 16 + ["smc"] * 8
    assert all(r["smoothness_hf_rms_V"] > 0 for r in rows if r["feasible"]) and "worst hf rms" in md
    # SMC has no adaptation: the projection dimension is SRASMC's alone.
    assert all(r["projection"] is None for r in rows if r["law"] == "smc")
    assert all(r["projection"] is not None and r["K"] is not None for r in rows if r["law"] == "srasmc")
    data = tomllib.loads((tuned / "tuned.toml").read_text())
    for law, var_name, gains, frag_name in (("srasmc", "laboratory_rig_tuned", "tuned_gains", "study_fragment.toml"),
                                            ("smc", "laboratory_rig_tuned_smc", "tuned_gains_smc", "study_fragment_smc.toml")):
        var = data["variant"][var_name]
        assert var["laws"] == [law]
        # The rig preset's plant and controller settings, with the chosen values on top.
        assert var["plant"]["tau_p"] == 0.02 and var["controller"]["sample_period"] == 0.002
        chosen = [t for t in rows if t["law"] == law and t["K"] == var["controller"]["K_theta"]]
        assert len(chosen) == 1 and chosen[0]["feasible"] and var["controller"]["K_psi"] == var["controller"]["K_theta"]
        assert data["variant"][gains]["controller"]["c_theta"] == var["controller"]["c_theta"]
        assert ("projection" in var["controller"]) == (law == "srasmc")
        frag = tomllib.loads((tuned / frag_name).read_text())
        assert frag["variant"] == var_name and frag["laws"] == [law] and Path(frag["scenario_file"]).is_file()
    assert (tuned / "pareto.png").stat().st_size > 10_000
    ver = json.loads((tuned / "verify" / "scenarios" / "metrics.json").read_text())
    got = {(m["scenario"], m["law"], m["variant"]) for m in ver["runs"]}
    assert got >= {(s, "srasmc", v) for s in ("S1", "S3") for v in ("", "laboratory_rig", "laboratory_rig_tuned", "tuned_gains")}
    assert got >= {(s, "smc", v) for s in ("S1", "S3") for v in ("", "laboratory_rig", "laboratory_rig_tuned_smc", "tuned_gains_smc")}
    assert {f.name for f in (tuned / "verify").glob("fig_tuned*.png")} == {
        f"fig_tuned{x}_{s}.png" for x in ("", "_smc") for s in ("S1", "S3")}


def test_the_headline_gives_each_law_and_scenario_against_the_paper_gains(tuned: Path) -> None:
    """Per law and scenario, the chosen design beside the paper's gains on the base runs' plant, as
    the verification's scenario job measured them, and a sentence naming every case where the
    chosen design is the worse one."""
    md = (tuned / "tune.md").read_text()
    head = md.split("## Headline", 1)[1].split("\n## ", 1)[0]
    ver = json.loads((tuned / "verify" / "scenarios" / "metrics.json").read_text())
    by = {(m["scenario"], m["law"], m["variant"]): m for m in ver["runs"]}
    worst = lambda m: max(m["theta"]["max_error_after_move_pct"], m["psi"]["max_error_after_move_pct"])  # noqa: E731
    worse = []
    for law, tuned_variant in (("srasmc", "laboratory_rig_tuned"), ("smc", "laboratory_rig_tuned_smc")):
        for sc in ("S1", "S3"):
            a, b = worst(by[(sc, law, "laboratory_rig")]), worst(by[(sc, law, tuned_variant)])
            assert f"| {law.upper()} | {sc} | {a:.3g} % | {b:.3g} % | {b / a:.3g} |" in head, (law, sc, a, b)
            if b > a:
                worse.append(f"{law.upper()} in {sc} ({b:.3g} % against the paper's gains' {a:.3g} %)")
    for w in worse:
        assert w in head, (w, head)
    assert ("**Where the trade goes the other way:**" in head) == bool(worse) or "study" in head


def test_the_headline_says_where_the_chosen_design_is_worse() -> None:
    from types import SimpleNamespace

    from heli2dof.tune.report import _per_scenario

    def m(sc: str, law: str, variant: str, e: float, bounded: bool = True) -> dict:
        return {"scenario": sc, "law": law, "variant": variant, "bounded": bounded,
                "theta": {"max_error_after_move_pct": e}, "psi": {"max_error_after_move_pct": e / 2}}

    spec = SimpleNamespace(law="smc", variant="laboratory_rig", tuned_variant="laboratory_rig_tuned_smc",
                           scenarios=("S1", "S4"))
    runs = [m("S1", "smc", "laboratory_rig", 1.34), m("S1", "smc", "laboratory_rig_tuned_smc", 3.77),
            m("S4", "smc", "laboratory_rig", 9.62), m("S4", "smc", "laboratory_rig_tuned_smc", 5.0)]
    verify = {"scenarios": {"runs": runs}, "laws": {"smc": {"studies": {"robustness_map": {"paper": [1370, 1681], "tuned": [11, 1681]}}}}}
    text = "\n".join(_per_scenario((spec,), verify))  # type: ignore[arg-type]
    assert "| SMC | S1 | 1.34 % | 3.77 % | 2.81 |" in text and "| SMC | S4 | 9.62 % | 5 % | 0.52 |" in text
    assert ("**Where the trade goes the other way:** the chosen design is worse than the paper's gains for SMC in S1 "
            "(3.77 % against the paper's gains' 1.34 %); SMC in the `robustness_map` study on the paper's plant (the bound "
            "met on 11 of 1681 plants, against the paper's gains' 1370 of 1681).") in text
    runs[1] = m("S1", "smc", "laboratory_rig_tuned_smc", 1.0)
    verify["laws"]["smc"]["studies"]["robustness_map"]["tuned"] = [1400, 1681]
    text = "\n".join(_per_scenario((spec,), verify))  # type: ignore[arg-type]
    assert "other way" not in text and "at least as accurate as the paper's gains in every scenario" in text
    runs[1] = m("S1", "smc", "laboratory_rig_tuned_smc", 1.0, bounded=False)
    assert "SMC in S1 (diverged against" in "\n".join(_per_scenario((spec,), verify))  # type: ignore[arg-type]
    assert "not measured" in "\n".join(_per_scenario((spec,), {}))  # type: ignore[arg-type]


def test_what_bounds_the_error_is_measured_on_the_most_accurate_design(tuned: Path) -> None:
    """No design of the small search meets 0.4 % on the rig, so the sweep ran; at f = 1 on the
    rig it reruns the most accurate trial's own runs, so it must give that trial's error exactly."""
    from heli2dof.tune.bounds import CONDITIONS, FACTORS

    md = (tuned / "tune.md").read_text()
    assert "## What bounds it" in md and "![What bounds the error](bandwidth.png)" in md
    assert (tuned / "bandwidth.png").stat().st_size > 10_000
    data = json.loads((tuned / "bounds.json").read_text())
    rows = trials_of(tuned)
    assert set(data) == {"srasmc", "smc"}
    for law, sweep in data.items():
        feasible = [r for r in rows if r["law"] == law and r["feasible"]]
        best = min(feasible, key=lambda r: (r["tracking_max_error_pct"], r["trial"]))
        assert sweep["design"]["K"] == best["K"] and sweep["design"]["c_theta"] == best["c_theta"]
        pts = sweep["points"]
        assert {(p["condition"], p["factor"]) for p in pts} == {(c[0], f) for c in CONDITIONS for f in FACTORS}
        at1 = next(p for p in pts if p["condition"] == "rig" and p["factor"] == 1.0)
        assert at1["worst_error_pct"] == best["tracking_max_error_pct"]
        # The conditions are different runs: taking the rig effects out changes the error.
        paper = next(p for p in pts if p["condition"] == "paper_plant" and p["factor"] == 1.0)
        assert paper["worst_error_pct"] is not None and paper["worst_error_pct"] < at1["worst_error_pct"]
        assert f"**{law.upper()}**" in md


def test_resuming_a_finished_tuning_writes_its_verification_again(tuned: Path, tmp_path: Path) -> None:
    import shutil

    again = tmp_path / "again"
    shutil.copytree(tuned, again)
    before = trials_of(again)
    (again / "verify" / "stale.txt").write_text("")
    spec = next(tuned.parent.glob("*.toml"))
    r = run_tune(str(spec), "--out", str(again), "--resume")
    assert r.returncode == 0 and "0 trials run" in r.stderr, r.stderr
    assert trials_of(again) == before
    assert not (again / "verify" / "stale.txt").exists() and (again / "verify" / "scenarios" / "metrics.json").is_file()


@pytest.mark.parametrize("law,variant", [("srasmc", "laboratory_rig_tuned"), ("smc", "laboratory_rig_tuned_smc")])
def test_the_tuned_variant_runs_in_every_route(tuned: Path, fmu_dir: Path, law: str, variant: str) -> None:
    from heli2dof.masters import sspmaster
    from heli2dof.spec.config import load, runs
    from heli2dof.masters.cosim import simulate, simulate_native
    from heli2dof.spec.config import DEFAULT_SCENARIOS

    import heli2dof_native

    data = load([DEFAULT_SCENARIOS, tuned / "tuned.toml"])
    spec = [r for r in runs(data, ["S3"], [law], True, [variant]) if r.variant][0]
    fm = simulate(spec, fmu_dir, 2).columns
    engine = heli2dof_native.Engine(str(fmu_dir / "Heli2DofPlant.fmu"), str(fmu_dir / "Heli2DofController.fmu"))
    nat = simulate_native(spec, engine).columns
    for k in ("theta", "psi", "Vp", "Vy") + (("W_hat_1_1", "g_hat_2_2") if law == "srasmc" else ()):
        assert np.array_equal(fm[k], nat[k]), k
    fm3 = simulate(spec, fmu_dir, 3).columns
    assert np.array_equal(fm3["theta"], fm["theta"])
    # The verification job's SSP carries the tuned variant as parameter sets.
    ssp = tuned / "verify" / "scenarios" / "HeliClosedLoop.ssp"
    ours = sspmaster.run(ssp, f"S3_{variant}", spec.stop_time, spec.step, "ordered")
    assert np.array_equal(ours["plant.theta"], fm["theta"])
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssv

    r = simulate_ssp(str(ssp), stop_time=spec.stop_time, step_size=spec.step,
                     parameter_set=read_ssv(str(ssp), resource=f"resources/S3_{variant}.ssv"))
    jac = sspmaster.run(ssp, f"S3_{variant}", spec.stop_time, spec.step, "jacobi")
    assert np.array_equal(r["plant.theta"], jac["plant.theta"])


def test_the_bandwidth_figure_tells_every_condition_apart(tuned: Path, fmu_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """bandwidth.png, drawn again from bounds.json: a colour and a marker per condition, none
    shared; a curve equal to an earlier one named "same as" it in the legend (drawn one over
    the other, it would hide it); diverged points in the labelled band, not on the error axis;
    every text inside the canvas; no warning."""
    import math
    import warnings

    import matplotlib.pyplot as plt
    from heli2dof.spec.config import DEFAULT_SCENARIOS
    from heli2dof.tune import bounds
    from heli2dof.tune.spec import load_spec
    from heli2dof.spec.validate import Catalogue
    from test_study_figures import texts_outside

    specs = load_spec(tuned.parent / "small.toml", Catalogue.load(fmu_dir / "Heli2DofPlant.fmu",
                                                                  fmu_dir / "Heli2DofController.fmu"), DEFAULT_SCENARIOS)
    data = json.loads((tuned / "bounds.json").read_text())
    sweeps = {law: (d["design"], [bounds.Point(p["condition"], p["factor"],
                                               math.inf if p["worst_error_pct"] is None else p["worst_error_pct"],
                                               p["diverged"]) for p in d["points"]]) for law, d in data.items()}
    assert len(set(bounds.STYLES.values())) == len(bounds.STYLES)
    assert len({c for c, _, _ in bounds.STYLES.values()}) == len(bounds.STYLES), "two conditions share a colour"
    kept: list[object] = []
    monkeypatch.setattr(plt, "close", lambda fig=None: kept.append(fig))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        bounds.figure(specs, sweeps, tuned.parent / "bandwidth-again.png")
    assert [str(w.message) for w in caught] == []
    fig = next(f for f in kept if f is not None)
    what = {n: w for n, w, *_ in bounds.CONDITIONS}
    panels = [a for a in fig.axes if a.get_legend() is not None]  # type: ignore[attr-defined]
    assert len(panels) == 2
    for ax, law in zip(panels, ("srasmc", "smc")):
        same = bounds.same_curves(sweeps[law][1])
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        for name in {p.condition for p in sweeps[law][1]}:
            want = what[name] + (f" (same as: {what[same[name]]})" if name in same else "")
            assert want in labels, (law, want, labels)
        assert ax.get_yscale() == "log"
        for line in ax.get_lines():
            ys = np.asarray(line.get_ydata(), dtype=float)
            assert np.all(np.isfinite(ys)), "a diverged point drawn on the error axis"
    assert texts_outside(fig) == []
    for f in kept:
        if f is not None:
            monkeypatch.undo()
            plt.close(f)  # type: ignore[arg-type]


def test_same_curves_names_the_first_identical_condition() -> None:
    from heli2dof.tune.bounds import Point, same_curves

    pts = [Point(c, f, e, 0) for c, es in (("rig", (1.0, 2.0)), ("no_lag", (0.5, 0.7)), ("no_sensors", (0.5, 0.7)),
                                           ("no_dead_band", (0.5, 0.7)), ("no_stops", (0.5, math.inf)))
           for f, e in zip((0.5, 1.0), es)]
    assert same_curves(pts) == {"no_sensors": "no_lag", "no_dead_band": "no_lag"}


def test_the_shipped_tuning_can_drive_the_estimates_to_the_projections_boundary(fmu_dir: Path) -> None:
    """The shipped tuning's `projection` dimension acts: the candidate with the paper's values and
    the projection on keeps the estimates on the FMU's default ball (W_hat within 20 of the
    nominal W) in the rig's S1, where the same candidate with it off takes them thousands away.
    Fails if the projection stops acting, or if the spec stops tuning it."""
    from dataclasses import replace

    from fmpy import read_model_description

    from heli2dof.masters.cosim import simulate
    from heli2dof.spec.config import DEFAULT_SCENARIOS, RunSpec
    from heli2dof.spec.validate import Catalogue
    from heli2dof.tune.spec import load_spec
    from heli2dof.tune.trials import candidate_runs, plant_samples

    cat = Catalogue.load(fmu_dir / "Heli2DofPlant.fmu", fmu_dir / "Heli2DofController.fmu")
    shipped = Path(__file__).resolve().parents[2] / "python" / "heli2dof" / "tunings" / "laboratory_rig.toml"
    spec = next(s for s in load_spec(shipped, cat, DEFAULT_SCENARIOS) if s.law == "srasmc")
    params = {p.name: p for p in spec.params}
    assert params["projection"].kind == "bool"
    md = read_model_description(str(fmu_dir / "Heli2DofController.fmu"), validate=False)
    radius = float(next(v.start for v in md.modelVariables if v.name == "W_hat_radius"))
    values = {p.name: p.paper for p in spec.params}
    values["projection"] = True
    run = candidate_runs(spec, values, plant_samples(spec)[:1])[0]
    assert "W_hat_radius" not in run["controller"]  # the FMU's own ball
    base = RunSpec(scenario="S1", variant="laboratory_rig", law="srasmc", title="S1", step=run["step"],
                   stop_time=run["stop_time"], plant=run["plant"], plant_scale=run["plant_scale"], controller=run["controller"])

    def w_travel(spec_: RunSpec) -> float:
        cols = simulate(spec_, fmu_dir, 2).columns
        w = np.column_stack([cols[n] for n in cols if n.startswith("W_hat")])
        return float(np.linalg.norm(w - w[0], axis=1).max())

    on = w_travel(base)
    assert 0.99 * radius <= on <= radius * (1 + 1e-12), on
    off = w_travel(replace(base, controller={**base.controller, "projection": False}))
    assert off > 100 * radius, off


def test_the_tuned_smc_variant_names_its_runs_with_one_law_suffix(tuned: Path) -> None:
    """`laboratory_rig_tuned_smc` names its law already: its CSVs are S1_laboratory_rig_tuned_smc.csv,
    not ..._smc_smc.csv."""
    scen = tuned / "verify" / "scenarios"
    names = sorted(p.name for p in scen.glob("S*_laboratory_rig_tuned*.csv"))
    assert "S1_laboratory_rig_tuned_smc.csv" in names and "S1_laboratory_rig_tuned_srasmc.csv" in names, names
    assert not [n for n in names if "_smc_smc" in n or "_srasmc_srasmc" in n], names


def test_two_variants_that_would_name_one_run_alike_are_refused() -> None:
    from heli2dof.spec.config import runs
    from heli2dof.spec.validate import UsageError

    data = {"scenario": {"S1": {}}, "variant": {"x": {"title": "x", "laws": ["smc"]}, "x_smc": {"title": "x smc", "laws": ["smc"]}}}
    with pytest.raises(UsageError, match="both name their run S1_x_smc"):
        runs(data, None, None, True)


def test_a_spec_that_extends_another_is_that_spec_with_its_own_values_on_top(fmu_dir: Path) -> None:
    """The README's quick tuning is the shipped one with a smaller budget and verification: the
    same search space, runs and seed."""
    from heli2dof.spec.config import DEFAULT_SCENARIOS
    from heli2dof.spec.validate import Catalogue
    from heli2dof.tune.spec import load_spec

    cat = Catalogue.load(fmu_dir / "Heli2DofPlant.fmu", fmu_dir / "Heli2DofController.fmu")
    folder = Path(__file__).resolve().parents[2] / "python" / "heli2dof" / "tunings"
    full = load_spec(folder / "laboratory_rig.toml", cat, DEFAULT_SCENARIOS)
    quick = load_spec(folder / "laboratory_rig_quick.toml", cat, DEFAULT_SCENARIOS)
    assert [s.law for s in quick] == [s.law for s in full] == ["srasmc", "smc"]
    for a, b in zip(full, quick):
        assert (a.params, a.base, a.seed, a.batch) == (b.params, b.base, b.seed, b.batch)
        assert b.trials * 10 == a.trials
        assert b.monte_carlo_samples == 200 and a.monte_carlo_samples == 2000


def test_a_failed_verification_command_is_its_last_line() -> None:
    """What the tuning prints, in one line, when a command of its verification fails (the CLI
    adds where the trials are and how to resume)."""
    from heli2dof.tune.verify import VerificationFailed, _run

    with pytest.raises(VerificationFailed, match=r"^the step failed \(exit 3\): the reason$"):
        _run([sys.executable, "-c", "import sys; print('noise', file=sys.stderr); print('the reason', file=sys.stderr); "
              "sys.exit(3)"], "the step")
    _run([sys.executable, "-c", "pass"], "nothing")
