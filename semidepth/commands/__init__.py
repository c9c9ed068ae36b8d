"""One module per ``semidepth`` subcommand; its ``register(subparsers)`` adds the parser and sets
``func``, the handler that builds the typed configuration from the arguments and returns the exit code."""

# Order shown in ``semidepth --help``.
COMMAND_MODULES = (
    "semidepth.commands.train",
    "semidepth.commands.evaluate",
    "semidepth.commands.export_gt",
    "semidepth.commands.predict",
)
