"""``python -m delphis.deploy COMMAND``: the deploy commands alone, without the rest of the CLI.

The launcher starts its children this way: a process that is one module of a
fleet need not import the viewer, the planner tools or the experiment runner,
and a fleet of them starts in a fraction of the time. Errors behave as in
:mod:`delphis.cli`: one line on stderr, exit status 2.
"""

from __future__ import annotations

import argparse
import sys

from delphis import __version__
from delphis.deploy import commands
from delphis.errors import DelphisError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m delphis.deploy", description=commands.__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"delphis {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    commands.register(sub)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except DelphisError as exc:
        print(f"delphis: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("delphis: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
