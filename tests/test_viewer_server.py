"""The viewer's server: static files offline, paged events, the WebSocket pull protocol, live waits."""

from __future__ import annotations

import asyncio
import json
import re

import aiohttp
import pytest

from delphis.agent.events import encode_event
from delphis.viewer import server as viewer_server
from delphis.viewer.server import STATIC, ViewerServer, ViewerThread, plotly_js
from delphis.viewer.source import EventStore, ViewerError, load_replay

import aio
from test_viewer_source import HEADER, tiny_events


def many_events(n: int) -> list[dict]:
    out = [HEADER]
    for i in range(n):
        out.append({"t": i * 0.1, "auv": 1, "event": "pos", "x": float(i), "y": 0.0, "z": 0.0, "heading": 90.0,
                    "speed": 1.0, "battery": 1.0})
    return out


def replay(tmp_path, events) -> EventStore:
    path = tmp_path / "run.jsonl"
    path.write_text("".join(encode_event(e) + "\n" for e in events))
    return load_replay(path)


async def started(store, **kw):
    srv = ViewerServer(store, **kw)
    url = await srv.start("127.0.0.1", 0)
    return srv, url


def test_plotly_comes_from_the_installed_package():
    path = plotly_js()
    assert path.name == "plotly.min.js" and "plotly" in path.parts and path.stat().st_size > 1_000_000


def test_the_page_and_its_assets_are_served_locally(tmp_path):
    async def scenario():
        srv, url = await started(replay(tmp_path, tiny_events()))
        try:
            async with aiohttp.ClientSession() as http:
                async with http.get(url) as r:
                    page = await r.text()
                    assert r.status == 200 and "text/html" in r.headers["Content-Type"]
                async with http.get(url + "vendor/plotly.min.js") as r:
                    assert r.status == 200 and "javascript" in r.headers["Content-Type"]
                    assert (await r.read())[:200].find(b"plotly.js") >= 0
                for name in ("js/main.js", "js/mission.js", "viewer.css"):
                    async with http.get(url + "static/" + name) as r:
                        assert r.status == 200, name
                        if name.endswith(".js"):
                            assert "javascript" in r.headers["Content-Type"]
                async with http.get(url + "static/../source.py") as r:
                    assert r.status in (403, 404)
            return page
        finally:
            await srv.stop()

    page = aio.run(scenario())
    srcs = re.findall(r'(?:src|href)="([^"]+)"', page)
    assert srcs and all(s.startswith("/") or s.startswith("data:") for s in srcs), srcs


def test_no_static_file_points_off_this_machine():
    for path in STATIC.rglob("*"):
        if path.is_file():
            text = path.read_text(encoding="utf-8")
            assert not re.search(r"https?://", text), f"{path} refers to the internet"
            assert "@import" not in text and "fonts.googleapis" not in text


def test_events_are_paged(tmp_path):
    async def scenario():
        srv, url = await started(replay(tmp_path, many_events(250)))
        try:
            async with aiohttp.ClientSession() as http:
                async with http.get(url + "api/events?from=100&limit=50") as r:
                    page = await r.json()
                async with http.get(url + "api/info") as r:
                    info = await r.json()
                async with http.get(url + "api/events?from=x") as r:
                    assert r.status == 400
            return page, info
        finally:
            await srv.stop()

    page, info = aio.run(scenario())
    assert page["from"] == 100 and page["count"] == 250 and len(page["events"]) == 50
    assert page["events"][0]["x"] == 100.0 and page["done"] is True
    assert info["type"] == "hello" and info["header"]["plan"]["name"] == "Tiny" and info["count"] == 250


