"""Chunks of runs on a Dask cluster, written to a Parquet dataset as they complete.

- The FMUs travel with the work: a worker plugin carries their bytes, and each worker writes
  them once into a cache keyed by their content hash (so workers on other machines need no
  shared filesystem, and a restarted worker gets them again from the scheduler).
- A chunk is one task with a key derived from the study's hash and the chunk's index: Dask
  recomputes it if its worker dies, and the client writes each chunk once, under its index, by
  a temporary name and a rename. A retry therefore cannot add a row, and what is on disk is
  always whole chunks.
- `--resume` keeps the chunks on disk that match the study and runs only the others.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
from distributed import WorkerPlugin

from ..spec.validate import UsageError, check_fmu, check_writable_dir
from .design import Samples, radius, run_for
from .engines import METRIC_COLUMNS, Engine, open_engine
from .spec import Spec

FMU_FILES = ("Heli2DofPlant.fmu", "Heli2DofController.fmu")
MANIFEST = "study.json"
RUNS_DIR = "runs"
FORMAT = 1  # bumped when the rows' layout changes: older results are not resumed into newer
DEFAULT_CHUNK = {"native": 100, "fmpy": 4}  # about a second of work per chunk either way
# At least this many chunks per worker when the study is small, so that every worker has work
# and a slow chunk does not leave the others idle at the end.
CHUNKS_PER_WORKER = 4


def default_chunk(n_runs: int, engine: str, workers: int) -> int:
    """The chunk size when neither the command line nor the spec gives one: about a second of
    work, smaller where that would leave a worker without work."""
    return max(1, min(DEFAULT_CHUNK[engine], -(-n_runs // (CHUNKS_PER_WORKER * max(1, workers)))))


def recorded_chunk(out: Path) -> int | None:
    """The chunk size of the study in `out` (what --resume continues with), if there is one."""
    try:
        v = json.loads((out / MANIFEST).read_text()).get("chunk_size")
    except (OSError, ValueError):
        return None
    return v if isinstance(v, int) and v >= 1 else None


class ChunkFailed(RuntimeError):
    """A chunk's task failed on every try (not a run's failure: those are rows)."""


def fmu_hash(fmus: dict[str, bytes]) -> str:
    h = hashlib.sha256()
    for name in sorted(fmus):
        h.update(name.encode() + b"\0" + hashlib.sha256(fmus[name]).digest())
    return h.hexdigest()


class FmuShipment(WorkerPlugin):
    """A Dask worker plugin: the FMUs' bytes, written once per host into a content-addressed
    cache, and the engines opened on them once per worker process."""

    def __init__(self, fmus: dict[str, bytes]) -> None:
        self.fmus = fmus
        self.sha = fmu_hash(fmus)
        self.name = f"heli2dof-fmus-{self.sha[:16]}"
        self.dir: Path | None = None
        self.engines: dict[str, Engine] = {}

    def setup(self, worker: Any = None) -> None:
        root = Path(os.environ.get("HELI2DOF_FMU_CACHE", Path(tempfile.gettempdir()) / "heli2dof-fmu-cache"))
        d = root / self.sha
        d.mkdir(parents=True, exist_ok=True)
        for name, data in self.fmus.items():
            p = d / name
            if not p.exists() or hashlib.sha256(p.read_bytes()).digest() != hashlib.sha256(data).digest():
                tmp = d / f".{name}.{os.getpid()}.tmp"
                tmp.write_bytes(data)
                os.replace(tmp, p)
        self.dir = d

    def teardown(self, worker: Any = None) -> None:
        self.engines.clear()

    def engine(self, kind: str) -> Engine:
        if kind not in self.engines:
            if self.dir is None:
                self.setup()
            assert self.dir is not None
            self.engines[kind] = open_engine(kind, self.dir)
        return self.engines[kind]


def chunk_task(plugin_name: str, engine: str, runs: list[dict[str, Any]], hf: bool = False
               ) -> list[tuple[str, str, list[float]]]:
    """What a worker runs: one chunk through the worker's cached engine (with `hf`, the
    voltages' RMS above 10 Hz too)."""
    from distributed import get_worker

    plugin: FmuShipment = get_worker().plugins[plugin_name]  # type: ignore[assignment]
    return plugin.engine(engine).run_chunk(runs, hf)


