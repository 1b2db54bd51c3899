"""Atomic writes: a file either has its old content or its complete new content, never half of it.

A full disk is a refusal, not a traceback: ``OSError`` ENOSPC (or EDQUOT, a full quota) from any
writer here becomes ``DiskFullError`` (a ``ValueError``: one ``error:`` line, exit code 2) naming the
file, the folder and the free space left there, after the writer has undone what it wrote (the
temporary file removed; an append cut back to its old length, so a resume never sees half a line).
``disk_full`` builds the same error for other writers (the bank builder's recordings).

JSON-lines files (``read_json_lines``) follow one torn-line rule. Why one: the E2 episode log cut a torn
last line while the score reader reported it, so the same killed append meant two things. A *torn* line
is the file's last line without its newline (an append killed mid-write: ``append_text`` writes each
record and its newline in one call). An append-only file that a run resumes (``resumable=True``: E2's
``episodes.jsonl``) drops it with a ``warning:`` line and cuts it off the file, so the next append starts
a fresh line; any other reader parses it like every line (a file written by hand may lack the final
newline), so a cut one is an error. A line that is not JSON anywhere else is always an error naming
``file:line``. Blank lines are skipped; NaN and Infinity are not JSON here. A file named ``*.gz`` is read
through gzip (published score files are stored compressed); a resumable file is never compressed.
"""

from __future__ import annotations

import errno
import gzip
import json
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

NO_SPACE = (errno.ENOSPC, errno.EDQUOT)


class DiskFullError(ValueError):
    """A write that did not fit on its disk (nothing half-written is left under a final name)."""


def is_disk_full(err: BaseException) -> bool:
    return isinstance(err, OSError) and err.errno in NO_SPACE


def free_bytes(path: str | Path) -> int | None:
    """Free bytes on the filesystem of ``path`` (its nearest existing ancestor), None if that cannot be read."""
    p = Path(path).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        return shutil.disk_usage(p).free
    except OSError:
        return None


def disk_full(path: str | Path, what: str = "could not be written", folder: str | Path | None = None) -> DiskFullError:
    """The one-line refusal for a write to ``path`` (in ``folder``, default its parent) that hit a full disk."""
    path = Path(path)
    folder = path.parent if folder is None else Path(folder)
    free = free_bytes(folder)
    left = "unknown" if free is None else f"{free / 1e6:.1f} MB"
    return DiskFullError(f"{path} {what}: no space left on the disk of {folder} ({left} free); free some "
                         f"space there (or pick another folder) and rerun")


def _write_all(fd: int, data: bytes) -> None:
    """``os.write`` until every byte is written (a write may be partial)."""
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        try:
            _write_all(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        if is_disk_full(err):
            raise disk_full(path) from None
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | Path, obj: object) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def append_text(path: str | Path, text: str) -> Path:
    """Append ``text`` in one write and fsync it, so a killed writer leaves at most one cut last line.

    A full disk cuts the file back to its length before the append (so no half line stays in the
    middle of it) and raises ``DiskFullError``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        size = os.fstat(fd).st_size
        try:
            _write_all(fd, text.encode("utf-8"))
            os.fsync(fd)
        except OSError as err:
            if not is_disk_full(err):
                raise
            try:
                os.ftruncate(fd, size)
            except OSError:
                pass  # the refusal below still names the file; a resume cuts a torn last line itself
            raise disk_full(path) from None
    finally:
        os.close(fd)
    return path


@dataclass(frozen=True)
class JsonLine:
    """One decoded line of a JSON-lines file and its 1-based line number (for ``file:line`` errors)."""

    number: int
    value: object


def _reject_constant(token: str) -> None:
    raise ValueError(f"non-finite number {token}")


def read_json_lines(path: str | Path, *, resumable: bool) -> list[JsonLine]:
    """Every non-blank line of ``path`` decoded, under the torn-line rule (module docstring)."""
    path = Path(path)
    if path.suffix == ".gz":
        if resumable:
            raise ValueError(f"{path}: an append-only file a run resumes cannot be gzip-compressed")
        try:
            data = gzip.decompress(path.read_bytes())
        except (OSError, EOFError) as err:
            raise ValueError(f"{path}: not a complete gzip file ({err})") from None
    else:
        data = path.read_bytes()
    lines, start = [], 0
    for number, raw in enumerate(data.splitlines(keepends=True), start=1):
        if resumable and not raw.endswith(b"\n"):
            print(f"warning: {path}:{number}: a torn last line (a run killed mid-append) is dropped and cut off "
                  f"the file; its record is redone", file=sys.stderr)
            with open(path, "r+b") as f:
                f.truncate(start)
            break
        start += len(raw)
        if not raw.strip():
            continue
        try:
            value = json.loads(raw.decode("utf-8"), parse_constant=_reject_constant)
        except ValueError as e:
            raise ValueError(f"{path}:{number}: not valid JSON ({e}); expected one JSON object per line") from None
        lines.append(JsonLine(number, value))
    return lines
