"""Entry-point wrapper: bad input (config, data, checkpoint) ends with one clear line and exit code 2.

One line per job, not per rank: a refusal on a rank other than 0 (``RANK`` set by torchrun) is the
line rank 0 prints too (every collective check -- config, run dir, checkpoint -- raises the same
error on every rank), so only rank 0 prints it. The exception is ``RankLocalError``: data that one
rank read alone (a corrupt shard sample, ``data/dataset.ShardError``); whichever rank hits it
prints it. A refusal raised in a DataLoader worker reaches the main process re-wrapped by torch
(``Caught ShardError in DataLoader worker process 0.`` + the worker's traceback): its line is the
original message, unwrapped.

Entry points that start a process group end with ``finalize=False``: torch keeps gloo process groups
alive after ``destroy_process_group`` (C++ references held by the DTensor / FSDP machinery, beyond
Python's reach), so their threads are torn down during interpreter finalization and C++ static
destruction, a known way for a finished process to abort (pytorch#65231: "terminate called without an
active exception"; the likely cause of one SIGABRT of a two-node HSDP worker in CI). Such a process runs
its exit handlers while the interpreter is whole, flushes, and ends without finalization.
"""

from __future__ import annotations

import atexit
import gc
import os
import re
import sys
import threading
from typing import Callable, NoReturn, Sequence

#: the first line torch's DataLoader gives an exception re-raised from a worker (``ExceptionWrapper.reraise``)
_WORKER_WRAPPED = re.compile(r"Caught \w+ in DataLoader worker process \d+\.\nOriginal Traceback")


class RankLocalError(ValueError):
    """A refusal only the rank that raised it knows about (e.g. a corrupt sample it read): every rank prints it."""


def refusal_line(err: BaseException) -> str:
    """The one-line message of a refusal: ``str(err)``, or the original message of one re-raised from a
    DataLoader worker (the last line of the worker's traceback, without its ``module.Class: `` prefix)."""
    text = str(err)
    if not _WORKER_WRAPPED.match(text):
        return text
    last = text.rstrip().splitlines()[-1]
    kind = type(err)
    for prefix in (f"{kind.__module__}.{kind.__qualname__}: ", f"{kind.__qualname__}: "):
        if last.startswith(prefix):
            return last[len(prefix):]
    return last


def prints_refusal(err: BaseException) -> bool:
    """Rank 0 (or no ``RANK``: one process) prints every refusal; other ranks only their own ``RankLocalError``."""
    return os.environ.get("RANK", "0") == "0" or isinstance(err, RankLocalError)


def run_cli(main: Callable[[Sequence[str]], object], argv: Sequence[str], *, finalize: bool = True) -> None:
    """Run ``main``; a refusal (ValueError, FileNotFoundError) prints ``error: ...`` once and exits 2.

    ``finalize=False`` only from a script's ``__main__`` (it ends the process, also on success); any
    other exception propagates as usual, with its traceback."""
    code = 0
    try:
        main(argv)
    except (ValueError, FileNotFoundError) as err:
        if prints_refusal(err):
            print(f"error: {refusal_line(err)}", file=sys.stderr)
        code = 2
    if not finalize:
        exit_without_finalizing(code)
    if code:
        raise SystemExit(code)


def exit_without_finalizing(code: int) -> NoReturn:
    """Run what Python runs at a normal exit, in its order (wait for non-daemon threads and executors, then
    the atexit handlers, which include ``logging.shutdown``; garbage with finalizers; flushed stdio), then
    end the process at once with ``code``."""
    threading._shutdown()  # what interpreter shutdown calls first: joins non-daemon threads, executor hooks
    atexit._run_exitfuncs()
    gc.collect()
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    os._exit(code)