def test_the_websocket_sends_the_header_then_chunks_on_request(tmp_path):
    async def scenario():
        srv, url = await started(replay(tmp_path, many_events(1000)), chunk=300)
        frames = []
        try:
            async with aiohttp.ClientSession() as http:
                async with http.ws_connect(url + "ws") as ws:
                    hello = json.loads((await ws.receive()).data)
                    frames.append(hello)
                    n = 0
                    while True:
                        await ws.send_str(json.dumps({"op": "more", "from": n}))
                        msg = json.loads((await ws.receive()).data)
                        frames.append(msg)
                        n += len(msg["events"])
                        if msg["done"] and n >= msg["count"]:
                            break
        finally:
            await srv.stop()
        return frames

    frames = aio.run(scenario())
    hello, chunks = frames[0], frames[1:]
    assert hello["type"] == "hello" and hello["count"] == 1000 and "events" not in hello
    assert [len(c["events"]) for c in chunks] == [300, 300, 300, 100]
    assert [c["from"] for c in chunks] == [0, 300, 600, 900]


def test_a_live_request_waits_for_new_events():
    async def scenario():
        store = EventStore("live", live=True)
        store.append(dict(HEADER))
        srv, url = await started(store)
        try:
            async with aiohttp.ClientSession() as http:
                async with http.ws_connect(url + "ws") as ws:
                    hello = json.loads((await ws.receive()).data)
                    assert hello["live"] and hello["count"] == 0
                    await ws.send_str(json.dumps({"op": "more", "from": 0}))
                    waiting = asyncio.ensure_future(ws.receive())
                    await asyncio.sleep(0.2)
                    assert not waiting.done()
                    store.append({"t": 1, "auv": 1, "event": "pos", "x": 1, "y": 2})
                    msg = json.loads((await asyncio.wait_for(waiting, 2)).data)
                    assert [e["x"] for e in msg["events"]] == [1] and msg["done"] is False
                    store.finish()
                    await ws.send_str(json.dumps({"op": "more", "from": 1}))
                    end = json.loads((await asyncio.wait_for(ws.receive(), 2)).data)
                    assert end["done"] is True and end["events"] == []
        finally:
            await srv.stop()

    aio.run(scenario())


def test_a_page_opened_before_the_header_waits_for_it():
    async def scenario():
        store = EventStore("live", live=True)
        srv, url = await started(store)
        try:
            async with aiohttp.ClientSession() as http:
                async with http.ws_connect(url + "ws") as ws:
                    status = json.loads((await ws.receive()).data)
                    assert status["type"] == "status" and "waiting" in status["message"]
                    store.append(dict(HEADER))
                    hello = json.loads((await asyncio.wait_for(ws.receive(), 3)).data)
                    assert hello["type"] == "hello" and hello["header"]["plan"]["name"] == "Tiny"
        finally:
            await srv.stop()

    aio.run(scenario())


def test_a_port_in_use_is_a_clear_error(tmp_path):
    store = replay(tmp_path, tiny_events())

    async def scenario():
        first, url = await started(store)
        try:
            second = ViewerServer(store)
            with pytest.raises(ViewerError, match=f"cannot listen on 127.0.0.1:{first.port}.*--port"):
                await second.start("127.0.0.1", first.port)
        finally:
            await first.stop()

    aio.run(scenario())


def test_a_threaded_server_feeds_a_live_source(tmp_path):
    import urllib.request

    from delphis.viewer.source import LiveFeed

    feed = LiveFeed()
    store = EventStore("feed", live=True)
    with ViewerThread(store, feed) as vt:
        for e in tiny_events():
            feed.push(e)
        feed.close()
        for _ in range(100):
            info = json.loads(urllib.request.urlopen(vt.server.url + "api/info", timeout=5).read())
            if info["done"]:
                break
            aio.run(asyncio.sleep(0.02))
    assert info["done"] and info["count"] == len(tiny_events()) - 1


def test_plotly_missing_is_a_clear_error(monkeypatch, tmp_path):
    fake = tmp_path / "plotly"
    fake.mkdir()
    viewer_server.plotly_js.cache_clear()
    monkeypatch.setattr(viewer_server.resources, "files", lambda name: fake)
    try:
        with pytest.raises(ViewerError, match="plotly.min.js was not found"):
            viewer_server.plotly_js()
    finally:
        viewer_server.plotly_js.cache_clear()
