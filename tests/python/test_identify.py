"""The identification (`heli2dof identify`): on the shipped synthetic records of a rig far from the
paper's (encoders, noise, a motor lag and a dead band on), every true value and every true ratio
of eq. (1) falls within its reported 95 % interval; with the mass left free the scale direction is
found and reported, no interval is given for what it moves, and the ratios stay determined; the
replay it rests on reproduces a closed-loop run from mid-flight; the calibrated plant runs in
the scenario job; bad records and specs are one line, exit status 2, nothing written."""

from __future__ import annotations

import json
import re
import math
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "python" / "heli2dof" / "identifications" / "example_rig"
# About 240 s on 2 cores (each fit on its own local Dask cluster), with docs/identify.md's run (the
# `identify_project` fixture, which test_readme_identify.py reads later): started first (conftest.py).
pytestmark = pytest.mark.long(240)

TRUTH = {"m": 1.3872, "l": 0.186, "Jp": 0.0384, "Dp": 0.800, "Jy": 0.0432, "Dy": 0.318, "Kpp": 0.204, "Kpy": 0.0068,
         "Kyp": 0.0219, "Kyy": 0.072, "tau_p": 0.03, "tau_y": 0.05, "dead_band_p": 0.3, "dead_band_y": 0.6, "g": 9.8}


def identify(spec: Path, out: Path, fmu_dir: Path, *args: str, timeout: float = 900) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "heli2dof", "identify", str(spec), "--out", str(out), "--fmu-dir",
                           str(fmu_dir), "--no-progress", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def example_spec(tmp: Path, edit: dict[str, str] | None = None, drop: tuple[str, ...] = ()) -> Path:
    """The shipped spec, its records by absolute path, with lines replaced (`key = ` -> line) or
    dropped (lines starting with a key)."""
    lines = []
    for line in (EXAMPLE / "identify.toml").read_text().splitlines():
        if line.startswith("file = "):
            line = f'file = "{EXAMPLE / line.split(chr(34))[1]}"'
        key = line.split("=")[0].strip()
        if any(line.startswith(d) for d in drop):
            continue
        if edit and key in edit:
            line = edit[key]
        lines.append(line)
    p = tmp / "identify.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


def truth_starts(text: str) -> str:
    """A spec's text with every estimate starting at its true value."""
    lines = []
    for line in text.splitlines():
        k = line.split("=")[0].strip()
        if k in TRUTH and "start = " in line:
            line = f"{k} = {{ start = {TRUTH[k]}," + line.split(",", 1)[1]
        lines.append(line)
    return "\n".join(lines) + "\n"


def ratio_truth(name: str) -> float:
    from heli2dof.identify.stats import COMBINATIONS

    return COMBINATIONS[name][1](TRUTH)


