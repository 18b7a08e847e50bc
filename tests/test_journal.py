"""The agent's crash journal: append-only, fsync'd, a truncated last line ignored, and an agent that resumes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

from delphis.agent.agent import Agent
from delphis.agent.config import AgentConfig
from delphis.agent.ports import NavFix
from delphis.deploy.journal import Journal, JournalError
from delphis.plan.vignettes import build_vignette
from delphis.sim.kernel import EventKernel


def lines(path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines()]


def test_records_round_trip_and_header_names_the_vehicle(tmp_path):
    p = tmp_path / "j.jsonl"
    with Journal(p, auv=2, scenario="s.toml") as j:
        j.append({"kind": "done", "goal": "Waypoint 1", "by": 2})
        j.append({"kind": "target", "auv": 3, "seq": 1, "x": 1.5, "y": -2.0, "z": 0.0})
    raw = lines(p)
    assert raw[0]["kind"] == "journal" and raw[0]["auv"] == 2 and raw[0]["scenario"] == "s.toml"
    again = Journal(p, auv=2)
    assert again.replay() == [{"kind": "done", "goal": "Waypoint 1", "by": 2},
                              {"kind": "target", "auv": 3, "seq": 1, "x": 1.5, "y": -2.0, "z": 0.0}]
    assert not again.truncated
    again.close()


def test_a_truncated_last_line_is_ignored_and_cut_off_before_appending(tmp_path):
    p = tmp_path / "j.jsonl"
    with Journal(p, auv=1) as j:
        j.append({"kind": "done", "goal": "A", "by": 1})
        j.append({"kind": "done", "goal": "B", "by": 1})
    with open(p, "ab") as f:
        f.write(b'{"kind":"done","goal":"C","b')  # the write a SIGKILL interrupted
    j = Journal(p, auv=1)
    assert [r["goal"] for r in j.replay()] == ["A", "B"]
    assert j.truncated
    j.append({"kind": "done", "goal": "D", "by": 1})
    j.close()
    # The partial line is gone and the new record starts on a clean line.
    assert [r.get("goal") for r in lines(p)[1:]] == ["A", "B", "D"]


def test_a_complete_json_line_without_its_newline_counts_as_cut_short(tmp_path):
    p = tmp_path / "j.jsonl"
    with Journal(p, auv=1) as j:
        j.append({"kind": "done", "goal": "A", "by": 1})
    with open(p, "ab") as f:
        f.write(b'{"kind":"done","goal":"B","by":1}')
    j = Journal(p, auv=1)
    assert [r["goal"] for r in j.replay()] == ["A"]
    assert j.truncated
    j.close()


def test_damage_before_the_last_line_is_an_error_naming_file_and_line(tmp_path):
    p = tmp_path / "j.jsonl"
    with Journal(p, auv=1) as j:
        j.append({"kind": "done", "goal": "A", "by": 1})
        j.append({"kind": "done", "goal": "B", "by": 1})
    text = p.read_text().splitlines()
    text[1] = text[1][:10]
    p.write_text("\n".join(text) + "\n")
    with pytest.raises(JournalError) as err:
        Journal(p, auv=1)
    assert f"{p}:2:" in str(err.value)


def test_another_vehicles_journal_is_refused(tmp_path):
    p = tmp_path / "j.jsonl"
    Journal(p, auv=1).close()
    with pytest.raises(JournalError, match="belongs to AUV 1, not AUV 2"):
        Journal(p, auv=2)


def test_each_record_is_fsynced_before_append_returns(tmp_path, monkeypatch):
    synced = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real(fd)))
    j = Journal(tmp_path / "j.jsonl", auv=1)
    before = len(synced)
    j.append({"kind": "done", "goal": "A", "by": 1})
    j.append({"kind": "done", "goal": "B", "by": 1})
    assert len(synced) - before == 2
    j.close()


def test_appended_records_survive_sigkill_of_the_writer(tmp_path):
    """A process appends and is killed with SIGKILL at once: every record append returned for is on disk."""
    p = tmp_path / "j.jsonl"
    code = textwrap.dedent(f"""
        import os, signal, sys
        from delphis.deploy.journal import Journal
        j = Journal({str(p)!r}, auv=4)
        for i in range(50):
            j.append({{"kind": "done", "goal": f"G{{i}}", "by": 4}})
        sys.stdout.write("appended\\n"); sys.stdout.flush()
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert done.returncode == -9 and done.stdout == "appended\n"
    j = Journal(p, auv=4)
    assert [r["goal"] for r in j.replay()] == [f"G{i}" for i in range(50)]
    j.close()


class _Ports:
    def __init__(self):
        self.commands = []

    def goto(self, *a):
        self.commands.append(("goto", a))

    def hold(self):
        self.commands.append(("hold",))

    def payload(self, name, on):
        self.commands.append(("payload", name, on))

    def stop(self):
        self.commands.append(("stop",))

    def broadcast(self, report):
        self.last_report = report


def test_an_agent_restored_from_its_journal_forgets_nothing_and_redoes_nothing(tmp_path):
    """The agent protocol end to end: run, journal, 'crash', rebuild from the journal only."""
    plan = build_vignette("mcm", legs=2).plan
    path = tmp_path / "agent-1.jsonl"
    kernel = EventKernel()
    ports = _Ports()
    journal = Journal(path, auv=1)
    agent = Agent(AgentConfig(auv=1), plan, kernel, ports, ports, journal=journal)
    agent.on_nav(NavFix(0.0, 0.0, -10.0))
    agent.start()
    kernel.run(until=5.0)
    first = agent.goal
    assert first is not None
    loc = plan.location(first)
    agent.on_nav(NavFix(kernel.now(), loc[0], loc[1]))  # arrive: the goal is finished and journaled
    assert agent.board.is_complete(first)
    done_before = set(agent.board.completed())
    journal.close()

    plan2 = build_vignette("mcm", legs=2).plan
    kernel2 = EventKernel(start_s=kernel.now())
    ports2 = _Ports()
    journal2 = Journal(path, auv=1)
    agent2 = Agent(AgentConfig(auv=1), plan2, kernel2, ports2, ports2, journal=journal2)
    assert set(agent2.board.completed()) >= done_before
    agent2.on_nav(NavFix(kernel2.now(), loc[0], loc[1]))
    agent2.start()
    kernel2.run(until=kernel2.now() + 5.0)
    assert agent2.goal is not None and agent2.goal not in done_before
    journal2.close()
