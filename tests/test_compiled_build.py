"""The optional mypyc build: same behaviour as the sources, and never silently out of date."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from delphis import build_info
from delphis._compiled import COMPILED

ROOT = Path(__file__).resolve().parents[1]

# Summaries and a full JSON Lines event log of a few missions, printed as one JSON document.
RUNS = r"""
import hashlib, io, json, sys
import delphis.sim.vehicle
from delphis.agent.events import EventLog
from delphis.sim.run import simulate
from delphis.sim.scenario import scenario_from_options
out = {"vehicle_module": delphis.sim.vehicle.__file__, "runs": []}
for vignette, auvs, comms, system, seed in [("mcm", 4, 0.3, "delphis", 0), ("mcm", 4, 0.3, "delphis", 1),
                                            ("pipeline", 3, 0.5, "delphis", 2), ("mcm", 3, 0.6, "stoplight", 0),
                                            ("mcm", 2, 0.2, "prediction-failure", 3)]:
    sc = scenario_from_options(vignette=vignette, auvs=auvs, comms=comms, system=system, seed=seed)
    summary = simulate(sc)
    summary.pop("wall_s")
    buf = io.StringIO()
    simulate(sc, log=EventLog(jsonl=buf))
    out["runs"].append({"summary": summary, "log_sha1": hashlib.sha1(buf.getvalue().encode()).hexdigest()})
json.dump(out, sys.stdout)
"""


def _run(pure: bool) -> dict:
    env = dict(os.environ)
    env.pop("DELPHIS_PURE_PYTHON", None)
    if pure:
        env["DELPHIS_PURE_PYTHON"] = "1"
    done = subprocess.run([sys.executable, "-c", RUNS], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_the_pure_python_switch_runs_the_sources_and_both_builds_behave_identically():
    pure = _run(pure=True)
    assert pure["vehicle_module"].endswith("vehicle.py")
    installed = _run(pure=False)
    assert installed["runs"] == pure["runs"]
    assert len({r["log_sha1"] for r in pure["runs"]}) == len(pure["runs"])  # five different missions


def test_a_build_is_all_or_nothing():
    got = build_info.builds()
    assert [b.name for b in got] == list(COMPILED)
    assert len({b.compiled for b in got}) == 1, build_info.summary()


def _fake_compiled_module(root: Path, package: str, source_age_s: float, compiled_age_s: float) -> None:
    import importlib.machinery
    pkg = root / package
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    source = pkg / "hot.py"
    source.write_text("X = 1\n")
    compiled = pkg / ("hot" + importlib.machinery.EXTENSION_SUFFIXES[0])
    compiled.write_bytes(b"")  # found, never loaded: module_build only looks
    now = time.time()
    os.utime(source, (now - source_age_s, now - source_age_s))
    os.utime(compiled, (now - compiled_age_s, now - compiled_age_s))


def test_a_compiled_module_older_than_its_source_in_a_source_tree_is_reported_stale(tmp_path, monkeypatch):
    _fake_compiled_module(tmp_path, "edited", source_age_s=0, compiled_age_s=10)
    _fake_compiled_module(tmp_path, "rebuilt", source_age_s=20, compiled_age_s=10)
    monkeypatch.syspath_prepend(str(tmp_path))
    edited = build_info.module_build("edited.hot")
    assert edited.compiled and edited.stale
    rebuilt = build_info.module_build("rebuilt.hot")
    assert rebuilt.compiled and not rebuilt.stale


def test_an_installed_package_is_never_stale_whatever_its_file_times(tmp_path, monkeypatch):
    # pip does not keep a wheel's file times, so an installed source may look newer than its build.
    site = tmp_path / "lib" / "site-packages"
    _fake_compiled_module(site, "wheelpkg", source_age_s=0, compiled_age_s=10)
    monkeypatch.syspath_prepend(str(site))
    got = build_info.module_build("wheelpkg.hot")
    assert got.compiled and not got.stale


def test_build_info_command_exits_zero_on_a_consistent_install():
    done = subprocess.run([sys.executable, "-m", "delphis.build_info"], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert build_info.summary() in done.stdout
