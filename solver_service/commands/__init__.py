"""CLI subcommands, one module each, discovered by :func:`solver_service.cli.build_parser`.

:class:`UserError` lives here, in the package the commands share, rather than in
:mod:`solver_service.cli`: the CLI imports the commands, so a command importing the CLI would
close an import circle.
"""


class UserError(Exception):
    """A problem with the user's input that is reported as one line, exit code 2."""
