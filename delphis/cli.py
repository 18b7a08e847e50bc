"""The ``delphis`` command line.

Each package contributes its sub-commands through a module with a
``register(subparsers)`` function listed in ``COMMAND_MODULES``; every command
returns an exit code. Deliberate errors (:class:`delphis.errors.DelphisError`)
print one line on stderr and exit 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from delphis import __version__, build_info
from delphis.errors import DelphisError

COMMAND_MODULES = [
    "delphis.viewer.commands",
    "delphis.plan.commands",
    "delphis.comms.commands",
    "delphis.sim.commands",
    "delphis.experiments.commands",
    "delphis.deploy.commands",
]


def build_parser(modules=COMMAND_MODULES, prog: str = "delphis",
                 description: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description=description or __doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"delphis {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in modules:
        importlib.import_module(module).register(sub)
    return parser


def run(parser: argparse.ArgumentParser, argv: list[str] | None = None) -> int:
    """Parse and run one command; deliberate errors become one line on stderr and exit 2."""
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except DelphisError as exc:
        print(f"delphis: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("delphis: interrupted", file=sys.stderr)
        return 130


def main(argv: list[str] | None = None) -> int:
    stale = build_info.mismatched()
    if stale:
        print(f"delphis: warning: compiled modules do not match their edited sources ({', '.join(stale)}); "
              "the old compiled code runs. Rebuild with ./scripts/setup-venv.sh, or set "
              "DELPHIS_PURE_PYTHON=1 to run the sources.", file=sys.stderr)
    return run(build_parser(), argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
