"""Build hook: compile the simulator's hot modules with mypyc (optional speed-ups).

The modules listed in ``delphis/_compiled.py`` (``COMPILED``) are
ordinary, fully typed Python; mypyc turns them into C extensions that run the
same code about twice as fast. Everything else about the package is in
pyproject.toml.

The compiled build is optional, like the C speed-ups of many Python packages:

- ``DELPHIS_PURE_PYTHON=1`` installs the pure-Python package;
- when there is no working C compiler the build says so and installs the
  pure-Python package instead of failing.

Either way the behaviour is identical (the test suite runs against both); only
the speed differs. ``python -m delphis.build_info`` says which one is installed.
"""

from __future__ import annotations

import ast
import importlib.machinery
import os
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_ext import build_ext

HERE = Path(__file__).resolve().parent


def compiled_modules() -> list[str]:
    # Read, not imported: importing the package would need its dependencies, absent while building.
    tree = ast.parse((HERE / "delphis" / "_compiled.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "COMPILED" for t in node.targets):
            return list(ast.literal_eval(node.value))
    raise RuntimeError("delphis/_compiled.py defines no COMPILED tuple")


class OptionalBuildExt(build_ext):
    """Build the extensions, but fall back to pure Python when they cannot be compiled."""

    def run(self) -> None:
        try:
            super().run()
        except Exception as exc:  # noqa: BLE001 - any compiler failure means "install pure Python"
            self._fallback(exc)

    def build_extension(self, ext) -> None:
        try:
            super().build_extension(ext)
        except Exception as exc:  # noqa: BLE001
            self._fallback(exc)

    def _fallback(self, exc: Exception) -> None:
        sys.stderr.write(f"delphis: could not compile the simulator speed-ups ({exc}); "
                         "installing pure Python (identical behaviour, about half the speed)\n")


def remove_stale_extensions() -> None:
    """Delete compiled modules an earlier in-place (editable) build left in the source tree.

    Python imports a compiled module in preference to its source, so one that is no longer
    built (or the helper library of an older module set) would shadow the code being
    installed. The build about to run writes the current ones afresh.
    """
    suffixes = tuple(importlib.machinery.EXTENSION_SUFFIXES)
    for path in [*HERE.glob("*__mypyc*"), *(HERE / "delphis").rglob("*")]:
        if path.is_file() and path.name.endswith(suffixes):
            path.unlink()


def ext_modules() -> list:
    if {"egg_info", "dist_info"} & set(sys.argv[1:]):
        return []  # a metadata-only step of the build: compiling waits for the real one
    remove_stale_extensions()
    if os.environ.get("DELPHIS_PURE_PYTHON", "") not in ("", "0"):
        return []
    try:
        from mypyc.build import mypycify
    except ImportError:
        sys.stderr.write("delphis: mypyc is not available; installing pure Python\n")
        return []
    paths = [str(Path(*name.split(".")).with_suffix(".py")) for name in compiled_modules()]
    # Imported modules that are not compiled are read for their types only; their own
    # typing is not this build's business.
    return mypycify(["--follow-imports=silent", "--ignore-missing-imports", *paths], opt_level="3")


setup(ext_modules=ext_modules(), cmdclass={"build_ext": OptionalBuildExt})
