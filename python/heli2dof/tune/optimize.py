"""The optimisation: Optuna's sampler asks for a batch of candidates, the batch's runs go to the
Dask cluster as one task per candidate, and the results are told back in trial order.

- Storage is Optuna's journal file (`optuna.log` in the output folder), one study per law: every
  told trial is on disk at once, so an interrupted tuning resumes with `--resume`. Trials asked but not told when
  it stopped are evaluated first (their values are in the journal), then the loop goes on.
- The sampler is seeded afresh for every batch from the spec's seed and the batch's first trial
  number: what it asks depends only on the journal's content, so the same seed gives the same
  trials whether or not the run was interrupted on the way.
"""

from __future__ import annotations

import logging
import math
import signal
import threading
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from ..study.execute import Cluster, FmuShipment, chunk_task
from .spec import TuneSpec
from .trials import Score, candidate_runs, plant_samples, score

JOURNAL = "optuna.log"


@contextmanager
def whole() -> Iterator[None]:
    """Ctrl-C and SIGTERM wait until the block is done: asking a batch and telling it are whole
    in the journal, so that an interrupted tuning leaves either told trials or a batch asked in
    full, which --resume evaluates as it would have been."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    old = {sig: signal.signal(sig, lambda n, _f: got.append(n)) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    if got:
        raise KeyboardInterrupt


def _quiet() -> None:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    logging.getLogger("optuna").setLevel(logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)


def distributions(spec: TuneSpec) -> dict[str, Any]:
    from optuna.distributions import CategoricalDistribution, FloatDistribution

    return {p.name: CategoricalDistribution([False, True]) if p.kind == "bool" else
            FloatDistribution(p.low, p.high, log=p.log) for p in spec.params}


def constraints(trial: Any) -> list[float]:
    return list(trial.user_attrs.get("score", {}).get("constraints", [math.inf]))


def sampler_for(spec: TuneSpec, first_trial: int) -> Any:
    from optuna.samplers import NSGAIISampler, TPESampler

    seed = (spec.seed * 1_000_003 + first_trial) % (2**32)
    if spec.sampler == "nsga2":
        return NSGAIISampler(population_size=spec.population, seed=seed, constraints_func=constraints)
    return TPESampler(seed=seed, constraints_func=constraints, multivariate=True, n_startup_trials=min(spec.trials, 2 * spec.batch))


def open_study(spec: TuneSpec, out: Path, create: bool) -> Any:
    """This law's study in the journal: new, or (resuming) the one there; a resumed tuning whose
    interruption came before this law's study was made makes it now."""
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    _quiet()
    storage = JournalStorage(JournalFileBackend(str(out / JOURNAL)))
    if not create:
        try:
            return optuna.load_study(study_name=spec.study_name, storage=storage, sampler=sampler_for(spec, 0))
        except KeyError:
            pass
    study = optuna.create_study(study_name=spec.study_name, storage=storage, directions=["minimize", "minimize"],
                                sampler=sampler_for(spec, 0))
    study.set_metric_names(["tracking", "smoothness"])
    return study


def told_of(spec: TuneSpec, out: Path) -> int:
    """Trials of this law in the journal, 0 if there is none or it cannot be read (said plainly
    by the caller); it writes nothing."""
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    _quiet()
    try:
        study = optuna.load_study(study_name=spec.study_name, storage=JournalStorage(JournalFileBackend(str(out / JOURNAL))))
        return counts(study)[0]
    except Exception:  # noqa: BLE001 -- an interrupt handler: the count is a courtesy
        return 0


def counts(study: Any) -> tuple[int, list[Any]]:
    """Trials told, and those asked but never told (an interrupted batch), in trial order."""
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    done = sum(t.state in (TrialState.COMPLETE, TrialState.FAIL) for t in trials)
    pending = sorted((t for t in trials if t.state == TrialState.RUNNING), key=lambda t: t.number)
    return done, pending


