"""End to end: a fleet of real processes started with `delphis launch`, watched live in the browser."""

from __future__ import annotations

import itertools
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from viewerpage import open_viewer, screenshot

pytestmark = [pytest.mark.browser, pytest.mark.processes]

SCENARIO = Path(__file__).resolve().parents[1] / "data" / "deploy" / "mcm3.toml"
_ports = itertools.count()


def fresh_url() -> str:
    port = 41000 + (os.getpid() * 13 + next(_ports)) % 8000
    return f"udpm://239.255.76.67:{port}?ttl=0"


def delphis(*args: str) -> list[str]:
    return [sys.executable, "-m", "delphis.cli", *args]


def positions(page) -> dict[int, tuple[float, float]]:
    raw = page.evaluate("delphisViewer.getVehiclePositions()")
    return {int(k): (v["x"], v["y"]) for k, v in raw.items()}


def test_the_live_view_follows_a_launched_fleet(page, tmp_path):
    url = fresh_url()
    viewer = subprocess.Popen(delphis("view", "--live", "--lcm-url", url, "--no-browser", "--port", "0"),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    launch = None
    try:
        line = viewer.stdout.readline()
        m = re.search(r"(http://127\.0\.0\.1:\d+/)", line)
        assert m, f"the viewer printed no address: {line!r}"
        page.goto(m.group(1))  # the page waits for the fleet's run header
        launch = subprocess.Popen(delphis("launch", str(SCENARIO), "--time-scale", "20", "--lcm-url", url,
                                          "--journal-dir", str(tmp_path / "journals"), "--quiet"),
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        open_viewer(page, m.group(1), timeout_ms=45_000)
        page.wait_for_function("Object.keys(delphisViewer.getVehiclePositions()).length === 3", timeout=45_000)
        page.wait_for_function("delphisViewer.getTime() > 20", timeout=45_000)
        first = positions(page)
        t_first = page.evaluate("delphisViewer.getTime()")
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline:
            time.sleep(1.0)
            later = positions(page)
            if page.evaluate("delphisViewer.getTime()") > t_first + 30 and later != first:
                break
        assert page.evaluate("delphisViewer.getTime()") > t_first + 30, "the live clock did not advance"
        moved = [auv for auv in first if later[auv] != first[auv]]
        assert moved, f"no vehicle moved: {first} -> {later}"
        assert page.evaluate("delphisViewer.status().live")
        screenshot(page, "viewer-live-launch.png")
    finally:
        for proc in (launch, viewer):
            if proc is not None and proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(20)
                except subprocess.TimeoutExpired:
                    proc.kill()
