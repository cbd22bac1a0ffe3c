"""A run that stops early keeps what finished: partial sweeps equal the complete run's where
they finished, a stopped ``reproduce`` still has its exact diagnostics and finished analyses,
and the report folder holds whole files of one run only."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Generator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from psrverify import report
from psrverify.errors import InvalidArgument
from psrverify.executor import InProcessExecutor, JobFailed
from psrverify.experiments import reproduce as reproduce_module
from psrverify.experiments import run_reproduce
from psrverify.experiments.setup import prepare, trial_seeds
from psrverify.experiments.stopping import Stopped, Terminated, sigterm_as_interrupt, stop_workers
from psrverify.experiments.sweeps import CONTROLS, _settings, run_sweeps, sweep_jobs, unstarted_sweeps
from psrverify.pipeline import quick_reproduce_spec
from psrverify.report.json import trial_summary_json
from psrverify.schemas import validate
from psrverify.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
SEED = 3


@pytest.fixture(scope="module")
def setup() -> Any:
    return prepare(quick_reproduce_spec(load_spec(ROOT / "specs/examples/tiny-maze.yaml")))


@pytest.fixture(scope="module")
def full(setup: Any) -> Any:
    return run_sweeps(setup, seed=SEED)


class StopAfter:
    """Runs jobs in this process and raises ``exc`` once ``count`` results have been yielded."""

    workers = 1

    def __init__(self, count: int, exc: BaseException) -> None:
        self.count, self.exc = count, exc

    def stream(self, fn: Callable[[Any, Any], Any], setup: Any, jobs: Sequence[Any]) -> Generator[tuple[int, Any], None, None]:
        inner = InProcessExecutor().stream(fn, setup, jobs)
        for _ in range(self.count):
            yield next(inner)
        raise self.exc


def summaries(sweeps: Any) -> dict[str, tuple[float, ...] | None]:
    """Every setting's per-trial means, by name (None: absent)."""
    out: dict[str, tuple[float, ...] | None] = {}
    for key in ("target_q_learning", "core_test_projection", "random", "pbvi"):
        value = getattr(sweeps, key)
        out[key] = None if value is None else value.trial_means
    for p in (*sweeps.generations, *sweeps.population):
        out[f"P={p.population} G={p.generations}"] = p.result.trial_means
    for name, value in (*sweeps.variants, *sweeps.controls):
        out[name] = value.trial_means
    return out


# ------------------------------------------------------------------ sweeps
def test_jobs_run_setting_by_setting_with_the_seeds_of_their_trial(setup: Any) -> None:
    jobs = sweep_jobs(setup, SEED)
    trials = setup.experiment.trials
    slots = 1 + len(_settings(setup)) + len(CONTROLS)
    assert len(jobs) == trials * slots and [j.index for j in jobs] == list(range(len(jobs)))
    seeds = [(train, evaluate.spawn(slots)) for train, evaluate in (t.spawn(2) for t in trial_seeds(SEED, trials))]
    for slot in range(slots):
        group = jobs[slot * trials:(slot + 1) * trials]
        assert [j.trial for j in group] == list(range(trials))
        assert len({(j.kind, j.population, j.generations, j.fitness, j.control) for j in group}) == 1
        for j in group:  # the seeds each (trial, setting) had before the jobs were reordered
            train, evaluate = seeds[j.trial]
            assert j.train.spawn_key == train.spawn_key
            assert j.evaluate.spawn_key == evaluate[slot].spawn_key


