"""The ``rapolicy`` command line. Subcommands grow with the framework: one module per group of them."""

from __future__ import annotations

import argparse
import sys

from ..core.numbers import OneLineParser
from .online_commands import add_online_commands
from .policy_commands import add_policy_commands
from ..experiment.train_args import add_train_arguments, run_dir_name, train_config_from_args

USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError, KeyError, ConnectionError)


def build_parser() -> argparse.ArgumentParser:
    # Subparsers are of the parser's class: every subcommand's usage error is one line too.
    p = OneLineParser(prog="rapolicy", description="RAPolicy on Ray: tasks, demos, training.")
    sub = p.add_subparsers(dest="command", required=True)
    add_policy_commands(sub)
    add_online_commands(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:  # a usage error (one line, OneLineParser) or --help: its status, as the command's
        return e.code if isinstance(e.code, int) else 2
    try:
        args.func(args)
    except USER_ERRORS as e:
        # A user's mistake gets one clear line, not a traceback.
        print(f"rapolicy {args.command}: error: {e}", file=sys.stderr)
        return 2
    return 0


__all__ = ["USER_ERRORS", "add_train_arguments", "build_parser", "main", "run_dir_name", "train_config_from_args"]
