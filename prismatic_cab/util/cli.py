"""Entry-point wrapper: bad input (config, data, checkpoint) ends with one clear line and exit code 2.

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
import sys
import threading
from typing import Callable, NoReturn, Sequence


def run_cli(main: Callable[[Sequence[str]], object], argv: Sequence[str], *, finalize: bool = True) -> None:
    """Run ``main``; a refusal (ValueError, FileNotFoundError) prints ``error: ...`` and exits 2.

    ``finalize=False`` only from a script's ``__main__`` (it ends the process, also on success); any
    other exception propagates as usual, with its traceback."""
    code = 0
    try:
        main(argv)
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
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
