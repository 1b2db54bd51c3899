"""Where a shard folder lives: a local path, or an fsspec URL (``s3://``, ``gs://``, ``http(s)://``) read by byte range.

A multi-node job reads its shards where they are (object storage, an HTTP server) instead of
copying them to every node first. Each shard's index already holds the byte range of every
member, so an example is a few range reads (``cat_file(path, start, end)``: an HTTP ``Range``
request, an S3/GCS ranged GET) and nothing scans a tar. Local paths keep plain file handles.
``s3://`` and ``gs://`` need the ``s3fs`` / ``gcsfs`` packages (not dependencies of this stack);
``http(s)://`` works with fsspec's HTTP filesystem (``fsspec[http]``).
"""

from __future__ import annotations

import json
from pathlib import Path


def is_url(root: str | Path) -> bool:
    return "://" in str(root)


class _LocalFile:
    def __init__(self, path: Path) -> None:
        self._handle = open(path, "rb")

    def read(self, offset: int, size: int) -> bytes:
        self._handle.seek(offset)
        return self._handle.read(size)

    def close(self) -> None:
        self._handle.close()


class _RemoteFile:
    def __init__(self, fs, path: str) -> None:
        self._fs, self._path = fs, path

    def read(self, offset: int, size: int) -> bytes:
        if size == 0:
            return b""
        return self._fs.cat_file(self._path, start=offset, end=offset + size)

    def close(self) -> None:
        pass


class ShardFolder:
    """Reads the manifest, indexes and byte ranges of a ``build_shards`` output, local or remote.

    Holds no open handle until ``open`` is called; a forked worker makes its own (see ``CropDataset``).
    """

    def __init__(self, root: str | Path) -> None:
        self.root = str(root).rstrip("/") if is_url(root) else str(Path(root))
        self.remote = is_url(root)
        self._fs = None

    def _filesystem(self):
        if self._fs is None:
            import fsspec

            try:
                self._fs, _ = fsspec.core.url_to_fs(self.root)
            except (ImportError, ValueError) as err:
                raise ValueError(f"data_root: cannot open {self.root!r} with fsspec ({err}); s3:// needs s3fs, "
                                 f"gs:// gcsfs, http(s):// fsspec[http]") from err
        return self._fs

    def path(self, name: str) -> str:
        return f"{self.root}/{name}" if self.remote else str(Path(self.root) / name)

    def exists(self, name: str) -> bool:
        if not self.remote:
            return Path(self.path(name)).is_file()
        try:
            return bool(self._filesystem().exists(self.path(name)))
        except OSError:
            return False

    def read_json(self, name: str) -> dict:
        if not self.remote:
            return json.loads(Path(self.path(name)).read_text())
        return json.loads(self._filesystem().cat_file(self.path(name)))

    def open(self, name: str):
        """A reader with ``read(offset, size) -> bytes``."""
        if not self.remote:
            return _LocalFile(Path(self.path(name)))
        return _RemoteFile(self._filesystem(), self.path(name))

    def __getstate__(self) -> dict:  # workers rebuild the filesystem object after fork/spawn
        return {"root": self.root, "remote": self.remote, "_fs": None}
