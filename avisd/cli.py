"""The `avisd` command line: discovers subcommands in avisd/commands/ (pkgutil) and runs one.

Rules:
- Each module in avisd.commands defines `register(subparsers)`; its parser's func(args) returns the exit code.
- Bad input (a config error, a bad scenario) is one line on stderr and exit 2, never a traceback;
  argparse usage errors are exit 2 as well. Ctrl-C outside the daemon's own handling is exit 130.
- A command module that fails to import is reported on stderr and skipped, so one broken command
  never takes the others down (tests/test_imports.py imports every module, so it still fails CI).
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence

import avisd
import avisd.commands
from avisd.config import ConfigError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="avisd", description="Control daemon for the AVIS-II pipe-climbing robot."
    )
    parser.add_argument("--version", action="version", version=f"avisd {avisd.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for info in sorted(pkgutil.iter_modules(avisd.commands.__path__), key=lambda m: m.name):
        name = f"avisd.commands.{info.name}"
        try:
            module = importlib.import_module(name)
        except Exception as exc:  # one broken command must not take the CLI down
            print(f"avisd: skipping command module {name}: {type(exc).__name__}: {exc}", file=sys.stderr)
            continue
        register = getattr(module, "register", None)
        if callable(register):
            register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ConfigError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("avisd: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
