"""The team: Algorithm 2 of the paper, and what a robot needs to run it.

- ``team.team``: ``Robot``, ``Team``, ``TeamConfig`` (its ``gng`` a ``memory.GNGParams``, or
  ``memory`` another model's ``memory.MemorySpec``; ``feature`` what the memories learn),
  ``TeamObserver`` (what measurements plug into), the share measures, ``QueryAnswers``;
- ``team.strategies``: sharing strategies, which keyframes a robot sends each period and
  to which teammates (``random``, the paper's, is the default);
- ``team.messages``: keyframe messages and memory digests (plain data) and the in-process bus;
- ``team.links``: the link model between robots (``--comms``);
- ``team.sources``: where frames come from (a recorded dataset, the live simulation);
- ``team.view``: a run's topics for Foxglove (``FoxgloveView``), served live (``LiveServer``)
  or written to a file, and the shipped layout (``layout``);
- ``team.net``: robots as separate processes over zenoh.

The public names are exported here (each module imported when one of its names is first
used: :mod:`common.exports`)::

    from team import Team, TeamConfig
    team = Team(TeamConfig(team=(1, 2, 3), period=15, rounds=300)).run(dataset)
    print(team.share_percent, team.query(frames).answering_robot())

Above it, and never imported by it: ``team.experiments`` (runs, sweeps, observers that
measure, fits, statistics, plots, the report) and, on top, the command line
(``team.cli`` with ``team.commands``). Imports run one way:
cli -> commands -> experiments -> team -> {memory, sim} -> common.
"""

from common.exports import lazy_exports

_EXPORTS = {
    "QueryAnswers": "team", "Robot": "team", "Team": "team", "TeamConfig": "team",
    "TeamConfigError": "team", "TeamObserver": "team", "match_memories": "team", "query_memories": "team",
    "share_percent": "team", "source_name": "team", "team_memory": "team", "team_shares": "team",
    "DIGEST_EVERY": "strategies", "STRATEGIES": "strategies", "SharingStrategy": "strategies",
    "make_strategy": "strategies",
    "DEFAULT_STRATEGY": "messages", "KeyframeBus": "messages", "KeyframeMessage": "messages",
    "MemoryDigest": "messages",
    "CommsError": "links", "CommsSpec": "links", "LinkedBus": "links", "Places": "links",
    "parse_comms": "links",
    "DatasetSource": "sources", "LiveSource": "sources", "SourceError": "sources",
    "FoxgloveView": "view", "LiveServer": "view", "layout": "view",
}

__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