@dataclass
class Progress:
    """tqdm's bar over trials, with the best feasible tracking so far; or nothing."""

    total: int
    done: int
    enabled: bool
    desc: str = "tune"
    bar: Any = None

    def __post_init__(self) -> None:
        if self.enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, initial=self.done, unit="trial", desc=self.desc, dynamic_ncols=True,
                            smoothing=0.1, mininterval=0.5)

    def add(self, n: int, best: float) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(f"best {best:.4g} %" if math.isfinite(best) else "no feasible trial yet",
                                     refresh=False)
            self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def score_tasks(cluster: Cluster, ship: FmuShipment, spec: TuneSpec, tasks: list[tuple[str, list[dict[str, Any]]]]
                ) -> list[Score]:
    """Each (key, runs) as one Dask task through the native engine; the scores in the tasks'
    order. If one fails or the tuning is interrupted, the unfinished tasks are cancelled."""
    futures = [cluster.client.submit(chunk_task, ship.name, "native", runs, spec.wants_hf, key=key, retries=2, pure=False)
               for key, runs in tasks]
    try:
        return [score(spec, f.result()) for f in futures]
    finally:
        for f in futures:
            if not f.done():
                f.cancel()


def evaluate(cluster: Cluster, ship: FmuShipment, spec: TuneSpec, key: str, batch: list[tuple[int, dict[str, Any]]],
             samples: np.ndarray) -> list[Score]:
    """The candidates' runs on the cluster, one task per candidate; scores in the batch's order."""
    return score_tasks(cluster, ship, spec, [(f"heli2dof-tune-{key}-{number}", candidate_runs(spec, values, samples))
                                             for number, values in batch])


def tell(study: Any, trial: Any, s: Score) -> None:
    # One attribute: every one is a locked append to the journal.
    trial.set_user_attr("score", {"constraints": list(s.constraints), "diverged": s.diverged,
                                  "worst_error_pct": s.worst_error, "worst_smoothness": s.worst_smoothness,
                                  "worst_saturated": s.worst_saturated, "worst_peak_V": s.worst_peak,
                                  "message": s.message})
    study.tell(trial, list(s.objectives))


def score_of(trial: Any) -> dict[str, Any]:
    return dict(trial.user_attrs.get("score", {}))


def best_tracking(study: Any) -> float:
    from optuna.trial import TrialState

    vals = [t.values[0] for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
            if all(c <= 0 for c in score_of(t).get("constraints", [1.0]))]
    return min(vals) if vals else math.inf


def optimize(spec: TuneSpec, study: Any, cluster: Cluster, fmus: dict[str, bytes], key: str, progress: bool,
             on_batch: Callable[[int], None] | None = None) -> tuple[int, float]:
    """Run trials until the budget is told; returns (trials run now, seconds)."""
    ship = FmuShipment(fmus)
    cluster.client.register_plugin(ship, name=ship.name)
    samples = plant_samples(spec)
    dists = distributions(spec)
    done, pending = counts(study)
    bar = Progress(spec.trials, done, progress, f"tune {spec.law}")
    t0 = time.perf_counter()
    ran = 0
    try:
        while done < spec.trials:
            if pending:
                # An interrupted batch: its trials were asked, and their values are in the journal.
                # Optuna has no public call that reopens an asked trial, but `Trial(study, id)` is
                # how `ask` makes one (optuna is pinned; tests/python/test_tune.py resumes one).
                from optuna.trial import Trial

                trials = [Trial(study, t._trial_id) for t in pending[: spec.trials - done]]
                batch = [(t.number, dict(t.params)) for t in pending[: len(trials)]]
                pending = pending[len(trials):]
            else:
                with whole():
                    first = len(study.get_trials(deepcopy=False))
                    study.sampler = sampler_for(spec, first)
                    trials = [study.ask(dists) for _ in range(min(spec.batch, spec.trials - done))]
                batch = [(t.number, dict(t.params)) for t in trials]
            scores = evaluate(cluster, ship, spec, key, batch, samples)
            with whole():
                for t, s in zip(trials, scores):
                    tell(study, t, s)
            done += len(trials)
            ran += len(trials)
            bar.add(len(trials), best_tracking(study))
            if on_batch is not None:
                on_batch(done)
    finally:
        bar.close()
    return ran, time.perf_counter() - t0


def reference_score(spec: TuneSpec, engine: Any) -> Score:
    """The base runs' own settings (the paper's gains on the preset), judged like a candidate."""
    values = {p.name: p.paper for p in spec.params}
    return score(spec, engine.run_chunk(candidate_runs(spec, values, plant_samples(spec)), spec.wants_hf))
