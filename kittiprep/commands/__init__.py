"""The ``kittiprep`` subcommands, a few per module, each module with ``register(subparsers)``.

``register`` adds the parsers and sets ``func`` to a handler taking the parsed arguments and
returning an exit code; handlers build the typed configuration from the arguments.
"""

# Order shown in ``kittiprep --help``.
COMMAND_MODULES = (
    "kittiprep.commands.synth",  # synth, synth-mirror, selection-mirror
    "kittiprep.commands.inspect",
    "kittiprep.commands.stages",  # project, audit-occlusions, cache, verify-cache
)
