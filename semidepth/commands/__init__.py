"""One module per ``semidepth`` subcommand, each with ``register(subparsers)``.

A module's ``register`` adds its parser and sets ``func`` to a handler taking the parsed
arguments and returning an exit code. Handlers build the typed configuration from the
arguments; nothing else does. ``evaluate`` and ``predict`` join by adding their modules
here.
"""

# Order shown in ``semidepth --help``.
COMMAND_MODULES = (
    "semidepth.commands.train",
    "semidepth.commands.evaluate",
    "semidepth.commands.export_gt",
    "semidepth.commands.predict",
)
