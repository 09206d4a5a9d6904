"""Command-line interface: ``replication <command> ...`` (also ``python -m replication``).

Every command module of this folder exposes ``register(subparsers)``, which adds its parser and
sets ``func``; a command imports its implementation only when it runs, so ``--help`` stays
fast. User errors (:class:`~replication.errors.UserError` and its subclasses ``ConfigError``,
``DatasetError``, ``OutputExistsError``) print one line ``replication: error: ...`` to stderr and
exit with status 2; :class:`~replication.errors.RunFailed` exits with 1.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from .. import __version__
from ..errors import RunFailed, UserError

#: Modules that contribute subcommands, in help order.
COMMAND_MODULES = ["replication.cli.train", "replication.cli.compare",
                   "replication.cli.figures", "replication.cli.view"]


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of usage + message
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        sys.exit(2)


def build_parser() -> argparse.ArgumentParser:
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
    except UserError as exc:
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