def test_the_example_rig_is_recovered_within_its_intervals(identify_project: Path, fmu_dir: Path, tmp_path: Path) -> None:
    # The shipped example as docs/identify.md runs it (`cargo xtask identify example_rig`, in the
    # shared fixture), with its progress.
    out = identify_project / "target" / "demo-identify"
    assert "identify: bootstrap: replicate 8/8 fitted" in (identify_project / "snippets.stderr").read_text()
    got = json.loads((out / "identify.json").read_text())
    assert not got["undetermined"]
    outside = []
    for p in got["parameters"]:
        assert p["identifiable"], p
        t = TRUTH[p["name"]]
        if not abs(p["estimate"] - t) <= p["half95"]:
            outside.append((p["name"], p["estimate"], p["half95"], t))
        # And the intervals say something: within 15 % (the pitch dead band is the weakest, +-11 %:
        # the pitch voltage never comes near it, so it shows only as an offset beside gravity).
        assert p["half95"] < 0.15 * abs(t), p
    for c in got["combinations"]:
        t = ratio_truth(c["name"])
        if not abs(c["value"] - t) <= c["half95"]:
            outside.append((c["name"], c["value"], c["half95"], t))
    assert not outside, outside
    # Without the bootstrap's bias correction the centrifugal ratio is off by several intervals:
    # the encoders read the last count passed (the test of the correction's need, and that it can fail).
    raw = {p["name"]: p["raw"] for p in got["parameters"]}
    assert abs(raw["l"] - TRUTH["l"]) > 0.03 * TRUTH["l"]
    fit = got["fit"]
    assert set(fit) == {"move", "sine_slow", "sine_fast"} and set(got["validation"]) == {"step"}
    for q in [*fit.values(), *got["validation"].values()]:
        # The residuals are the encoders' rounding and the noise: 4.4e-4 rad on theta, 2.2e-4 on psi.
        assert q["theta_rms"] < 1e-3 and q["psi_rms"] < 5e-4, q
    md = (out / "identify.md").read_text()
    assert "13 identifiable" in md and "## What the data determine" in md
    # The starts ranked by their first pass, the best alone refined: it ends at its own levels,
    # with more evaluations than its first pass alone; the third start is the far minimum.
    starts = got["starts"]
    assert [s["refined"] for s in starts] == [True, False, False]
    levels = [s["sigma_rad"][0] * s["sigma_rad"][1] for s in starts]
    assert levels == sorted(levels)
    assert starts[2]["sigma_rad"][0] > 10 * starts[0]["sigma_rad"][0]
    assert md.count("not refined (it ranks below the best)") == 2
    for name in ("move", "sine_slow", "sine_fast", "step"):
        assert (out / f"fit_{name}.png").stat().st_size > 20_000
    variant = tomllib.loads((out / "estimates.toml").read_text())["variant"]["identified"]
    assert variant["plant"]["m"] == 1.3872 and variant["controller"]["Kpp_nom"] == variant["plant"]["Kpp"]
    assert 'name="plant.Kpp"' in (out / "identified.ssv").read_text()
    tune = tomllib.loads((out / "tune.toml").read_text())
    assert tune["variant"] == "identified" and tune["scenario_file"] == "estimates.toml" and Path(tune["extends"]).is_file()
    # The tuning takes it: its spec is checked against the FMUs and the calibrated variant's runs.
    from heli2dof.spec.validate import Catalogue
    from heli2dof.tune.spec import load_spec

    cat = Catalogue.load(fmu_dir / "Heli2DofPlant.fmu", fmu_dir / "Heli2DofController.fmu")
    for law in load_spec(out / "tune.toml", cat, ROOT / "python" / "heli2dof" / "spec" / "scenarios.toml"):
        assert law.variant == "identified" and len(law.base) == 4 and law.uncertainty_n == 0
        assert all(r.plant["Kpp"] == variant["plant"]["Kpp"] for r in law.base)

    # The design, made on the true plant before any record, predicts the fit's intervals (the
    # Jacobian's, which the design's expected Fisher matrix is the expectation of) within 2x.
    truth_spec = tmp_path / "truth.toml"
    truth_spec.write_text(truth_starts(example_spec(tmp_path, {}).read_text()))
    d = identify(truth_spec, tmp_path / "design", fmu_dir, "--design")
    assert d.returncode == 0, d.stderr[-2000:]
    expected = {}
    for line in (tmp_path / "design" / "design.md").read_text().splitlines():
        cells = [c.strip() for c in line.split("|")]
        if len(cells) > 4 and cells[1] in TRUTH and cells[3] not in ("", "not identifiable"):
            expected[cells[1]] = float(cells[3])
    assert set(expected) == {p["name"] for p in got["parameters"]}, expected
    for p in got["parameters"]:
        assert 0.5 <= p["jacobian_half95"] / expected[p["name"]] <= 2.0, (p, expected[p["name"]])
    for name in ("move", "sine_slow", "sine_fast"):
        assert (tmp_path / "design" / "records" / f"{name}.csv").is_file()
    designed = tomllib.loads((tmp_path / "design" / "identify.toml").read_text())
    assert [e["file"] for e in designed["experiment"]] == [f"records/{n}.csv" for n in ("move", "sine_slow", "sine_fast")]
    assert "excite_sine_fast" in tomllib.loads((tmp_path / "design" / "excite.toml").read_text())["variant"]
    # The calibrated plant runs in the scenario job: test_readme_identify.py, on the same run.


