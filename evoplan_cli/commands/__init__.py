"""The commands of the `evoplan` command line, one module per command (LeRobot's scripts split).

Each command loads its input (recipe, model, registry), builds the :class:`~evoplan_cli.cell.Cell`,
calls the library and writes its output folder: the folder is chosen in one place per command (its
``--out``, else the command's default). Each returns what the CLI prints: a JSON-ready dict and the
terminal text. :mod:`evoplan_cli.cli` parses the options and calls these; no library module imports
this package. Nothing is imported here, so that each command loads only what it needs.
"""
