"""The experiments on top of the algorithm; the algorithm (``team.team``) never imports them.

- ``runner``: one team run into a run directory (memories, ``result.json``, figures);
  ``rundir``: the run of the Python API (``run``) and a run directory read back, the one
  reader of run directories (``open_run``, a ``Run``; ``complete_result``);
- ``observers``: what is measured while a team learns (share trace, composition, flows of
  foreign nodes, message log, bandwidth), as observers of the team;
- ``queries``, ``baselines``: held-out queries and what they measure; the no-sharing and
  central baselines;
- ``sweep``: run specs, the resumable parallel runner, the CSV tables; ``engine``: where the
  runs go (``LocalEngine``, this machine's pool, or ``DaskEngine``, a dask.distributed cluster);
- ``study``: the one shape of a study (a grid of runs, its numbers, its report, its
  figures: ``Study``, ``Plan``) and its driver (``run_study``); ``compare``: the strategies
  study; ``links_study``: the links study; ``memories``: the memories study;
  ``reproduce``: the paper's section 4 (and the demo at a small scale);
- ``answer``: a finished run's memories read back and asked about images or a dataset
  (``robot-team query``);
- ``report`` (its files; the numbers in ``report_numbers``, the words in
  ``report_sections``), ``worth``, ``worth_figures``, ``fits``, ``stats``, ``plots``,
  ``figures``: the analysis and its pictures;
- ``wording``: the rules of every verdict the reports write (a minimum of samples, an
  interval that excludes 0, the measure's resolution), in one place;
- ``view``: the observer that feeds ``team.view.FoxgloveView`` from a learning team (the live
  view) and the replay of a finished run into an MCAP file; ``export``: datasets and runs as
  MCAP files and ROS 2 bags.

The public names are exported here, each module imported when one of its names is first
used (:mod:`common.exports`).
"""

from common.exports import lazy_exports

_EXPORTS = {
    "Run": "rundir", "complete_result": "rundir", "open_run": "rundir", "run": "rundir",
    "RunOptions": "runner", "run_team": "runner",
    "Bandwidth": "observers", "CompositionTrace": "observers", "ForeignFlows": "observers",
    "MessageLog": "observers", "ShareTrace": "observers",
    "QuerySet": "queries", "QueryTrace": "queries",
    "CentralMemory": "baselines", "NoSharing": "baselines",
    "RunSpec": "sweep", "SweepError": "sweep", "grid_specs": "sweep", "run_specs": "engine",
    "write_tables": "sweep",
    "DaskEngine": "engine", "EngineError": "engine", "LocalEngine": "engine", "make_engine": "engine",
    "Plan": "study", "Study": "study", "run_study": "study",
    "Scale": "reproduce",
    "CompareScale": "compare", "compare_strategies": "compare",
    "LinksScale": "links_study",
    "AnswerError": "answer", "RunMemories": "answer", "answer_dataset": "answer", "answer_image": "answer",
    "read_image": "answer",
    "fit_curves": "fits", "rank_fits": "fits",
    "bootstrap_spearman_ci": "stats", "mean_ci": "stats", "spearman": "stats",
    "export_ros2": "export", "export_run": "export",
}

__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

# Not listed: the functions named as their module (``reproduce.reproduce``,
# ``links_study.links_study``, ``export.export``): once the module is imported the
# package's attribute is the module, so they are reached through it.
