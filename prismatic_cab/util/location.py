"""Where a folder (or a file in it) lives: a local path, or an fsspec URL (``s3://``, ``gs://``, ``memory://``).

Why: a multi-node job may keep its run dir on object storage instead of a shared filesystem
(README, Multi-node, "Run dir as a URL"). The checkpointer, the folder lock (``folder_lock.py``)
and the metrics log all need the same few operations -- join, exists, read, write, list, remove --
so they live here once, and those modules do not each grow local/remote branches. It lives in
``util`` (not ``training``) because evaluation locks its output folders with the same lock and
must never import training code; ``training/location.py`` re-exports it under its old name.

Local paths (also ``file:///abs/path``, which is turned into the plain path) keep exactly the
calls this stack made before: ``pathlib``, ``shutil.rmtree``, ``util.io``'s atomic writes
(temporary name, fsync, ``os.replace``), ``os.rename``. On a URL, ``write_text`` is one object
PUT (all or nothing on S3/GCS, never half a file) but there is no atomic rename and no lock:
``renames_atomically`` tells the checkpointer, which then commits by writing its ``latest``
pointer last (``training/checkpoint.py``), and the folder lock becomes a lease (``folder_lock.py``).
``http(s)://`` is read-only (fsspec's HTTP filesystem): fine for reading a checkpoint, refused
for training (``require_writable``). ``s3://`` needs ``s3fs``, ``gs://`` ``gcsfs``.
"""

from __future__ import annotations

import contextlib
import fnmatch
import json
import shutil
from pathlib import Path

from prismatic_cab.data.shards.storage import is_url
from prismatic_cab.util.io import atomic_write_text

READ_ONLY_PROTOCOLS = ("http", "https")


class LocationError(ValueError):
    pass


