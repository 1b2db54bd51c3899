"""``replaced_on_success``: a run that overwrites a folder's results keeps the old ones until it has succeeded.

Why: ``--overwrite true`` asked of a run that is then refused (a changed setting) or fails half-way must not leave
the folder with neither the old results nor the new ones. The named entries are moved into an aside folder first,
deleted when the block succeeds and moved back when it raises; the leftovers of an earlier overwrite that was
killed are deleted before a new one starts.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def _present(path: Path) -> bool:
    return path.exists() or path.is_symlink()


def _remove(folder: Path, names: tuple[str, ...]) -> None:
    for name in names:
        target = folder / name
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        else:
            target.unlink(missing_ok=True)


@contextmanager
def replaced_on_success(out: Path, names: tuple[str, ...], aside_name: str, enabled: bool) -> Iterator[None]:
    """Within the block, ``out``'s entries ``names`` are set aside in ``out/aside_name`` (if ``enabled``); on success
    they are deleted, on any exception this run's entries are removed and the old ones moved back."""
    if not enabled:
        yield
        return
    aside = out / aside_name
    if aside.exists():
        shutil.rmtree(aside)
    aside.mkdir()
    for name in names:
        if _present(out / name):
            (out / name).rename(aside / name)
    try:
        yield
    except BaseException:
        _remove(out, names)
        for name in names:
            if _present(aside / name):
                (aside / name).rename(out / name)
        aside.rmdir()
        raise
    shutil.rmtree(aside)
