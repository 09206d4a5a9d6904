"""Command-line interface: ``replication <command> ...`` (also ``python -m replication``).

Every command module exposes ``register(subparsers)``, which adds its parser and sets
``func``. User errors (:class:`UserError`, :class:`~replication.config.ConfigError` and
:class:`~replication.data.DatasetError`) print one line ``replication: error: ...`` to stderr and
exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from .config import ConfigError
from .data import DatasetError

#: Modules that contribute subcommands, in help order.
COMMAND_MODULES = ["replication.commands.train", "replication.commands.compare",
                   "replication.commands.figures", "replication.commands.view"]


class UserError(Exception):
    """A problem with the user's input; reported as one line, exit status 2."""


class RunFailed(RuntimeError):
    """A computation could not finish (missing data, a failing notebook); one line, exit 1."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of usage + message
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        sys.exit(2)


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = _Parser(prog="replication", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"replication {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UserError, ConfigError, DatasetError) as exc:
        sys.stderr.write(f"replication: error: {exc}\n")
        return 2
    except RunFailed as exc:
        sys.stderr.write(f"replication: error: {exc}\n")
        return 1
    except KeyboardInterrupt:
        sys.stderr.write("replication: interrupted\n")
        return 130
    except BrokenPipeError:  # e.g. `replication compare --json | head`: stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
