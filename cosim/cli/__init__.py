"""The ``cosim`` command line, in parts that import one way only (no circles):

- :mod:`cosim.cli.options`: the options and exit codes every sub-command shares (scenario,
  ``--set``, the overrides they make); imports nothing of the CLI;
- :mod:`cosim.cli.runs`: ``run``, ``status``, ``plot`` and :func:`~cosim.cli.runs.run_and_report`
  (load, check, run, print), which ``cosim run --gui`` reuses;
- :mod:`cosim.cli.app`: the parser and :func:`~cosim.cli.app.main` (the ``cosim`` console
  script); it collects the sub-commands of :mod:`cosim.experiments.cli`, :mod:`cosim.gui.cli`
  and :mod:`cosim.ngsim.cli`, which import :mod:`cosim.cli.options` / :mod:`cosim.cli.runs`.

This package's ``__init__`` imports nothing, so importing any part never runs another's.
``python -m cosim.cli`` is the ``cosim`` command.
"""
