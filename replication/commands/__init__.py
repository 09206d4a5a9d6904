"""Subcommands of the ``replication`` CLI, one module each (see :mod:`replication.cli`)."""