@dataclass(frozen=True)
class Plan:
    """Every run of the study, in order, and how they are cut into chunks."""

    spec: Spec
    samples: Samples
    chunk_size: int
    engine: str
    fmu_sha: str

    @property
    def n_runs(self) -> int:
        return self.samples.n * len(self.spec.laws)

    @property
    def n_chunks(self) -> int:
        return -(-self.n_runs // self.chunk_size)

    def chunk_runs(self, i: int) -> range:
        return range(i * self.chunk_size, min(self.n_runs, (i + 1) * self.chunk_size))

    def run_dict(self, run: int) -> dict[str, Any]:
        s, law = divmod(run, len(self.spec.laws))
        return run_for(self.spec, self.spec.laws[law], self.samples.values[s])

    @property
    def key(self) -> str:
        """Task keys: the same study, FMUs, engine and chunking give the same keys, anything else
        other keys (a cluster shares results between equal keys)."""
        m = self.manifest()
        return hashlib.sha256(json.dumps({k: m[k] for k in ("format", "spec_sha256", "fmu_sha256", "engine", "chunk_size")},
                                         sort_keys=True).encode()).hexdigest()[:16]

    def manifest(self) -> dict[str, Any]:
        return {"format": FORMAT, "spec_sha256": self.spec.sha256, "fmu_sha256": self.fmu_sha,
                "engine": self.engine, "chunk_size": self.chunk_size, "runs": self.n_runs, "chunks": self.n_chunks,
                "spec": self.spec.raw}


def schema(spec: Spec) -> Any:
    import pyarrow as pa

    fields = [("run", pa.int64()), ("sample", pa.int64()), ("law", pa.string()), ("chunk", pa.int32())]
    if spec.radii:
        fields.append(("level", pa.float64()))
    if spec.all_scale:
        fields.append(("radius", pa.float64()))
    fields += [(q.name, pa.float64()) for q in spec.quantities]
    fields += [("status", pa.string()), ("message", pa.string()), ("passed", pa.bool_())]
    fields += [(c, pa.bool_() if c == "bounded" else pa.float64()) for c in spec.columns]
    return pa.schema(fields)


def chunk_table(plan: Plan, i: int, rows: list[tuple[str, str, list[float]]]) -> Any:
    import pyarrow as pa

    spec = plan.spec
    ids = np.asarray(plan.chunk_runs(i), dtype=np.int64)
    if len(rows) != len(ids):
        raise RuntimeError(f"chunk {i}: {len(rows)} results for {len(ids)} runs")
    sample = ids // len(spec.laws)
    vals = plan.samples.values[sample]
    m = np.asarray([r[2] for r in rows], dtype=float).reshape(len(rows), len(METRIC_COLUMNS))
    col = {c: m[:, j] for j, c in enumerate(METRIC_COLUMNS)}
    status = [r[0] for r in rows]
    crit = col[spec.criterion_column]
    passed = np.array([s == "ok" for s in status]) & (col["bounded"] == 1.0) & (crit <= spec.bound)
    data: dict[str, Any] = {"run": ids, "sample": sample, "law": [spec.laws[k % len(spec.laws)] for k in ids],
                            "chunk": np.full(len(ids), i, dtype=np.int32)}
    if spec.radii:
        data["level"] = plan.samples.level[sample]
    if spec.all_scale:
        data["radius"] = radius(spec, vals)
    for j, q in enumerate(spec.quantities):
        data[q.name] = vals[:, j]
    data.update({"status": status, "message": [r[1] for r in rows], "passed": passed})
    for c in spec.columns:
        data[c] = col[c] == 1.0 if c == "bounded" else col[c]
    return pa.table(data, schema=schema(spec))


def part_path(out: Path, i: int) -> Path:
    return out / RUNS_DIR / f"part-{i:06d}.parquet"


def write_part(out: Path, i: int, table: Any) -> None:
    import pyarrow.parquet as pq

    p = part_path(out, i)
    tmp = p.with_name(f".{p.name}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, p)


def done_chunks(out: Path, plan: Plan) -> set[int]:
    """Chunks on disk that hold exactly their runs (anything else is run again)."""
    import pyarrow.parquet as pq

    done: set[int] = set()
    for i in range(plan.n_chunks):
        p = part_path(out, i)
        if not p.exists():
            continue
        try:
            runs = pq.read_table(p, columns=["run"]).column("run").to_pylist()
        except Exception:  # a damaged file is not a result: run the chunk again
            continue
        if runs == list(plan.chunk_runs(i)):
            done.add(i)
    return done


def prepare_out(out: Path, plan: Plan, resume: bool) -> set[int]:
    """Check --out against --resume before any work, writing nothing; returns the chunks done."""
    man = out / MANIFEST
    if resume:
        if not man.exists():
            raise UsageError(f"--resume: {out} holds no study ({MANIFEST} missing); run without --resume to start one")
        try:
            old = json.loads(man.read_text())
        except ValueError:
            raise UsageError(f"--resume: {man} is damaged; start the study again in a new --out") from None
        for key, what in (("format", "the results' layout"), ("spec_sha256", "the spec"), ("fmu_sha256", "the FMUs"),
                          ("engine", "the engine"), ("chunk_size", "the chunk size")):
            if old.get(key) != plan.manifest()[key]:
                raise UsageError(f"--resume: {what} differ from the study in {out} ({key} {old.get(key)!r} there, "
                                 f"{plan.manifest()[key]!r} now); resume with the same, or start a new --out")
        return done_chunks(out, plan)
    if man.exists():
        raise UsageError(f"--out {out}: holds a study already; continue it with --resume, or choose another --out")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise UsageError(f"--out {out}: exists and is not an empty folder; choose a new or empty folder")
    check_writable_dir("--out", out)
    return set()


def start_out(out: Path, plan: Plan) -> None:
    """The manifest first (what the rows depend on), then room for the parts; leftovers of an
    interrupted write are removed."""
    (out / RUNS_DIR).mkdir(parents=True, exist_ok=True)
    for tmp in (out / RUNS_DIR).glob(".*.tmp"):
        tmp.unlink()
    man = out / MANIFEST
    if not man.exists():
        tmp = out / f".{MANIFEST}.tmp"
        tmp.write_text(json.dumps(plan.manifest(), indent=1, sort_keys=True))
        os.replace(tmp, man)


@dataclass
class Cluster:
    """The client, and the local cluster when we started it."""

    client: Any
    local: Any = None
    describe: str = ""
    workers: int = 0

    @property
    def address(self) -> str:
        """The scheduler's address, for another process to use the same cluster."""
        return str(self.client.scheduler.address)

    def close(self) -> None:
        self.client.close()
        if self.local is not None:
            self.local.close()


class InterruptRace:
    """A logging filter for distributed 2026.11's race on an interrupt: when Ctrl-C or SIGTERM
    lands before `distributed.utils.sync` has its future, the cancel callback it scheduled on the
    event loop fails with a NameError on `future`, which tornado logs as an error with its
    traceback (CI run 13 printed it over the clean "interrupted" line). The interrupt itself is
    handled by the command; only that one record is dropped, every other one passes."""

    def filter(self, record: object) -> bool:
        exc = getattr(record, "exc_info", None)
        if not exc or not isinstance(exc[1], NameError) or "'future'" not in str(exc[1]):
            return True
        tb = exc[2]
        while tb is not None and tb.tb_next is not None:
            tb = tb.tb_next
        code = tb.tb_frame.f_code if tb is not None else None
        return not (code is not None and code.co_name == "cancel" and code.co_filename.endswith("distributed/utils.py"))


def connect(scheduler: str | None, workers: int | None) -> Cluster:
    import logging

    from distributed import Client, LocalCluster

    logging.getLogger("distributed").setLevel(logging.ERROR)
    tornado = logging.getLogger("tornado.application")
    if not any(isinstance(f, InterruptRace) for f in tornado.filters):
        tornado.addFilter(InterruptRace())
    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise UsageError(f"--scheduler {scheduler}: cannot connect ({e})") from None
        n = len(client.scheduler_info().get("workers", {}))
        return Cluster(client, None, f"Dask cluster at {scheduler}", n)
    n = workers or os.cpu_count() or 1
    # A terminal's Ctrl-C goes to the whole process group, the worker processes too: each would
    # die of KeyboardInterrupt and print its traceback over the clean message. The workers are
    # started with SIGINT ignored (a disposition they inherit, and Python keeps), so that only
    # this process hears it and stops them itself.
    sigint = signal.signal(signal.SIGINT, signal.SIG_IGN) if threading.current_thread() is threading.main_thread() else None
    try:
        local = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                             dashboard_address=None, silence_logs=logging.ERROR,
                             # Its HTTP server (health, metrics) on a free port of 127.0.0.1, not 8787.
                             scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
    finally:
        if sigint is not None:
            signal.signal(signal.SIGINT, sigint)
    return Cluster(Client(local), local, f"local Dask cluster, {n} worker process{'es' if n > 1 else ''} on 127.0.0.1", n)


@dataclass
class Progress:
    """tqdm's bar (runs, runs/s, time left), or nothing with --no-progress."""

    total: int
    enabled: bool
    bar: Any = None

    def __post_init__(self) -> None:
        if self.enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, unit="run", desc="study", dynamic_ncols=True, smoothing=0.1,
                            mininterval=0.5)

    def add(self, n: int) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def read_fmus(fmu_dir: Path) -> dict[str, bytes]:
    out: dict[str, bytes] = {}
    for name in FMU_FILES:
        p = fmu_dir / name
        if not p.exists():
            raise UsageError(f"--fmu-dir {fmu_dir}: no {name} (build the FMUs with `cargo xtask fmus`)")
        check_fmu("--fmu-dir", p)
        out[name] = p.read_bytes()
    return out


def execute(plan: Plan, out: Path, todo: list[int], cluster: Cluster, fmus: dict[str, bytes], progress: bool,
            on_chunk: Callable[[int], None] | None = None) -> float:
    """Run the chunks in `todo`, writing each as it completes; returns the seconds it took."""
    from distributed import as_completed

    ship = FmuShipment(fmus)
    cluster.client.register_plugin(ship, name=ship.name)
    n_runs = sum(len(plan.chunk_runs(i)) for i in todo)
    bar = Progress(n_runs, progress)
    t0 = time.perf_counter()
    futures = {}
    try:
        for i in todo:
            runs = [plan.run_dict(r) for r in plan.chunk_runs(i)]
            f = cluster.client.submit(chunk_task, ship.name, plan.engine, runs, plan.spec.wants_hf,
                                      key=f"heli2dof-{plan.key}-{i}", retries=2, pure=False)
            futures[f.key] = (i, f)
        for f in as_completed([f for _, f in futures.values()]):
            i, _ = futures[f.key]
            try:
                rows = f.result()
            except Exception as e:  # the task's own exception, raised again here by Dask
                raise ChunkFailed(f"chunk {i} failed on the cluster: {type(e).__name__}: {e}") from e
            write_part(out, i, chunk_table(plan, i, rows))
            bar.add(len(plan.chunk_runs(i)))
            if on_chunk is not None:
                on_chunk(i)
    finally:
        for _, f in futures.values():
            if not f.done():
                f.cancel()
        bar.close()
    return time.perf_counter() - t0

