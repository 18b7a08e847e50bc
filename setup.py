"""Build hook: compile the simulator's hot modules with mypyc (optional speed-ups).

The modules listed in ``delphis/_compiled.py`` (``COMPILED``) are
ordinary, fully typed Python; mypyc turns them into C extensions that run the
same code about 1.5 times as fast. Everything else about the package is in
pyproject.toml.

The compiled build is optional, like the C speed-ups of many Python packages:

- ``DELPHIS_PURE_PYTHON=1`` installs the pure-Python package;
- when there is no working C compiler the build says so and installs the
  pure-Python package instead of failing.

Either way the behaviour is identical (tests/test_compiled_build.py runs missions
under both and compares them); only the speed differs. ``python -m delphis.build_info`` says which one is installed.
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
    """Build the extensions, or none of them: on any failure, install pure Python.

    All or nothing, because mypyc's per-module files load one shared library: a module
    compiled without it would fail to import, where its source would have run.
    """

    failed = False

    def run(self) -> None:
        try:
            super().run()
        except Exception as exc:  # noqa: BLE001 - any compiler failure means "install pure Python"
            self._fallback(exc)

    def build_extension(self, ext) -> None:
        if self.failed:
            return
        try:
            super().build_extension(ext)
        except Exception as exc:  # noqa: BLE001
            self._fallback(exc)

    def copy_extensions_to_source(self) -> None:
        if not self.failed:
            super().copy_extensions_to_source()

    def _fallback(self, exc: Exception) -> None:
        if not self.failed:
            sys.stderr.write(f"delphis: could not compile the simulator speed-ups ({exc}); installing "
                             "pure Python (identical behaviour, about two thirds of the speed)\n")
        self.failed = True
        for ext in self.extensions:
            for path in (Path(self.get_ext_fullpath(ext.name)), HERE / self.get_ext_filename(ext.name)):
                path.unlink(missing_ok=True)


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
