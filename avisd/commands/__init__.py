"""avisd's subcommands, one module each, discovered by avisd/cli.py with pkgutil.

Rules: a module here defines `register(subparsers) -> None`, which adds its parser and
`set_defaults(func=...)`; func(args) -> int is the exit code (0 ok, 2 bad input such as a config error).
Streams add commands by adding a module, never by editing cli.py.
"""
