"""``python -m delphis.deploy COMMAND``: the deploy commands alone, without the rest of the CLI.

The launcher starts its children this way: a process that is one module of a
fleet need not import the viewer, the planner tools or the experiment runner,
and a fleet of them starts in a fraction of the time. Errors behave as in
:mod:`delphis.cli`: one line on stderr, exit status 2.
"""

from __future__ import annotations

import sys

from delphis.cli import build_parser, run
from delphis.deploy import commands


def main(argv: list[str] | None = None) -> int:
    parser = build_parser(["delphis.deploy.commands"], prog="python -m delphis.deploy",
                          description=commands.__doc__.splitlines()[0])
    return run(parser, argv)


if __name__ == "__main__":
    sys.exit(main())