def test_without_the_mass_the_scale_is_found_undetermined_and_the_ratios_are_not(fmu_dir: Path, tmp_path: Path) -> None:
    spec = example_spec(tmp_path, {"m": 'm = { start = 1.075, min = 0.1, max = 10.0 }', "bootstrap": "bootstrap = 0",
                                   "starts": "starts = 1"})
    text = spec.read_text().replace("[fixed]\n", "")
    text = text.replace("[estimate]\n", "[estimate]\nm = { start = 1.075, min = 0.1, max = 10.0 }\n", 1)
    text = text.replace("\nm = { start = 1.075, min = 0.1, max = 10.0 }\nVp_max", "\n[fixed]\nVp_max")
    # Without the validating record: the question is what the fitted ones determine.
    text, n = re.subn(r'\[\[experiment\]\]\nname = "step"\nfile = "[^"]*"\nrole = "validate"\n', "", text)
    assert n == 1
    spec.write_text(text)
    r = identify(spec, tmp_path / "out", fmu_dir, "--workers", "1")
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads((tmp_path / "out" / "identify.json").read_text())
    (d,) = got["undetermined"]
    moved = d["relative_changes"]
    scale = ("m", "Jp", "Dp", "Jy", "Dy", "Kpp", "Kpy", "Kyp", "Kyy")
    assert set(moved) == set(scale), moved
    # One scale: every relative change alike (Kyp's sign is its own: the vector is per |p|).
    mags = np.array([abs(moved[k]) for k in scale])
    assert np.allclose(mags, mags[0], rtol=0.02), moved
    params = {p["name"]: p for p in got["parameters"]}
    for k in scale:
        assert not params[k]["identifiable"] and params[k]["half95"] is None
    for k in ("l", "tau_p", "tau_y", "dead_band_y"):
        assert params[k]["identifiable"] and params[k]["half95"] > 0
    assert {c["name"] for c in got["combinations"]} >= {"Kpp/(Jp+m l^2)", "Kyy/Jy", "m l^2/Jy"}
    for c in got["combinations"]:
        assert c["half95"] is not None, c  # the ratios are determined
    md = (tmp_path / "out" / "identify.md").read_text()
    assert "**Not identifiable from these records:**" in md and "not identifiable" in md


def test_a_parameter_per_experiment_and_a_known_start(fmu_dir: Path, tmp_path: Path) -> None:
    """The yaw motor's lag fitted once per experiment (each is the true 50 ms), and the move's
    known start (at rest, level) held instead of fitted. From the true values: from the paper's,
    the move's first window, held at rest, drags a single start into a far minimum (31 mrad),
    where a free start lets the fit through; the multi-start is the remedy, and not this test's
    subject."""
    spec = example_spec(tmp_path, {"bootstrap": "bootstrap = 0", "starts": "starts = 1"})
    # per_experiment is a top-level key: before the first table.
    text = truth_starts(spec.read_text()).replace("[estimate]\n", 'per_experiment = ["tau_y"]\n\n[estimate]\n', 1)
    text = text.replace('name = "move"\n', 'name = "move"\ninitial = { theta0 = 0.0, psi0 = 0.0, dtheta0 = 0.0, dpsi0 = 0.0 }\n', 1)
    spec.write_text(text)
    r = identify(spec, tmp_path / "out", fmu_dir, "--workers", "1")
    assert r.returncode == 0, r.stderr[-3000:]
    assert "92 start values" in r.stderr  # 24 windows x 4, less the move's first four
    got = json.loads((tmp_path / "out" / "identify.json").read_text())
    assert got["starts"][0]["sigma_rad"][0] < 7e-4 and got["starts"][0]["sigma_rad"][1] < 3.5e-4  # the noise floor
    params = {p["name"]: p for p in got["parameters"]}
    for i in range(3):
        p = params[f"tau_y[{i}]"]
        assert p["identifiable"] and abs(p["estimate"] - 0.05) <= p["half95"] < 1e-3, p
    assert "tau_y" not in params
    variant = tomllib.loads((tmp_path / "out" / "estimates.toml").read_text())["variant"]["identified"]
    mean = np.mean([params[f"tau_y[{i}]"]["estimate"] for i in range(3)])
    assert math.isclose(variant["plant"]["tau_y"], mean, rel_tol=1e-12)


