"""``Overwatch``: a logger that speaks once per job (rank 0) unless asked to speak on every rank.

The rank is read at each call (``torch.distributed`` if initialised, else the ``RANK`` variable
torchrun sets), so a logger made at import time is still right after the process group starts.
"""

from __future__ import annotations

import logging
import os
import sys

_FORMAT = "%(asctime)s | %(levelname)s | %(name)s | %(message)s"


def current_rank() -> int:
    import torch.distributed as dist

    if dist.is_available() and dist.is_initialized():
        return dist.get_rank()
    return int(os.environ.get("RANK", "0"))


class Overwatch:
    def __init__(self, name: str, level: int = logging.INFO) -> None:
        self._logger = logging.getLogger(name)
        if not self._logger.handlers:
            handler = logging.StreamHandler(sys.stderr)
            handler.setFormatter(logging.Formatter(_FORMAT, datefmt="%H:%M:%S"))
            self._logger.addHandler(handler)
            self._logger.propagate = False
        self._logger.setLevel(level)

    @property
    def rank(self) -> int:
        return current_rank()

    def is_rank_zero(self) -> bool:
        return self.rank == 0

    def _log(self, level: int, msg: str, all_ranks: bool) -> None:
        if all_ranks:
            self._logger.log(level, f"[rank {self.rank}] {msg}")
        elif self.is_rank_zero():
            self._logger.log(level, msg)

    def debug(self, msg: str, all_ranks: bool = False) -> None:
        self._log(logging.DEBUG, msg, all_ranks)

    def info(self, msg: str, all_ranks: bool = False) -> None:
        self._log(logging.INFO, msg, all_ranks)

    def warning(self, msg: str, all_ranks: bool = True) -> None:
        self._log(logging.WARNING, msg, all_ranks)

    def error(self, msg: str, all_ranks: bool = True) -> None:
        self._log(logging.ERROR, msg, all_ranks)


def get_overwatch(name: str) -> Overwatch:
    return Overwatch(name)
