"""tv_bringup: the ``tv`` command, its subcommands and the graph launcher."""
