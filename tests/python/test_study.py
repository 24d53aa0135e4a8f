"""Robustness studies (`heli2dof study`): specs, engines, the embedded cluster, a real cluster on
127.0.0.1 (scheduler and two workers as subprocesses), a worker killed mid-study, an interrupted
client resumed, and every bad-spec case."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pyarrow.parquet as pq
import pytest

from heli2dof.spec.config import DEFAULT_SCENARIOS
from heli2dof.study.cli import SHIPPED, main
from heli2dof.study.design import run_for, samples
from heli2dof.study.engines import METRIC_COLUMNS, open_engine
from heli2dof.study.execute import FmuShipment, Plan, connect, execute, fmu_hash, read_fmus, start_out
from heli2dof.study.spec import load_spec
from heli2dof.spec.validate import Catalogue

# About 240 s on 2 cores: started first (conftest.py).
pytestmark = pytest.mark.long(240)

ROOT = Path(__file__).resolve().parents[2]
VENV_BIN = Path(sys.executable).parent
# Short runs keep the suite quick; the metrics are judged after the 1-s move as in the report.
SHORT = """
[scenario.T]
title = "S1, 3 s"
stop_time = 3.0
"""


def write_spec(d: Path, body: str, name: str = "spec.toml", scenario: str = "T") -> Path:
    (d / "short.toml").write_text(SHORT)
    p = d / name
    p.write_text(f'scenario = "{scenario}"\nscenario_file = "short.toml"\n' + body)
    return p


GRID = """
title = "test grid"
laws = ["srasmc", "smc"]
[design]
kind = "grid"
levels = [4, 3]
[[quantity]]
name = "mass"
parameters = ["m", "Jp", "Jy"]
range = [0.8, 2.0]
[[quantity]]
name = "thrust"
parameters = ["Kpp", "Kpy", "Kyp", "Kyy"]
range = [0.8, 1.2]
[[mark]]
label = "paper S3"
mass = 2.0
thrust = 0.8
"""


TEST_SECONDS = 300  # no test here takes a tenth of this; a hung cluster fails the test instead


def _too_long(_sig: int, _frame: Any) -> None:
    raise TimeoutError(f"test ran longer than {TEST_SECONDS} s")


@pytest.fixture(autouse=True)
def bounded_in_time() -> Iterator[None]:
    old = signal.signal(signal.SIGALRM, _too_long)
    signal.setitimer(signal.ITIMER_REAL, TEST_SECONDS)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


@pytest.fixture(scope="module")
def cat(fmu_dir: Path) -> Catalogue:
    return Catalogue.load(fmu_dir / "Heli2DofPlant.fmu", fmu_dir / "Heli2DofController.fmu")


def rows_of(out: Path) -> dict[str, list[Any]]:
    t = pq.read_table(out / "runs").sort_by("run")
    return {c: t.column(c).to_pylist() for c in t.column_names}


def same_rows(a: dict[str, list[Any]], b: dict[str, list[Any]]) -> bool:
    """Equal cell by cell, NaN equal to NaN (a metric that does not exist is NaN in both)."""
    return a.keys() == b.keys() and all(
        len(a[k]) == len(b[k]) and all(x == y or (x != x and y != y) for x, y in zip(a[k], b[k])) for k in a)


def study(argv: list[str], fmu_dir: Path) -> int:
    return main([*argv, "--fmu-dir", str(fmu_dir), "--no-progress"])


# -- specs ------------------------------------------------------------------------------------

@pytest.mark.parametrize("name, runs", [("robustness_map", 41 * 41 * 2), ("monte_carlo", 10_000 * 2),
                                        ("sobol", 512 * 15 * 2)])
def test_shipped_specs_are_valid_and_sized_as_documented(name: str, runs: int, cat: Catalogue) -> None:
    spec = load_spec(SHIPPED / f"{name}.toml", cat, DEFAULT_SCENARIOS)
    s = samples(spec)
    assert s.n * len(spec.laws) == runs
    assert np.isfinite(s.values).all()
    if name == "robustness_map":
        # The paper's S3 point is a grid point, so the map shows its value, not an interpolation.
        hit = np.all(np.isclose(s.values, [2.0, 0.8], atol=1e-12), axis=1)
        assert hit.sum() == 1
    else:
        assert len(spec.quantities) == 13
        lo, hi = s.values.min(), s.values.max()
        assert 0.7 <= lo < 0.71 and 1.29 < hi <= 1.3


def test_the_same_spec_gives_the_same_samples_and_another_seed_others(tmp_path: Path, cat: Catalogue) -> None:
    body = GRID.replace('kind = "grid"\nlevels = [4, 3]', 'kind = "lhs"\nn = 16')
    a = samples(load_spec(write_spec(tmp_path, body), cat, DEFAULT_SCENARIOS)).values
    b = samples(load_spec(write_spec(tmp_path, body), cat, DEFAULT_SCENARIOS)).values
    c = samples(load_spec(write_spec(tmp_path, "seed = 5\n" + body), cat, DEFAULT_SCENARIOS)).values
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    # A Latin hypercube puts exactly one sample in each of the n strata of every quantity.
    for j, (lo, hi) in enumerate(((0.8, 2.0), (0.8, 1.2))):
        strata = np.floor((a[:, j] - lo) / (hi - lo) * 16).astype(int)
        assert sorted(strata) == list(range(16))


def test_a_sample_moves_exactly_its_parameters_on_top_of_the_base_run(tmp_path: Path, cat: Catalogue) -> None:
    p = write_spec(tmp_path, GRID + '\n[[quantity]]\nname = "gain"\nfmu = "controller"\nparameter = "K_theta"\n'
                   'range = [0.5, 2.0]\n[[quantity]]\nname = "amp"\nkind = "absolute"\nparameter = "d_amp_psi"\n'
                   'range = [0.0, 1.0]\n'.replace("levels = [4, 3]", "levels = [4, 3, 2, 2]"), scenario="S3")
    p.write_text(p.read_text().replace("levels = [4, 3]", "levels = [4, 3, 2, 2]"))
    spec = load_spec(p, cat, DEFAULT_SCENARIOS)
    run = run_for(spec, "srasmc", np.array([1.5, 0.9, 2.0, 0.25]))
    # S3 already scales m x2 and Kpp x0.8: the sample's factors multiply the scenario's.
    assert run["plant_scale"]["m"] == pytest.approx(3.0) and run["plant_scale"]["Kpp"] == pytest.approx(0.72)
    assert run["plant"]["d_amp_psi"] == 0.25
    k_theta = cat.controller["K_theta"].start
    assert run["controller"]["K_theta"] == pytest.approx(2.0 * float(k_theta))
    assert run["law"] == "srasmc" and run["stop_time"] == 10.0


BAD_SPECS = [
    ("unknown parameter", '[[quantity]]\nparameter = "mass"\nrange = [0.5, 2]\n', "has no variable 'mass'"),
    ("controller parameter named on the plant", '[[quantity]]\nparameter = "K_theta"\nrange = [0.5, 2]\n',
     "no variable 'K_theta'"),
    ("empty range", '[[quantity]]\nparameter = "m"\nrange = [1.2, 1.2]\n', "empty; LOW must be < HIGH"),
    ("inverted range", '[[quantity]]\nparameter = "m"\nrange = [2, 1]\n', "empty; LOW must be < HIGH"),
    ("range outside the FMU's", '[[quantity]]\nparameter = "m"\nrange = [-1, 2]\n', "outside the declared range"),
    ("unknown distribution", '[[quantity]]\nparameter = "m"\ndistribution = "gauss"\nrange = [0.5, 2]\n',
     "distribution = 'gauss': unknown"),
    ("an integer parameter", '[[quantity]]\nparameter = "seed"\nrange = [1, 5]\n', "only Real parameters"),
    ("a parameter in two quantities", '[[quantity]]\nparameter = "m"\nrange = [0.5, 2]\n[[quantity]]\nname = "m2"\n'
     'parameters = ["m"]\nrange = [0.5, 2]\n', "plant.m is in two quantities"),
    ("no quantity", "", "at least one [[quantity]]"),
]
DESIGN_CASES = [
    ("negative count", '[design]\nkind = "random"\nn = -5\n', "design.n = -5: expected an integer >= 1"),
    ("zero count", '[design]\nkind = "lhs"\nn = 0\n', "design.n = 0: expected an integer >= 1"),
    ("unknown design", '[design]\nkind = "halton"\nn = 8\n', "design.kind = 'halton': unknown design"),
    ("sobol not a power of two", '[design]\nkind = "sobol"\nn = 100\n', "powers of 2"),
    ("grid with one level", '[design]\nkind = "grid"\nlevels = 1\n', "design.levels = 1"),
    ("radii beyond the range", '[design]\nkind = "random"\nn = 10\nradii = [0.1, 0.9]\n', "reaches outside"),
]
QUANTITY = '[[quantity]]\nparameter = "m"\nrange = [0.5, 2]\n'


@pytest.mark.parametrize("what, body, expect", [
    *[(w, '[design]\nkind = "random"\nn = 4\n' + b, e) for w, b, e in BAD_SPECS],
    *[(w, b + QUANTITY, e) for w, b, e in DESIGN_CASES],
    ("unknown metric", 'metrics = ["max_error", "overshoot"]\n[design]\nkind = "random"\nn = 4\n' + QUANTITY,
     "unknown metric 'overshoot'"),
    ("unknown criterion metric", '[criterion]\nmetric = "iae"\n[design]\nkind = "random"\nn = 4\n' + QUANTITY,
     "criterion.metric = 'iae'"),
    ("negative bound", '[criterion]\nbound = -0.4\n[design]\nkind = "random"\nn = 4\n' + QUANTITY,
     "criterion.bound = -0.4: must be > 0"),
    ("unknown law", 'laws = ["pid"]\n[design]\nkind = "random"\nn = 4\n' + QUANTITY, "laws = ['pid']"),
    ("unknown top-level key", 'sample = 5\n[design]\nkind = "random"\nn = 4\n' + QUANTITY, "spec.sample: unknown key"),
    ("sensitivity without Saltelli", '[sensitivity]\nmetric = "max_error"\n[design]\nkind = "random"\nn = 4\n'
     + QUANTITY, "Sobol indices need design.kind"),
])
def test_a_bad_spec_is_one_line_and_exit_2_before_any_work(what: str, body: str, expect: str, tmp_path: Path,
                                                           fmu_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = write_spec(tmp_path, body)
    out = tmp_path / "out"
    assert study([str(spec), "--out", str(out)], fmu_dir) == 2, what
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("heli2dof study: ") and "Traceback" not in err
    assert expect in err, err
    assert not out.exists()


@pytest.mark.parametrize("argv, expect", [
    (["no_such_study"], "spec 'no_such_study': no such file, and not a shipped study"),
    (["monte_carl"], "did you mean 'monte_carlo'?"),
    (["monte_carlo", "--workers", "0"], "--workers 0: must be >= 1"),
    (["monte_carlo", "--chunk-size", "-3"], "--chunk-size -3: must be >= 1"),
    (["monte_carlo", "--scheduler", "10.0.0.1:8786"], "expected an address like tcp://HOST:PORT"),
    (["monte_carlo", "--resume"], "holds no study"),
])
def test_bad_arguments_are_one_line_and_exit_2(argv: list[str], expect: str, tmp_path: Path, fmu_dir: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "o"
    assert study([*argv, "--out", str(out)], fmu_dir) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expect in err, err
    assert not out.exists()


def test_the_engine_choice_is_checked_by_argparse(fmu_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        study(["monte_carlo", "--engine", "ctypes"], fmu_dir)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "invalid choice: 'ctypes'" in err


# -- engines ----------------------------------------------------------------------------------

def engine_runs() -> list[dict[str, Any]]:
    base = {"step": 1e-3, "stop_time": 4.0, "plant": {}, "plant_scale": {}, "controller": {}}
    s3 = {"m": 2.0, "Jp": 2.0, "Jy": 2.0, "Kpy": 0.8, "Kpp": 0.8, "Kyp": 0.8, "Kyy": 0.8}
    return [
        {**base, "law": "srasmc"},
        {**base, "law": "smc", "plant_scale": s3, "plant": {"d_amp_theta": 0.75, "d_omega": 2.5}},
        {**base, "law": "srasmc", "plant_scale": {"m": 2.0, "Jp": 2.0, "Jy": 2.0, "Kpp": 0.5, "Kpy": 0.5,
                                                  "Kyp": 0.5, "Kyy": 0.5}, "stop_time": 10.0},
        {**base, "law": "srasmc", "plant": {"m": -1.0}},
        {**base, "law": "srasmc", "controller": {"reference": "step", "psi_target": 0.0}},
        {**base, "law": "smc", "plant": {"tau_p": 0.02, "counts_theta": 4096}, "controller": {"sample_period": 2e-3}},
    ]


def test_native_and_fmpy_engines_agree_on_the_same_runs(fmu_dir: Path) -> None:
    runs = engine_runs()
    native = open_engine("native", fmu_dir)
    nat = native.run_chunk(runs, hf=True)
    fm = open_engine("fmpy", fmu_dir)
    try:
        py = fm.run_chunk(runs, hf=True)
    finally:
        fm.close()  # type: ignore[attr-defined]
    # Without hf the RMS above 10 Hz is not computed (NaN) and nothing else changes.
    hf = np.array([c.startswith("hf_rms") for c in METRIC_COLUMNS])
    for (sa, _, va), (sb, _, vb) in zip(nat, native.run_chunk(runs)):
        assert sa == sb and np.all(np.isnan(np.array(vb)[hf]))
        assert np.array_equal(np.array(va)[~hf], np.array(vb)[~hf], equal_nan=True)
    assert np.all(np.isfinite(np.array(nat[0][2])[hf]))
    assert [r[0] for r in nat] == [r[0] for r in py] == ["ok", "ok", "diverged", "error", "ok", "ok"]
    for (sa, ma, va), (sb, mb, vb) in zip(nat, py):
        a, b = np.array(va), np.array(vb)
        assert np.array_equal(np.isnan(a), np.isnan(b))
        # The same FMU calls in the same order: the states are bit-identical, and the metrics
        # differ only by summation order (RMS, total variation); the RMS above 10 Hz by the
        # transforms' rounding too (rustfft against scipy's), which is absolute: a smooth run's
        # is tiny.
        np.testing.assert_allclose(a[~hf], b[~hf], rtol=1e-11, atol=0)
        np.testing.assert_allclose(a[hf], b[hf], rtol=1e-9, atol=1e-12)
        if sa == "ok":
            assert ma == mb == ""
        else:
            assert ma and mb
    # The refused value is named in both engines' messages, from the FMU's own log.
    assert "m = -1" in nat[3][1] and "m = -1" in py[3][1]
    assert "left |angle| < 10" in nat[2][1]
    # A step with psi_target = 0: no settling time for psi, so none for the worst axis.
    cols = dict(zip(METRIC_COLUMNS, nat[4][2]))
    assert np.isnan(cols["settling_time_psi_s"]) and np.isnan(cols["settling_time_s"])


def test_native_metrics_are_the_reports_metrics(results: Path, fmu_dir: Path) -> None:
    """The study's criterion is the report's: max error after the move of S1-S4 as metrics.json has it."""
    report = {m["run"]: m for m in json.loads((results / "metrics.json").read_text())["runs"]}
    eng = open_engine("native", fmu_dir)
    from heli2dof.spec.config import load, runs as scenario_runs

    specs = [s for s in scenario_runs(load([DEFAULT_SCENARIOS]), None, None, False)]
    rows = eng.run_chunk([{"law": s.law, "step": s.step, "stop_time": s.stop_time, "plant": s.plant,
                           "plant_scale": s.plant_scale, "controller": s.controller} for s in specs], hf=True)
    assert len(specs) == 8
    for s, (status, _, vals) in zip(specs, rows):
        m = dict(zip(METRIC_COLUMNS, vals))
        r = report[s.name]
        assert status == "ok"
        for ch in ("theta", "psi"):
            assert m[f"max_error_{ch}_pct"] == r[ch]["max_error_after_move_pct"]
            assert m[f"peak_{'Vp' if ch == 'theta' else 'Vy'}_V"] == r[ch]["peak_abs_voltage_V"]
            assert m[f"rms_error_{ch}_pct"] == pytest.approx(r[ch]["rms_error_after_move_pct"], rel=1e-12)
            assert m[f"settling_time_{ch}_s"] == pytest.approx(r[ch]["settling_time_2pct_s"] or np.nan, nan_ok=True)
            hf = m[f"hf_rms_{'Vp' if ch == 'theta' else 'Vy'}_V"]
            assert hf > 0 and hf == pytest.approx(r[ch]["hf_rms_V"], rel=1e-9, abs=1e-12)
        assert m["saturated_fraction"] == r["saturated_fraction"]


def test_the_rms_above_10_hz_is_recorded_on_request_only(tmp_path: Path, fmu_dir: Path) -> None:
    cat = Catalogue.load(fmu_dir / "Heli2DofPlant.fmu", fmu_dir / "Heli2DofController.fmu")
    default = load_spec(write_spec(tmp_path, GRID, name="a.toml"), cat, DEFAULT_SCENARIOS)
    assert not default.wants_hf and not any(c.startswith("hf_rms") for c in default.columns)
    asked = load_spec(write_spec(tmp_path, 'metrics = ["max_error", "hf_rms"]\n' + GRID, name="b.toml"), cat,
                      DEFAULT_SCENARIOS)
    assert asked.wants_hf and {"hf_rms_V", "hf_rms_Vp_V", "hf_rms_Vy_V"} <= set(asked.columns)


# -- the embedded default ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def embedded(tmp_path_factory: pytest.TempPathFactory, fmu_dir: Path) -> Path:
    d = tmp_path_factory.mktemp("embedded")
    out = d / "out"
    assert study([str(write_spec(d, GRID)), "--out", str(out), "--chunk-size", "5"], fmu_dir) == 0
    return out


def test_a_small_study_on_the_embedded_cluster_writes_rows_figures_and_study_md(embedded: Path) -> None:
    rows = rows_of(embedded)
    assert rows["run"] == list(range(24))
    assert sorted(p.name for p in (embedded / "runs").iterdir()) == [f"part-{i:06d}.parquet" for i in range(5)]
    assert set(rows["status"]) <= {"ok", "diverged"} and "ok" in rows["status"]
    assert all(r["law"] == ("srasmc", "smc")[r["run"] % 2] for r in ({"run": a, "law": b} for a, b in zip(rows["run"], rows["law"])))
    # `passed` is the criterion, recomputed here from the metric column.
    for ok, st, err in zip(rows["passed"], rows["status"], rows["max_error_pct"]):
        assert ok == (st == "ok" and err <= 0.4)
    md = (embedded / "study.md").read_text()
    assert "## Headline" in md and "| SRASMC |" in md and "| SMC |" in md
    for fig in ("fig_map.png", "fig_radius.png"):
        assert (embedded / fig).stat().st_size > 10_000
        assert f"]({fig})" in md
    man = json.loads((embedded / "study.json").read_text())
    assert man["runs"] == 24 and man["chunks"] == 5 and man["engine"] == "native"
    assert not list(embedded.rglob("*.tmp"))


def test_a_small_study_gives_every_worker_chunks(tmp_path: Path, fmu_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """81 runs on 2 workers: not one chunk of 100 for one worker, but 8 chunks of 11, and the
    first stage line says so."""
    from heli2dof.study.execute import default_chunk
    assert default_chunk(81, "native", 2) == 11 and default_chunk(3362, "native", 2) == 100
    assert default_chunk(3, "fmpy", 2) == 1 and default_chunk(10_000, "fmpy", 2) == 4
    body = GRID.replace("levels = [4, 3]", "levels = [9, 9]").replace('laws = ["srasmc", "smc"]', 'laws = ["srasmc"]')
    out = tmp_path / "out"
    assert study([str(write_spec(tmp_path, body)), "--out", str(out), "--workers", "2"], fmu_dir) == 0
    man = json.loads((out / "study.json").read_text())
    assert man["runs"] == 81 and man["chunk_size"] == 11 and man["chunks"] == 8
    assert "81 runs in 8 chunks of 11 (about 4 per worker of 2)" in capsys.readouterr().err


def test_an_existing_study_is_not_overwritten(embedded: Path, fmu_dir: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    before = {p.name: p.stat().st_mtime_ns for p in (embedded / "runs").iterdir()}
    assert study([str(write_spec(tmp_path, GRID)), "--out", str(embedded)], fmu_dir) == 2
    assert "holds a study already; continue it with --resume" in capsys.readouterr().err
    changed = write_spec(tmp_path, GRID.replace("range = [0.8, 1.2]", "range = [0.7, 1.2]"))
    assert study([str(changed), "--out", str(embedded), "--resume", "--chunk-size", "5"], fmu_dir) == 2
    assert "the spec differ" in capsys.readouterr().err
    assert {p.name: p.stat().st_mtime_ns for p in (embedded / "runs").iterdir()} == before


def test_a_run_that_diverges_or_fails_in_an_fmu_is_a_row_not_a_crash(tmp_path: Path, fmu_dir: Path) -> None:
    body = ('laws = ["srasmc"]\n[design]\nkind = "random"\nn = 12\n[[quantity]]\nparameter = "m"\n'
            'distribution = "normal"\nmean = 1.0\nstd = 1.5\n')
    out = tmp_path / "out"
    assert study([str(write_spec(tmp_path, body)), "--out", str(out), "--workers", "1"], fmu_dir) == 0
    rows = rows_of(out)
    assert len(rows["run"]) == 12
    for m, st, msg in zip(rows["m"], rows["status"], rows["message"]):
        if m < 1e-9:
            assert st == "error" and "FMU log: fmi2SetReal: m = -" in msg and "outside its declared range" in msg
        elif st == "ok":
            assert msg == ""
    assert "error" in rows["status"], "the seed is chosen so that some mass is negative"
    assert "failed in an FMU" in (out / "study.md").read_text()


# -- a real cluster on 127.0.0.1 --------------------------------------------------------------

class LocalDask:
    """`dask scheduler` and two `dask worker` processes, each in its own session so that every
    process they start is stopped with them."""

    def __init__(self, d: Path) -> None:
        self.d = d
        self.procs: list[subprocess.Popen[bytes]] = []
        sched_file = d / "scheduler.json"
        env = {**os.environ, "HELI2DOF_FMU_CACHE": str(d / "fmu-cache")}
        # The workers run elsewhere: no FMU folder, and another working directory.
        env.pop("HELI2DOF_FMU_DIR", None)
        self.env = env
        self.start([str(VENV_BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                    "--scheduler-file", str(sched_file)])
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert sched_file.exists(), "the scheduler did not start within 60 s"
        self.address = json.loads(sched_file.read_text())["address"]
        assert self.address.startswith("tcp://127.0.0.1:")
        for i in range(2):
            self.start([str(VENV_BIN / "dask"), "worker", self.address, "--nthreads", "1", "--nworkers", "1",
                        "--host", "127.0.0.1", "--no-dashboard", "--name", f"w{i}",
                        "--local-directory", str(d / f"w{i}")])

    def start(self, cmd: list[str]) -> None:
        wd = self.d / "cwd"
        wd.mkdir(exist_ok=True)
        self.procs.append(subprocess.Popen(cmd, cwd=wd, env=self.env, start_new_session=True,
                                           stdout=subprocess.DEVNULL, stderr=open(self.d / "dask.log", "ab")))

    def wait_for_workers(self, n: int) -> None:
        from distributed import Client

        with Client(self.address, timeout="30s") as c:
            c.wait_for_workers(n, timeout=60)

    def stop(self) -> None:
        for p in reversed(self.procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LocalDask]:
    c = LocalDask(tmp_path_factory.mktemp("dask"))
    try:
        c.wait_for_workers(2)
        yield c
    finally:
        c.stop()
    assert all(p.poll() is not None for p in c.procs)


def test_the_same_study_on_a_real_cluster_gives_identical_rows(embedded: Path, cluster: LocalDask, fmu_dir: Path,
                                                               tmp_path: Path) -> None:
    out = tmp_path / "out"
    spec = write_spec(tmp_path, GRID)
    assert study([str(spec), "--out", str(out), "--chunk-size", "5", "--scheduler", cluster.address], fmu_dir) == 0
    assert same_rows(rows_of(embedded), rows_of(out))
    # The FMUs reached the workers by value and sit in their cache under their content hash.
    sha = fmu_hash(read_fmus(fmu_dir))
    cached = cluster.d / "fmu-cache" / sha
    assert sorted(p.name for p in cached.iterdir()) == ["Heli2DofController.fmu", "Heli2DofPlant.fmu"]
    assert (cached / "Heli2DofPlant.fmu").read_bytes() == (fmu_dir / "Heli2DofPlant.fmu").read_bytes()


def test_a_tuning_on_a_real_cluster_gives_the_embedded_clusters_trials(cluster: LocalDask, fmu_dir: Path,
                                                                        tmp_path: Path) -> None:
    """`heli2dof tune --scheduler`: the same candidates, scored by the workers of a hand-started
    cluster, tell the same trials as the embedded cluster's (both laws, no verification)."""
    from heli2dof.tune.cli import main as tune_main

    spec = tmp_path / "t.toml"
    spec.write_text('laws = ["srasmc", "smc"]\nvariant = "laboratory_rig"\nscenarios = ["S1"]\nstop_time = 2.0\n'
                    '[[parameter]]\nparameter = "K_theta"\nrange = [2.0, 40.0]\nscale = "log"\n'
                    '[[parameter]]\nparameter = "sigma"\nrange = [0.01, 0.2]\n'
                    '[optimizer]\ntrials = { srasmc = 12, smc = 6 }\nbatch = 6\n[verify]\nscenarios = false\n')
    args = [str(spec), "--fmu-dir", str(fmu_dir), "--no-progress"]
    assert tune_main(args + ["--out", str(tmp_path / "here")]) == 0
    assert tune_main(args + ["--out", str(tmp_path / "there"), "--scheduler", cluster.address]) == 0
    here, there = (pq.read_table(tmp_path / d / "trials.parquet").to_pylist() for d in ("here", "there"))
    assert len(here) == 18 and [r["law"] for r in here].count("smc") == 6
    assert here == there


