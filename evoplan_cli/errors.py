"""Errors that the command line turns into exit codes (DESIGN.md command-line contract)."""


class InputError(Exception):
    """Bad usage or bad input: a recipe, plant file, FMU or checkpoint that cannot be used.

    The CLI prints ``str(error)`` as one line and exits with code 2. The message must name the
    offending field or file.
    """