class Location:
    """A file or folder of a run dir; ``Location(x) / "name"`` joins. ``str()`` is the path or URL as given."""

    def __init__(self, where: str | Path | Location, field: str = "run_dir") -> None:
        if isinstance(where, Location):
            self.local, self.url, self.field, self._fs = where.local, where.url, where.field, where._fs
            return
        text = str(where)
        self.field, self._fs = field, None
        if not text:
            raise LocationError(f"{field}: expected a local folder or an fsspec URL (s3://, gs://, memory://), got ''")
        if text.startswith("file://"):
            text = text[len("file://"):]
            if not text.startswith("/"):
                raise LocationError(f"{field}: expected file:///absolute/path, got {where!r}")
        if is_url(text):
            self.local, self.url = None, text.rstrip("/")
        else:
            self.local, self.url = Path(text), None

    # --- naming ------------------------------------------------------------------------------------
    def __truediv__(self, name: str) -> Location:
        out = Location(self)
        if self.local is not None:
            out.local = self.local / name
        else:
            out.url = f"{self.url}/{name}"
        return out

    def __str__(self) -> str:
        return str(self.local) if self.local is not None else self.url

    def __repr__(self) -> str:
        return f"Location({str(self)!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Location) and str(self) == str(other)

    def __hash__(self) -> int:
        return hash(str(self))

    @property
    def name(self) -> str:
        return self.local.name if self.local is not None else self.url.rsplit("/", 1)[-1]

    @property
    def parent(self) -> Location:
        out = Location(self)
        if self.local is not None:
            out.local = self.local.parent
        else:
            out.url = self.url.rsplit("/", 1)[0]
        return out

    def with_name(self, name: str) -> Location:
        return self.parent / name

    def resolve(self) -> str:
        """The absolute path, or the URL."""
        return str(self.local.resolve()) if self.local is not None else self.url

    @property
    def renames_atomically(self) -> bool:
        """Local folders: ``rename`` is atomic. Object stores: a rename is a copy of every object, then deletes."""
        return self.local is not None

    @property
    def fs(self):
        """The fsspec filesystem of a URL (created once, shared by the locations joined from it)."""
        if self.local is not None:
            raise AssertionError(f"{self}: a local path has no fsspec filesystem here")
        if self._fs is None:
            import fsspec

            try:
                self._fs, _ = fsspec.core.url_to_fs(self.url)
            except (ImportError, ValueError) as err:
                raise LocationError(f"{self.field}: cannot open {self.url!r} with fsspec ({err}); expected a local "
                                    f"folder or an fsspec URL (s3:// needs s3fs, gs:// gcsfs)") from None
        return self._fs

    def require_writable(self) -> Location:
        """Refuse a read-only URL (``http(s)://``) where this stack must write."""
        if self.url is not None and self.url.split("://", 1)[0].lower() in READ_ONLY_PROTOCOLS:
            raise LocationError(f"{self.field}: {self.url} is read-only over http(s); expected a local folder or a "
                                f"writable fsspec URL (s3://, gs://, memory://)")
        if self.url is not None:
            self.fs  # noqa: B018 -- fail here, naming the field, if the protocol's package is missing
        return self

    # --- queries -----------------------------------------------------------------------------------
    def exists(self) -> bool:
        return self.local.exists() if self.local is not None else bool(self.fs.exists(self.url))

    def is_file(self) -> bool:
        return self.local.is_file() if self.local is not None else bool(self.fs.isfile(self.url))

    def is_dir(self) -> bool:
        return self.local.is_dir() if self.local is not None else bool(self.fs.isdir(self.url))

    def size(self) -> int:
        return self.local.stat().st_size if self.local is not None else int(self.fs.size(self.url))

    def listdir(self) -> list[str]:
        """Sorted names of the entries of a folder (empty if it does not exist)."""
        if self.local is not None:
            return sorted(p.name for p in self.local.iterdir()) if self.local.is_dir() else []
        if not self.is_dir():
            return []
        return sorted(entry.rstrip("/").rsplit("/", 1)[-1] for entry in self.fs.ls(self.url, detail=False))

    def glob(self, pattern: str) -> list[Location]:
        """Entries of this folder whose name matches ``pattern`` (one level, ``fnmatch`` syntax), sorted."""
        return [self / n for n in self.listdir() if fnmatch.fnmatchcase(n, pattern)]

    def tree_bytes(self) -> int:
        """Total size of the files under a folder (0 if it does not exist)."""
        if self.local is not None:
            return sum(p.stat().st_size for p in self.local.rglob("*") if p.is_file()) if self.local.is_dir() else 0
        if not self.is_dir():
            return 0
        return sum(int(info.get("size") or 0) for info in self.fs.find(self.url, detail=True).values())

    # --- reads and writes --------------------------------------------------------------------------
    def read_text(self) -> str:
        return self.local.read_text() if self.local is not None else self.fs.cat_file(self.url).decode("utf-8")

    def write_text(self, text: str) -> Location:
        """Atomic locally (temporary name + rename); one PUT on an object store (all or nothing, no rename)."""
        if self.local is not None:
            atomic_write_text(self.local, text)
        else:
            self.fs.pipe_file(self.url, text.encode("utf-8"))
        return self

    def write_json(self, obj: object) -> Location:
        """``write_text`` of ``obj`` as indented, key-sorted json (the format of ``util.io.atomic_write_json``)."""
        return self.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")

    def upload(self, local_file: Path) -> None:
        """Replace this file by the content of ``local_file`` (one PUT on an object store)."""
        if self.local is not None:
            atomic_write_text(self.local, local_file.read_text(encoding="utf-8"))
        else:
            self.fs.put_file(str(local_file), self.url)

    @contextlib.contextmanager
    def target(self, mode: str):
        """What ``torch.save``/``torch.load`` take: the local path, or an open fsspec file (``mode`` "wb"/"rb")."""
        if self.local is not None:
            yield self.local
        else:
            with self.fs.open(self.url, mode) as f:
                yield f

    def open_binary(self):
        """A readable binary file object (unbuffered locally, as the checksum reader always used)."""
        return open(self.local, "rb", buffering=0) if self.local is not None else self.fs.open(self.url, "rb")

    def mkdir(self, exist_ok: bool = True) -> None:
        """Create a local folder and its parents; a no-op on object stores (prefixes need no creation)."""
        if self.local is not None:
            self.local.mkdir(parents=True, exist_ok=exist_ok)
        else:
            self.fs.makedirs(self.url, exist_ok=True)

    def rm(self, ignore_errors: bool = False) -> bool:
        """Remove a file or a whole folder; False if there was nothing. Local symlinks are unlinked, not followed."""
        if self.local is not None:
            path = self.local
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path, ignore_errors=ignore_errors)
            elif path.exists() or path.is_symlink():
                path.unlink()
            else:
                return False
            return True
        try:
            if not self.exists():
                return False
            self.fs.rm(self.url, recursive=True)
        except OSError:
            if not ignore_errors:
                raise
        return True

    def rename(self, dst: Location) -> None:
        """Atomic rename of a local folder or file (callers check ``renames_atomically`` first)."""
        if self.local is None or dst.local is None:
            raise AssertionError(f"{self} -> {dst}: no atomic rename on an object store")
        self.local.rename(dst.local)

    # --- torch.distributed.checkpoint ----------------------------------------------------------------
    def dcp_writer(self) -> dict:
        """Extra ``dcp.save`` arguments: none locally (DCP picks its FileSystemWriter), an ``FsspecWriter`` on a URL.

        ``sync_files=False`` on URLs: an fsspec stream is committed when it closes (the upload); DCP's
        fsync fallback there would be ``os.sync()`` of this machine's disks, which proves nothing."""
        if self.local is not None:
            return {}
        from torch.distributed.checkpoint._fsspec_filesystem import FsspecWriter

        return {"storage_writer": FsspecWriter(self.url, sync_files=False)}

    def dcp_reader(self) -> dict:
        """Extra ``dcp.load`` arguments: none locally, an ``FsspecReader`` on a URL."""
        if self.local is not None:
            return {}
        from torch.distributed.checkpoint._fsspec_filesystem import FsspecReader

        return {"storage_reader": FsspecReader(self.url)}
