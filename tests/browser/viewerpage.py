"""Driving the viewer page from tests: how chromium is launched, opening, waiting, screenshots."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = ROOT / "test-artifacts"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
VIEWPORT = {"width": 1400, "height": 900}


def open_viewer(page, url: str, timeout_ms: int = 15_000) -> None:
    page.goto(url)
    page.wait_for_function("window.delphisViewer && window.delphisViewer.isReady()", timeout=timeout_ms)


def wait_loaded(page, timeout_ms: int = 30_000) -> None:
    page.wait_for_function("delphisViewer.status().loaded", timeout=timeout_ms)


def screenshot(page, name: str) -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    path = ARTIFACTS / name
    page.screenshot(path=str(path))
    return path
