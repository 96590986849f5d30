"""`avisd config check PATH | init PATH | reference`: validate, write defaults, print the reference.

Rules: check only validates (exit 0 "PATH: ok", exit 2 with the one-line error); init writes the defaults
with tomli-w and refuses to overwrite an existing file (exit 2); reference prints the commented reference
TOML that the repository's config.toml is generated from.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from avisd import config


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("config", help="check, initialise or print the configuration")
    sub = p.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    check = sub.add_parser("check", help="validate a config file (exit 0 ok, 2 with one line naming the key)")
    check.add_argument("path")
    check.set_defaults(func=_check)
    init = sub.add_parser("init", help="write the default configuration; refuses to overwrite")
    init.add_argument("path")
    init.set_defaults(func=_init)
    ref = sub.add_parser(
        "reference", help="print the commented reference config.toml (every key, unit, default)"
    )
    ref.set_defaults(func=_reference)


def _check(args: argparse.Namespace) -> int:
    config.load(args.path)  # ConfigError -> one line, exit 2 (cli.py)
    print(f"{args.path}: ok")
    return 0


def _init(args: argparse.Namespace) -> int:
    path = Path(args.path)
    text = config.defaults_toml()
    try:
        with path.open("x", encoding="utf-8") as fh:
            fh.write(text)
    except FileExistsError:
        print(f"{path}: already exists, refusing to overwrite", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"{path}: cannot write: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print(f"{path}: wrote the default configuration")
    return 0


def _reference(args: argparse.Namespace) -> int:
    sys.stdout.write(config.reference_toml())
    return 0
