"""The agent's crash journal: what it has learned, made durable as it learns it.

An agent calls :meth:`Journal.append` with small records (``{"kind": "done",
"goal": .., "by": ..}``, ``{"kind": "target", "auv", "seq", "x", "y", "z"}``)
and reads them back with :meth:`Journal.replay` when it is constructed, so an
executive killed with SIGKILL and started again with the same journal resumes
with nothing it had completed or heard of forgotten, and redoes nothing the
journal shows complete.

The file is append-only JSON Lines. Each record is written, flushed and
``os.fsync``'d before :meth:`append` returns, so a record that was appended
survives a crash of the process or of the machine. A crash in the middle of a
write can only leave the *last* line incomplete; replay ignores such a line
(and opening for append cuts it off, so the next record starts on a clean
line). A damaged line anywhere else is not a crash artefact, and is an error
naming the file and line.

The first line is a header naming the vehicle; a journal is refused for
another vehicle, so two executives can never share one by mistake.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from delphis.errors import DelphisError, Located

FORMAT = "delphis-journal"
VERSION = 1


class JournalError(Located, DelphisError):
    """A journal cannot be used: unreadable, damaged, or another vehicle's."""

    def __init__(self, message: str, *, file: str | None = None, line: int | None = None):
        self.message = message
        self.file = file
        self.line = line
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}: " if self.line else (f"{self.file}: " if self.file else "")
        return f"{where}error: {self.message}"


class Journal:
    """An append-only, fsync'd JSON Lines journal for one vehicle's agent.

    ``auv`` (if given) is written in the header of a new journal and checked
    against the header of an existing one. ``truncated`` tells whether opening
    found and cut off an incomplete last line.
    """

    def __init__(self, path: str | os.PathLike, auv: int | None = None, **header: Any):
        self.path = Path(path)
        self.auv = auv
        self.truncated = False
        self._records, good_end, self._header = self._read()
        if self._header is not None and auv is not None and self._header.get("auv") not in (None, auv):
            raise JournalError(f"this journal belongs to AUV {self._header.get('auv')}, not AUV {auv}; "
                               f"give each agent its own --journal", file=str(self.path), line=1)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            new = not self.path.exists()
            self._file = open(self.path, "ab")
        except OSError as exc:
            raise JournalError(f"cannot open the journal for writing: {exc.strerror}", file=str(self.path)) from None
        if good_end is not None and self._file.tell() != good_end:
            # An incomplete last line from a crash: cut it off so appends start on a clean line.
            self._file.truncate(good_end)
            self._file.seek(good_end)
            self._sync()
            self.truncated = True
        if new:
            _fsync_dir(self.path.parent)
        if self._header is None:
            self._header = {"kind": "journal", "format": FORMAT, "version": VERSION, "auv": auv, **header}
            self._write(self._header)

    def _read(self) -> tuple[list[dict], int | None, dict | None]:
        """(records, end offset of the last complete line or None for a missing file, header)."""
        try:
            data = self.path.read_bytes()
        except FileNotFoundError:
            return [], None, None
        except OSError as exc:
            raise JournalError(f"cannot read the journal: {exc.strerror}", file=str(self.path)) from None
        records: list[dict] = []
        header = None
        pos = 0
        good_end = 0
        lineno = 0
        while pos < len(data):
            nl = data.find(b"\n", pos)
            last = nl < 0
            end = len(data) if last else nl
            raw = data[pos:end]
            lineno += 1
            try:
                rec = json.loads(raw.decode("utf-8")) if raw.strip() else None
                if rec is not None and not isinstance(rec, dict):
                    raise ValueError("not a JSON object")
            except (ValueError, UnicodeDecodeError) as exc:
                if last or _only_blank(data[end + 1:]):
                    break  # a record cut short by a crash: the write never completed
                raise JournalError(f"damaged record ({exc}); only the last line can be incomplete after a "
                                   f"crash, so this journal was changed by something else", file=str(self.path),
                                   line=lineno) from None
            if last:
                break  # parsed, but with no newline the write may not have completed: treat as cut short
            pos = nl + 1
            good_end = pos
            if rec is None:
                continue
            if rec.get("kind") == "journal":
                if header is None:
                    header = rec
                continue
            records.append(rec)
        return records, good_end, header

    @staticmethod
    def peek_header(path: str | os.PathLike) -> dict | None:
        """The header of the journal at ``path`` without opening it for writing (None if it has none)."""
        try:
            with open(path, "rb") as f:
                first = f.readline()
        except OSError:
            return None
        try:
            rec = json.loads(first.decode("utf-8"))
        except (ValueError, UnicodeDecodeError):
            return None
        return rec if isinstance(rec, dict) and rec.get("kind") == "journal" else None

    @property
    def header(self) -> dict | None:
        return self._header

    def replay(self) -> list[dict]:
        """Every record appended so far (by this or earlier runs), oldest first, header excluded."""
        return list(self._records)

    def append(self, record: dict) -> None:
        """Write one record durably: it is on disk when this returns."""
        if not isinstance(record, dict):
            raise TypeError(f"a journal record is a dict, not {type(record).__name__}")
        self._write(record)
        self._records.append(dict(record))

    def _write(self, record: dict) -> None:
        line = json.dumps(record, separators=(",", ":"), sort_keys=True, ensure_ascii=False) + "\n"
        try:
            self._file.write(line.encode("utf-8"))
            self._sync()
        except OSError as exc:
            raise JournalError(f"cannot write the journal: {exc.strerror}", file=str(self.path)) from None

    def _sync(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()

    def __enter__(self) -> "Journal":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __len__(self) -> int:
        return len(self._records)


def _only_blank(rest: bytes) -> bool:
    return not rest.strip()


def _fsync_dir(path: Path) -> None:
    """Make a new file's directory entry durable too (POSIX; a no-op where unsupported)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