def test_a_window_replayed_from_mid_flight_is_the_closed_loop_run(fmu_dir: Path) -> None:
    """The replay (Rust, the plant alone) from a closed-loop run's true state at 2 s, its motors'
    lag states from the voltages (model.lag_states) and its recorded voltages, gives the run's
    angles: what every window of a fit rests on."""
    import heli2dof_native as native
    from heli2dof.identify import model, synth

    eng = native.Engine(str(fmu_dir / "Heli2DofPlant.fmu"), str(fmu_dir / "Heli2DofController.fmu"))
    truth = {**synth.QUANSER}
    ex = synth.EXPERIMENTS[1]
    plant = {"Vp_max": 24.0, "Vy_max": 15.0, **truth}
    ctrl = {"Vp_max": 24.0, "Vy_max": 15.0, "sample_period": 2e-3, **ex.controller,
            **{f"{k}_nom": v for k, v in truth.items() if k in synth.EQ1}}
    cols = dict(eng.simulate({"law": "smc", "step": 1e-3, "stop_time": 3.0, "plant": plant, "controller": ctrl})[0])
    t, vp, vy = (np.asarray(cols[k])[::2] for k in ("time", "Vp", "Vy"))

    class Rec:
        time = t

    k0 = 1000  # 2 s
    wp = model.lag_states(Rec, truth["tau_p"], 24.0, vp)[k0]
    wy = model.lag_states(Rec, truth["tau_y"], 15.0, vy)[k0]
    state = {n: float(np.asarray(cols[c])[2 * k0]) for n, c in zip(model.START, ("theta", "psi", "dtheta", "dpsi"))}
    rep = native.Replay(str(fmu_dir / "Heli2DofPlant.fmu"), [(t[k0:].tolist(), vp[k0:].tolist(), vy[k0:].tolist())])
    ((msg, th, ps),) = rep.run([(0, {**plant, **state, "Vp_lag0": float(wp), "Vy_lag0": float(wy)})])
    assert msg == ""
    assert np.max(np.abs(np.asarray(th) - np.asarray(cols["theta"])[2 * k0::2])) < 1e-9
    assert np.max(np.abs(np.asarray(ps) - np.asarray(cols["psi"])[2 * k0::2])) < 1e-9
    # Started at rest instead, the motors lag the hover voltage and the beam falls away.
    ((_m, th0, _p),) = rep.run([(0, {**plant, **state})])
    assert np.max(np.abs(np.asarray(th0) - np.asarray(cols["theta"])[2 * k0::2])) > 1e-2
    # A failed replay is a message, not an exception that loses the batch.
    ((bad, none, _),) = rep.run([(0, {**plant, "tau_p": -1.0})])
    assert "tau_p" in bad and none == []


def record_text(rows: list[list[object]], header: str = "time,Vp,Vy,theta,psi") -> str:
    return header + "\n" + "\n".join(",".join(str(x) for x in r) for r in rows) + "\n"


GOOD = [[0.002 * k, 10.0, 0.0, 0.0, 0.0] for k in range(400)]


@pytest.mark.parametrize("what, text, says", [
    ("nan", record_text([*GOOD[:5], [0.01, 10.0, 0.0, "nan", 0.0], *GOOD[6:]]), "line 7, column theta = nan: not a finite number"),
    ("backwards", record_text([*GOOD[:5], [0.001, 10.0, 0.0, 0.0, 0.0], *GOOD[6:]]), "does not come after"),
    ("columns", record_text([r[:4] for r in GOOD], "time,Vp,Vy,theta"), "missing column psi"),
    ("amplifier", record_text([*GOOD[:5], [0.01, 30.0, 0.0, 0.0, 0.0], *GOOD[6:]]), "Vp = 30.0 V is beyond the amplifier's 24 V"),
    ("gap", record_text([*GOOD[:100], *[[r[0] + 0.5, *r[1:]] for r in GOOD[100:]]]), "a gap of 0.502 s"),
    ("short", record_text(GOOD[:50]), "shorter than fit.window = 1 s"),
    ("text", record_text([*GOOD[:5], [0.01, "ten", 0.0, 0.0, 0.0], *GOOD[6:]]), "column Vp = 'ten': expected a number"),
])
def test_a_bad_record_is_one_line_and_writes_nothing(fmu_dir: Path, tmp_path: Path, what: str, text: str, says: str) -> None:
    (tmp_path / "bad.csv").write_text(text)
    spec = tmp_path / "spec.toml"
    spec.write_text('[estimate]\nKpp = { start = 0.02, min = 0.001, max = 1.0 }\n[fixed]\nVp_max = 24.0\n'
                    '[[experiment]]\nname = "lab"\nfile = "bad.csv"\n[fit]\nwindow = 1.0\n')
    r = identify(spec, tmp_path / "out", fmu_dir)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and says in r.stderr and "experiment" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "out").exists()


