"""The commands of ``robot-team``, one module per group; ``team.cli`` imports the one that
defines the command it runs (``team.cli.COMMANDS``), every one for ``--help``.

- ``options``: argument types and the options several commands share;
- ``data``: ``dataset``, ``verify``, ``import``, ``export``;
- ``learn``: ``learn``, ``live``, ``rerun``;
- ``experiments``: ``sweep``, ``reproduce``, ``strategies``, ``memories``, ``demo``;
- ``query``: ``query`` (ask a finished run's memories about an image or a dataset);
- ``links``: ``links`` (the links study);
- ``net``: ``net``, ``robot``, ``certs`` (robots as zenoh processes).
"""
