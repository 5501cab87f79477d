"""Subcommands of the ``dyngrid`` command, one module each."""