@pytest.mark.parametrize("count", [0, 1, 2, 5, 17])
def test_interrupted_sweeps_keep_exactly_the_finished_settings(setup: Any, full: Any, count: int) -> None:
    partial = run_sweeps(setup, seed=SEED, executor=StopAfter(count, KeyboardInterrupt()), keep_partial=True)
    assert partial.stopped == Stopped("interrupted", "interrupted (Ctrl-C)", "the sweeps")
    assert not partial.complete and full.complete
    trials = setup.experiment.trials
    assert len(partial.finished) == count // trials  # setting by setting, every trial of each
    assert list(partial.finished) == list(full.finished[: count // trials])
    assert len(partial.finished) + len(partial.missing) == len(full.finished)
    if count % trials:
        assert partial.missing[0].endswith(f": {count % trials} of {trials} trials")
    got, want = summaries(partial), summaries(full)
    for name, value in got.items():
        assert value is None or value == want[name], name  # the same numbers as the complete run
    assert sum(v is not None for v in got.values()) >= len(partial.finished)
    assert partial.references_complete == (count >= trials)
    assert partial.generations_complete == (len(partial.generations) == len(full.generations))
    assert partial.population_complete == (len(partial.population) == len(full.population))
    if count <= 5:  # Fig. 4 needs the settings in slots 1 and 2, Fig. 5 those in slots 3 and 2
        assert not partial.generations_complete and not partial.population_complete
    assert partial.mdp_expected_return == full.mdp_expected_return


def test_without_keep_partial_the_interrupt_propagates(setup: Any) -> None:
    with pytest.raises(KeyboardInterrupt):
        run_sweeps(setup, seed=SEED, executor=StopAfter(2, KeyboardInterrupt()))


def test_a_failed_job_is_a_failed_stop_with_its_traceback(setup: Any) -> None:
    jobs = sweep_jobs(setup, SEED)
    try:
        raise ZeroDivisionError("in the worker")
    except ZeroDivisionError:
        import traceback

        failure = JobFailed(3, jobs[3], "ZeroDivisionError: in the worker", traceback.format_exc())
    partial = run_sweeps(setup, seed=SEED, executor=StopAfter(3, failure), keep_partial=True)
    assert partial.stopped is not None and partial.stopped.reason == "failed"
    assert partial.stopped.message == f"sweep job 3 ({jobs[3]!r}) failed: ZeroDivisionError: in the worker"
    assert "\n" not in partial.stopped.message and "ZeroDivisionError" in partial.stopped.traceback
    assert partial.references_complete and len(partial.finished) == 1


def test_unstarted_sweeps_name_every_setting_as_missing(setup: Any, full: Any) -> None:
    empty = unstarted_sweeps(setup)
    assert empty.finished == () and len(empty.missing) == len(full.finished)
    assert all(name.endswith(": 0 of 2 trials") for name in empty.missing)
    assert empty.target_q_learning is None and empty.mdp_expected_return is None and np.isnan(empty.decision_ms)


# ------------------------------------------------------------------ stops
def test_stopped_of_each_kind_of_stop() -> None:
    assert Stopped.of(Terminated(), during="x").reason == "terminated"
    assert Stopped.of(KeyboardInterrupt(), during="x") == Stopped("interrupted", "interrupted (Ctrl-C)", "x")
    with pytest.raises(InvalidArgument, match="got ValueError"):
        Stopped.of(ValueError("no"), during="x")
    with pytest.raises(InvalidArgument, match="reason must be one of"):
        Stopped("crashed", "m", "x")


def _report_handler(queue: Any) -> None:
    queue.put(signal.getsignal(signal.SIGTERM) == signal.SIG_DFL)


def test_sigterm_raises_terminated_here_and_kills_forked_workers_as_usual() -> None:
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Terminated):
        with sigterm_as_interrupt():
            if "fork" in multiprocessing.get_all_start_methods():
                ctx = multiprocessing.get_context("fork")
                queue = ctx.Queue()
                child = ctx.Process(target=_report_handler, args=(queue,))
                child.start()
                child.join(30)
                assert queue.get(timeout=5) is True  # the child has SIGTERM's default action
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler raises at once
            pytest.fail("SIGTERM did not raise Terminated")
    assert signal.getsignal(signal.SIGTERM) is before


def _sleep() -> None:
    time.sleep(60)


def test_stop_workers_ends_left_over_workers_only() -> None:
    ctx = multiprocessing.get_context()
    worker = ctx.Process(target=_sleep, name="psrverify-worker-9", daemon=True)
    other = ctx.Process(target=_sleep, name="someone-else", daemon=True)
    worker.start()
    other.start()
    try:
        assert stop_workers() == 1
        assert not worker.is_alive() and other.is_alive()
    finally:
        other.kill()
        other.join()


# ------------------------------------------------------------------ reproduce
def test_reproduce_stopped_in_the_analyses_keeps_what_finished(setup: Any, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    calls = []
    original = reproduce_module.similarity_by_state

    def second_call_interrupted(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return original(*args, **kwargs)

    monkeypatch.setattr(reproduce_module, "similarity_by_state", second_call_interrupted)
    result = run_reproduce(None, setup=setup, seed=SEED, keep_partial=True)
    assert result.partial and result.stopped is not None
    assert result.stopped.during.startswith("the analyses") and result.stopped.reason == "interrupted"
    assert [v for v, _, _ in result.by_variant] == [setup.genetic.fitness] and result.start is not None
    assert result.probabilities and result.discriminability  # exact, computed first
    assert result.sweeps.finished == () and result.sweeps.stopped is result.stopped
    assert "discriminability bounds" in result.finished
    assert any(name.startswith("references") for name in result.missing)
    assert result.claims  # the claims the finished parts allow
    out = tmp_path / "r"
    report.write_reproduce_folder(out, result, command="c")
    names = {p.name for p in out.iterdir()}
    assert names == {"report.md", "results.json", "simi.dat", f"simi_{setup.genetic.fitness}.dat",
                     "fig3_similarity.png", "fig3_similarity.pdf", "fig3_similarity.svg"}
    data = json.loads((out / "results.json").read_text())
    assert data["partial"] is True and data["provenance"]["partial"] is True
    assert data["stopped"]["reason"] == "interrupted" and data["missing"] == list(result.missing)
    validate("reproduce", data)  # a partial results.json is still a reproduce document
    markdown = (out / "report.md").read_text()
    assert "## Partial run" in markdown and "Stopped during the analyses" in markdown
    monkeypatch.setattr(reproduce_module, "similarity_by_state", second_call_interrupted)
    calls.clear()
    with pytest.raises(KeyboardInterrupt):
        run_reproduce(None, setup=setup, seed=SEED)


def test_a_partial_folder_replaces_an_earlier_runs_files(setup: Any, tmp_path: Path) -> None:
    out = tmp_path / "r"
    complete = run_reproduce(None, setup=setup, seed=SEED, executor=InProcessExecutor())
    report.write_reproduce_folder(out, complete, command="c", arguments=["reproduce", "x.yaml"])
    validate("reproduce", first := json.loads((out / "results.json").read_text()))
    assert first["command"] == ["reproduce", "x.yaml"] and first["schema_version"] == "psrverify-reproduce/1"
    (out / "notes.txt").write_text("mine")
    assert (out / "popcons.dat").exists() and (out / "fig5_population.svg").exists()
    stopped = run_reproduce(None, setup=setup, seed=SEED, executor=StopAfter(4, KeyboardInterrupt()), keep_partial=True)
    report.write_reproduce_folder(out, stopped, command="c")
    names = {p.name for p in out.iterdir()}
    assert "popcons.dat" not in names and "fig4_generations.png" not in names and "fig5_population.svg" not in names
    assert {"notes.txt", "report.md", "results.json", "simi.dat", "fig3_similarity.png"} <= names
    data = json.loads((out / "results.json").read_text())
    assert data["partial"] is True and len(data["sweeps"]["generations"]) == 1  # G=1 finished, G=3 not
    validate("reproduce", data)
    assert data["sweeps"]["generations"][0]["result"] == trial_summary_json(complete.sweeps.generations[0].result)
    assert (out / "notes.txt").read_text() == "mine"


def test_an_interrupt_while_drawing_the_figures_still_writes_the_numbers(
    setup: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    stopped = run_reproduce(None, setup=setup, seed=SEED, executor=StopAfter(4, KeyboardInterrupt()), keep_partial=True)

    def drawing_interrupted(result: Any) -> dict[str, bytes]:
        raise KeyboardInterrupt

    monkeypatch.setattr(report.folders, "reproduce_figures", drawing_interrupted)
    out = tmp_path / "r"
    with pytest.raises(KeyboardInterrupt):
        report.write_reproduce_folder(out, stopped, command="c")
    names = {p.name for p in out.iterdir()}
    assert "results.json" in names and "report.md" in names and not any(n.endswith((".png", ".svg")) for n in names)
    assert "![" not in (out / "report.md").read_text()  # it links no figure that was not written
    assert json.loads((out / "results.json").read_text())["partial"] is True
