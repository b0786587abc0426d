"""One module per ``tv`` subcommand, each with ``add_arguments(parser)`` and ``main(args)``."""