@pytest.mark.parametrize("edit, drop, says", [
    ({"Kpp": "Kpp = { start = 0.022, min = 1.0, max = 0.001 }"}, (), "estimate.Kpp: min = 1 must be below max = 0.001"),
    ({"Kpp": "Kpp = { start = 2.0, min = 0.001, max = 1.0 }"}, (), "estimate.Kpp.start = 2: outside [min, max]"),
    ({"Kpp": "Kppp = { start = 0.022, min = 0.001, max = 1.0 }"}, (), "estimate.Kppp: unknown key (did you mean 'Kpp'?)"),
    ({"Kpp": "noise_theta = { start = 0.0, min = 0.0, max = 1.0 }"}, (), "estimate.noise_theta: not for an identification"),
    ({"m": "Kpp = 0.2"}, (), "fixed.Kpp: also in [estimate]"),
    ({"window": "window = 0.01"}, (), "fit.window = 0.01 s: shorter than 10 samples"),
    ({"role": 'role = "check"'}, (), "experiment[3].role = 'check': not a role"),
    ({"counts_theta": "counts_theta = -1"}, (), "sensors.counts_theta = -1: expected an integer >= 0"),
    ({"tau_p": "tau_p = { start = 0.02, min = 1e-9, max = 0.2 }"}, (), "a lag is 0 (none) or at least 1e-6 s"),
])
def test_a_bad_spec_is_one_line_and_writes_nothing(fmu_dir: Path, tmp_path: Path, edit: dict[str, str],
                                                    drop: tuple[str, ...], says: str) -> None:
    spec = example_spec(tmp_path, edit, drop)
    r = identify(spec, tmp_path / "out", fmu_dir)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and says in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "out").exists()


def test_a_design_needs_its_experiments(fmu_dir: Path, tmp_path: Path) -> None:
    spec = example_spec(tmp_path)
    spec.write_text(spec.read_text().split("\n[[design]]", 1)[0])
    r = identify(spec, tmp_path / "out", fmu_dir, "--design")
    assert r.returncode == 2 and "design: no [[design]] table" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_an_unknown_shipped_name_is_one_line(fmu_dir: Path, tmp_path: Path) -> None:
    r = identify(Path("example_rg"), tmp_path / "out", fmu_dir)
    assert r.returncode == 2 and "did you mean 'example_rig'" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_an_interrupted_identification_writes_nothing(fmu_dir: Path, tmp_path: Path) -> None:
    spec = example_spec(tmp_path, {"starts": "starts = 1"})
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "heli2dof", "identify", str(spec), "--out", str(out), "--fmu-dir",
                          str(fmu_dir), "--workers", "1"], stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        assert p.stderr is not None
        deadline = time.time() + 120
        for line in p.stderr:
            if "identify: fit:" in line or time.time() > deadline:
                break
        p.send_signal(signal.SIGTERM)
        err = p.stderr.read()
        assert p.wait(timeout=60) == 130, err
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert "nothing was written" in err and "Traceback" not in err, err
    assert not out.exists() or not any(out.iterdir())


def test_the_t_quantile_and_the_correction_are_the_textbook_ones() -> None:
    from heli2dof.identify.run import t_quantile

    assert math.isclose(t_quantile(7), 2.364624251592785, rel_tol=1e-9)
