"""One shape for the studies: a grid of runs, its numbers, its report, its figures.

A study (``robot-team strategies``: :mod:`team.experiments.compare`; ``links``:
:mod:`team.experiments.links_study`; ``memories``: :mod:`team.experiments.memories`) is a
:class:`Study`: what it checks before any work (``validate``), the runs it needs on which
datasets, by stage (``plan``, which records or reuses its datasets), the numbers it draws
from the finished runs (``numbers``), and the files it writes from those numbers (its
tables, documents, report and figures). :func:`run_study` does the steps every study
shares, once: check, prepare ``--out`` (new, or an earlier output of the same command:
resumed), run each stage through :func:`team.experiments.engine.run_groups` (a run already
complete is not redone), compute the numbers, write every file atomically and
``timings.json`` (wall-clock seconds of each stage).

The paper's reproduction (:mod:`team.experiments.reproduce`) stays apart: it records its
datasets on the same pool of workers as its runs, sends every stage's runs to that pool at
once and times each stage by its runs' CPU seconds, and its report writes its own tables,
summary and figures (:func:`team.experiments.report.write_report`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from common.files import write_csv, write_json, write_text
from team.experiments.engine import engine_or_local
from team.experiments.engine import run_groups
from team.experiments.sweep import prepare_out


@dataclass
class Plan:
    """A study's runs: ``stages`` {name: [(dataset, [RunSpec])]}, run one stage after
    another in this order (each its own progress bar, named by the stage, and its own entry
    in ``timings.json``); ``timings``: seconds already spent (recording datasets), written
    first."""
    stages: dict
    timings: dict = field(default_factory=dict)

    def specs(self, stage: str) -> list:
        """The stage's runs, group after group, in the order planned."""
        return [spec for _, specs in self.stages[stage] for spec in specs]


class Study:
    """What makes a study; :func:`run_study` runs one. Subclasses set ``command`` (the
    command whose output ``--out`` holds) and implement ``plan`` and ``numbers``, and the
    files they write: ``tables`` (CSVs), ``documents`` (JSON), ``report`` (the markdown
    text, as ``report_name``) and ``figures``."""

    command: str = ""
    report_name: str = "report.md"
    #: ``timings.json``: the seconds of each stage (None: the study writes none).
    timings_name: str | None = "timings.json"

    def validate(self) -> None:
        """Refuse bad settings (a :class:`team.experiments.sweep.SweepError`) before any work."""

    def plan(self, out: Path, progress: bool) -> Plan:
        """Every run, by stage, on its datasets (recorded here in ``out``, or reused)."""
        raise NotImplementedError

    def numbers(self, out: Path, plan: Plan, results: dict) -> dict:
        """The study's numbers from its finished runs (``results`` by run name)."""
        raise NotImplementedError

    def tables(self, numbers: dict) -> dict:
        """{file name: (columns, rows)}: the CSVs."""
        return {}

    def documents(self, numbers: dict) -> dict:
        """{file name: JSON-able document}: written as :func:`common.files.write_json` does."""
        return {}

    def report(self, numbers: dict) -> str:
        """The report's markdown."""
        raise NotImplementedError

    def figures(self, out: Path, numbers: dict) -> list:
        """Draw the figures into ``out`` (atomically); their paths."""
        return []


def run_study(study: Study, out: Path, jobs: int = 2, progress: bool = True, engine=None) -> Path:
    """Run (or resume) ``study`` into ``out`` and write its files; returns ``out``.

    ``engine``: where the runs go, an engine of :mod:`team.experiments.engine` (None: a
    ``LocalEngine`` of ``jobs`` processes), started here, after the settings are checked and
    before ``out`` is touched, so that an unreachable scheduler fails at once; every stage
    runs on it (:func:`team.experiments.engine.run_groups`), and its workers are closed
    once the runs are done, before the figures (an engine starts again on its next use)."""
    study.validate()
    with engine_or_local(engine, jobs) as engine:
        engine.start()
        out = prepare_out(Path(out), study.command)
        plan = study.plan(out, progress)
        timings = dict(plan.timings)
        results = {}
        for stage, groups in plan.stages.items():
            start = time.perf_counter()
            results.update(run_groups(out, groups, progress=progress, desc=stage, engine=engine))
            timings[stage] = time.perf_counter() - start
        engine.close()
    numbers = study.numbers(out, plan, results)
    study.figures(out, numbers)
    for name, (columns, rows) in study.tables(numbers).items():
        write_csv(out / name, columns, rows)
    for name, doc in study.documents(numbers).items():
        write_json(out / name, doc)
    write_text(out / study.report_name, study.report(numbers))
    if study.timings_name is not None:
        write_json(out / study.timings_name, {k: round(v, 2) for k, v in timings.items()}, sort_keys=False)
    return out


__all__ = ["Plan", "Study", "run_study"]