def test_dask_scheduler_address_from_the_environment(cluster: LocalDask, fmu_dir: Path, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", cluster.address)
    body = '[design]\nkind = "random"\nn = 3\n[[quantity]]\nparameter = "m"\nrange = [0.9, 1.1]\n'
    out = tmp_path / "out"
    assert main([str(write_spec(tmp_path, body)), "--out", str(out), "--fmu-dir", str(fmu_dir)]) == 0
    err = capsys.readouterr().err
    assert f"on a Dask cluster at {cluster.address}" in err
    assert len(rows_of(out)["run"]) == 6


def test_a_worker_killed_mid_study_loses_nothing_and_duplicates_nothing(cluster: LocalDask, fmu_dir: Path,
                                                                        tmp_path: Path, cat: Catalogue) -> None:
    body = ('[design]\nkind = "lhs"\nn = 60\n[[quantity]]\nname = "mass"\nparameters = ["m", "Jp", "Jy"]\n'
            'range = [0.8, 1.6]\n')
    spec = load_spec(write_spec(tmp_path, body, scenario="S1"), cat, DEFAULT_SCENARIOS)
    fmus = read_fmus(fmu_dir)
    plan = Plan(spec, samples(spec), 3, "native", fmu_hash(fmus))
    out = tmp_path / "out"
    start_out(out, plan)
    c = connect(cluster.address, None)
    killed: list[int] = []

    def kill_one(_chunk: int) -> None:
        if killed:
            return
        # The first worker: both hold queued chunks (60 chunks for 2 workers), so it dies mid-work.
        pid = int(next(iter(c.client.run(os.getpid).values())))
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    try:
        execute(plan, out, list(range(plan.n_chunks)), c, fmus, progress=False, on_chunk=kill_one)
    finally:
        c.close()
    assert killed
    with pytest.raises(ProcessLookupError):
        os.kill(killed[0], 0)
    rows = rows_of(out)
    assert rows["run"] == list(range(plan.n_runs)), "every run exactly once"
    assert set(rows["status"]) == {"ok"}
    cluster.wait_for_workers(2)  # the nanny restarted the worker, for the tests after this one


# -- interrupted and resumed ------------------------------------------------------------------

def _default_sigint() -> None:
    # A job started in the background by a non-interactive shell (as CI starts us) inherits SIGINT
    # ignored, and Python then keeps ignoring it; the child gets the default, as in a terminal.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_an_interrupted_study_resumes_with_only_the_missing_chunks(sig: int, tmp_path: Path, fmu_dir: Path) -> None:
    # 3000 runs of 3 s on one worker: several seconds of work after the fifth part appears, so
    # that the interrupt lands in the middle of the study on a fast machine too.
    n_runs, chunk = 3000, 6
    n_chunks = n_runs // chunk
    body = (f'laws = ["srasmc"]\n[design]\nkind = "random"\nn = {n_runs}\n[[quantity]]\nparameter = "Dp"\n'
            'range = [0.5, 1.5]\n')
    spec = write_spec(tmp_path, body)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "heli2dof", "study", str(spec), "--out", str(out), "--fmu-dir", str(fmu_dir),
           "--chunk-size", str(chunk), "--workers", "1", "--no-progress"]
    p = subprocess.Popen(cmd, cwd=tmp_path, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, preexec_fn=_default_sigint)
    try:
        deadline = time.monotonic() + 120
        while len(list((out / "runs").glob("part-*.parquet"))) < 5 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert p.poll() is None, "the study finished before it could be interrupted"
        # As a terminal sends Ctrl-C: to the whole process group, the Dask workers too. SIGTERM
        # as a service manager sends it, to the process.
        if sig == signal.SIGINT:
            os.killpg(p.pid, sig)
        else:
            p.send_signal(sig)
        out_text, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)
    assert p.returncode == 130, err
    assert "interrupted;" in err and "--resume" in err
    # Nothing but the clean line: no worker's traceback (they share the pipes, as they share a
    # terminal).
    for text in (err, out_text):
        assert "Traceback" not in text and "KeyboardInterrupt" not in text and "Dask Worker process" not in text, text
    kept = {q.name: (q.stat().st_ino, q.stat().st_mtime_ns) for q in (out / "runs").glob("part-*.parquet")}
    assert 5 <= len(kept) < n_chunks

    r = subprocess.run([*cmd, "--resume"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"resuming: {len(kept)} chunks on disk, {n_chunks - len(kept)} to run" in r.stderr
    assert f"{len(kept)} chunks were already on disk" in (out / "study.md").read_text()
    now = {q.name: (q.stat().st_ino, q.stat().st_mtime_ns) for q in (out / "runs").glob("part-*.parquet")}
    assert {k: now[k] for k in kept} == kept, "the chunks on disk were not run again"
    assert len(now) == n_chunks
    assert rows_of(out)["run"] == list(range(n_runs))
    assert not list((out / "runs").glob(".*.tmp"))


def test_a_damaged_chunk_is_run_again_on_resume(embedded: Path, tmp_path: Path, fmu_dir: Path) -> None:
    out = tmp_path / "copy"
    shutil.copytree(embedded, out)
    (out / "runs" / "part-000002.parquet").write_bytes(b"not parquet")
    (out / "runs" / "part-000004.parquet").unlink()
    spec = write_spec(tmp_path, GRID)
    assert study([str(spec), "--out", str(out), "--resume", "--chunk-size", "5", "--workers", "1"], fmu_dir) == 0
    assert same_rows(rows_of(out), rows_of(embedded))


def test_the_plugin_writes_the_fmus_once_by_content(tmp_path: Path, fmu_dir: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HELI2DOF_FMU_CACHE", str(tmp_path))
    ship = FmuShipment(read_fmus(fmu_dir))
    ship.setup()
    p = tmp_path / ship.sha / "Heli2DofPlant.fmu"
    first = p.stat().st_mtime_ns
    FmuShipment(read_fmus(fmu_dir)).setup()
    assert p.stat().st_mtime_ns == first
    p.write_bytes(b"damaged")
    FmuShipment(read_fmus(fmu_dir)).setup()
    assert p.read_bytes() == (fmu_dir / "Heli2DofPlant.fmu").read_bytes()


def test_a_chunk_that_fails_on_every_try_stops_the_study_with_its_reason(tmp_path: Path, fmu_dir: Path,
                                                                         cat: Catalogue) -> None:
    """Not a run's failure (those are rows): a task that cannot run at all, here a malformed run."""
    from heli2dof.study.execute import ChunkFailed

    spec = load_spec(write_spec(tmp_path, '[design]\nkind = "random"\nn = 2\n' + QUANTITY), cat, DEFAULT_SCENARIOS)
    fmus = read_fmus(fmu_dir)

    class Broken(Plan):
        def run_dict(self, run: int) -> dict[str, Any]:
            return {**super().run_dict(run), "step": "one millisecond"}

    plan = Broken(spec, samples(spec), 2, "native", fmu_hash(fmus))
    out = tmp_path / "out"
    start_out(out, plan)
    c = connect(None, 1)
    try:
        with pytest.raises(ChunkFailed, match=r"chunk \d failed on the cluster: TypeError"):
            execute(plan, out, list(range(plan.n_chunks)), c, fmus, progress=False)
    finally:
        c.close()
    assert not list((out / "runs").iterdir())


def test_an_unreachable_scheduler_is_one_line_and_exit_2(tmp_path: Path, fmu_dir: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    import socket

    with socket.socket() as s:  # a port on 127.0.0.1 that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    spec = write_spec(tmp_path, '[design]\nkind = "random"\nn = 2\n' + QUANTITY)
    assert study([str(spec), "--out", str(tmp_path / "o"), "--scheduler", f"tcp://127.0.0.1:{port}"], fmu_dir) == 2
    err = capsys.readouterr().err
    assert f"--scheduler tcp://127.0.0.1:{port}: cannot connect" in err and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists()


def test_only_distributeds_interrupt_race_is_kept_out_of_the_log() -> None:
    """The record tornado logs when distributed's `sync` is interrupted before it has its future
    (a NameError in distributed/utils.py's `cancel`) is dropped; any other error passes."""
    import logging

    import distributed.utils
    from heli2dof.study.execute import InterruptRace

    def record_of(fn: Any) -> logging.LogRecord:
        try:
            fn()
        except Exception:  # noqa: BLE001 - the record carries it
            import sys

            return logging.LogRecord("tornado.application", logging.ERROR, "x", 1, "Exception in callback", None, sys.exc_info())
        raise AssertionError("no exception")

    # The same failure, raised by a function named `cancel` compiled as distributed/utils.py.
    src = "def cancel():\n    if future is not None:\n        pass\n    future = 1\n"
    scope: dict[str, Any] = {}
    exec(compile(src, distributed.utils.__file__, "exec"), scope)
    race = record_of(scope["cancel"])
    assert isinstance(race.exc_info[1], NameError) if race.exc_info else False
    f = InterruptRace()
    assert f.filter(race) is False

    def other() -> None:
        raise NameError("name 'future' is not defined")

    assert f.filter(record_of(other)) is True  # not distributed's cancel
    assert f.filter(logging.LogRecord("tornado.application", logging.ERROR, "x", 1, "plain", None, None)) is True
