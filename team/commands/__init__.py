"""The commands of ``robot-team``, one module per group; ``team.cli`` imports each.

- ``options``: argument types and the options several commands share;
- ``data``: ``dataset``, ``verify``;
- ``learn``: ``learn``, ``live``, ``rerun``;
- ``experiments``: ``sweep``, ``reproduce``, ``demo``;
- ``query``: ``query`` (ask a finished run's memories about an image or a dataset).
"""
