"""One wandb run per run dir, continued by every resume, whose history mirrors ``metrics.jsonl``.

Why: ``wandb.init(resume="allow")`` without an id starts a new run each time, so a training requeued three
times showed up as four unrelated runs, each starting mid-curve. Here rank 0 creates the id once (a fresh
start with wandb on; a resume that finds none, e.g. one whose first part ran with wandb disabled), stores it
in ``run_dir/wandb/run.json`` -- inside the ``wandb`` folder ``--overwrite true`` deletes -- and in every
checkpoint's train state, and passes it with ``resume="allow"`` on every resume.

What a killed process had handed to wandb is unknown to it: wandb writes the row of a step only once a later
step is logged (or at finish), and buffers its ``.wandb`` file (offline) or its upload (online) for seconds,
so a kill loses a tail of what was logged. What survives is a prefix of the history, so a resume asks how far
it reaches -- the step wandb's resumed run continues from (``run.step`` right after init: wandb 0.32
removed ``starting_step``) online, the earlier offline files of the same id offline
(``offline_history``) -- replays the ``metrics.jsonl`` records it keeps beyond that step, and does not send
new records up to it again. Every step of ``metrics.jsonl`` thus reaches the run once, under the same names.
Records that share a step (a training record and a dev-pass record) become one row: ``step=`` without
``commit`` lets wandb merge them; a record whose step goes backwards is refused rather than dropped by wandb.
"""

from __future__ import annotations

import json
import secrets
import string
import struct
from pathlib import Path

from prismatic_cab.overwatch import get_overwatch
from prismatic_cab.training.location import Location

log = get_overwatch("wandb_run")  # not "wandb": that is wandb's own logger, whose records would print

FOLDER = "wandb"          # wandb's own folder under its ``dir`` (and a RUN_ARTIFACTS entry of run_dir.py)
RUN_FILE = "run.json"     # {"id": ...}: the run dir's wandb run
_ID_CHARS = string.ascii_lowercase + string.digits

# wandb's transaction log (``run-<id>.wandb``): LevelDB's log format behind a 7-byte header
_HEADER = b":W&B" + struct.pack("<HB", 0xBEE1, 0)
_BLOCK, _CHUNK_HEAD = 32768, 7
_FULL, _FIRST, _MIDDLE, _LAST = 1, 2, 3, 4


def new_run_id() -> str:
    """8 characters of [a-z0-9], the shape of wandb's own ids."""
    return "".join(secrets.choice(_ID_CHARS) for _ in range(8))


def stored_run_id(run_dir: Location) -> str | None:
    """The id in ``run_dir/wandb/run.json``, None if there is no such file."""
    where = run_dir / FOLDER / RUN_FILE
    if not where.exists():
        return None
    try:
        data = json.loads(where.read_text())
    except ValueError as err:
        raise ValueError(f"{where}: not json ({err}); delete it to start a new wandb run") from None
    if not (isinstance(data, dict) and isinstance(data.get("id"), str) and data["id"]):
        raise ValueError(f"{where}: expected {{\"id\": \"<wandb run id>\"}}, got {data!r}")
    return data["id"]


def resolve_run_id(run_dir: Location, mode: str, resume_step: int | None, saved_state: dict | None) -> str | None:
    """The run dir's wandb run id: stored (run dir first, then the resumed checkpoint's train state), else a new
    one when wandb is on, else None. A fresh start never reuses one (``--overwrite true`` deleted the folder)."""
    if resume_step is not None:
        found = stored_run_id(run_dir)
        if found is None and saved_state is not None and "wandb_run_id" in saved_state:  # older ones lack it
            found = saved_state["wandb_run_id"]
        if found is not None:
            return found
    return None if mode == "disabled" else new_run_id()


def store_run_id(run_dir: Location, run_id: str) -> None:
    """Write ``run_dir/wandb/run.json`` (atomically) unless it already holds ``run_id``."""
    if stored_run_id(run_dir) == run_id:
        return
    folder = run_dir / FOLDER
    folder.mkdir()
    (folder / RUN_FILE).write_json({"id": run_id})


