"""Subcommands of the ``lightcrew`` command line, one module each."""