def _records(path: Path):
    """The protobuf records of a ``.wandb`` file, in order; a torn tail (a killed writer) ends the scan."""
    from wandb.proto import wandb_internal_pb2

    data = path.read_bytes()
    if data[:len(_HEADER)] != _HEADER:
        raise ValueError(f"{path}: not a wandb transaction log this reader knows (header {data[:7]!r})")
    pos, pending = len(_HEADER), b""
    while pos + _CHUNK_HEAD <= len(data):
        left = _BLOCK - pos % _BLOCK
        if left < _CHUNK_HEAD:  # a block's tail too short for a chunk header is padding
            pos += left
            continue
        _, length, kind = struct.unpack("<IHB", data[pos:pos + _CHUNK_HEAD])
        chunk = data[pos + _CHUNK_HEAD:pos + _CHUNK_HEAD + length]
        if kind not in (_FULL, _FIRST, _MIDDLE, _LAST) or len(chunk) < length:
            return
        pos += _CHUNK_HEAD + length
        pending = chunk if kind in (_FULL, _FIRST) else pending + chunk
        if kind in (_FULL, _LAST):
            record = wandb_internal_pb2.Record()
            try:
                record.ParseFromString(pending)
            except Exception:  # protobuf's DecodeError: a torn record
                return
            yield record


def offline_history(path: str | Path) -> list[dict]:
    """The history rows of one ``.wandb`` file as {key: value} (``_step`` included), in order."""
    rows = []
    for record in _records(Path(path)):
        if record.WhichOneof("record_type") == "history":
            rows.append({item.key or "/".join(item.nested_key): json.loads(item.value_json)
                         for item in record.history.item})
    return rows


def offline_step(wandb_folder: Path, run_id: str) -> int:
    """The last step the earlier offline runs of ``run_id`` under ``wandb_folder`` hold (-1: none)."""
    last = -1
    for path in sorted(wandb_folder.glob(f"offline-run-*-{run_id}/run-{run_id}.wandb")):
        try:
            steps = [row["_step"] for row in offline_history(path) if "_step" in row]
        except ValueError as err:
            log.warning(f"{err}: its steps are not known, so a resumed step may appear twice in the run")
            continue
        last = max([last, *steps])
    return last


class WandbRun:
    """Rank 0's wandb run: ``log`` sends each record under its own step, at most once per step over resumes."""

    def __init__(self, cfg, run_id: str, dir: Path, config: dict | None, resumed: bool, kept: list[dict]) -> None:
        try:
            import wandb
        except ImportError as err:
            raise ValueError(f"wandb.mode: {cfg.mode!r} needs wandb, which is not installed: "
                             "pip install -e '.[wandb]' (or --wandb.mode disabled)") from err
        earlier = offline_step(Path(dir) / FOLDER, run_id) if resumed else -1  # before init adds this one's folder
        try:
            self.run = wandb.init(project=cfg.project, entity=cfg.entity, mode=cfg.mode, dir=str(dir), id=run_id,
                                  resume="allow", name=cfg.name, group=cfg.group, tags=cfg.tags or None,
                                  config=config, allow_val_change=True)
        except Exception as err:  # wandb's UsageError/CommError (no login, no network): one line, not a traceback
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise ValueError(f"wandb.mode {cfg.mode!r}: wandb.init failed ({first})") from None
        # ``run.step`` is the step of the next ``log()``: right after a resumed init, where the server's history
        # ends (0 offline, where ``earlier`` tells instead); exists on wandb 0.17 through 0.32+
        next_step = self.run.step if resumed else 0
        server = next_step - 1 if next_step else -1
        self.durable = max(earlier, server)  # steps up to here are in the run already
        self.step = self.durable
        if resumed:
            held = f"holds steps up to {self.durable}" if self.durable >= 0 else "holds no step yet"
            log.info(f"wandb run {run_id} continued: its history {held}; "
                     f"{sum(r['step'] > self.durable for r in kept)} kept metrics.jsonl records sent again")
        for record in kept:
            self.log(record)

    def log(self, record: dict) -> None:
        step = record["step"]
        if step <= self.durable:
            return  # sent by the process this one resumes, and in the run's history
        if step < self.step:
            raise ValueError(f"metrics: a record of step {step} after one of step {self.step}; wandb's history "
                             "only goes forward (log records in step order)")
        self.run.log(record, step=step)  # no commit: records of one step merge into one row
        self.step = step

    def finish(self) -> None:
        self.run.finish()
