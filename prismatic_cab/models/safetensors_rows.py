"""Read a row range (dim-0 slice) of a tensor in a safetensors folder with plain file reads, never a memory map.

A rank of a sharded load needs only its rows of each tensor. safetensors stores every tensor
C-contiguous, so rows [a, b) are one byte range of the file: reading it with ``seek`` + ``readinto``
goes through the page cache (not this process's RSS), whereas a memory map keeps every touched
page resident in the process until it is unmapped -- which would put the rank's whole share of the
checkpoint on top of its shards. Handles single files and ``model.safetensors.index.json`` folders.
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import torch

_DTYPES = {"F64": torch.float64, "F32": torch.float32, "F16": torch.float16, "BF16": torch.bfloat16,
           "I64": torch.int64, "I32": torch.int32, "I16": torch.int16, "I8": torch.int8, "U8": torch.uint8,
           "BOOL": torch.bool}


class SafetensorsFolder:
    """Tensor names, shapes and dtypes of a HF safetensors folder, and row-range reads of them."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        index = self.folder / "model.safetensors.index.json"
        if index.is_file():
            files = sorted(set(json.loads(index.read_text())["weight_map"].values()))
        elif (self.folder / "model.safetensors").is_file():
            files = ["model.safetensors"]
        else:
            raise FileNotFoundError(f"{self.folder}: no model.safetensors or model.safetensors.index.json")
        self.entries: dict[str, tuple[Path, int, torch.dtype, tuple[int, ...]]] = {}
        for name in files:
            path = self.folder / name
            with open(path, "rb") as f:
                (header_len,) = struct.unpack("<Q", f.read(8))
                header = json.loads(f.read(header_len))
            for key, info in header.items():
                if key == "__metadata__":
                    continue
                if info["dtype"] not in _DTYPES:
                    raise ValueError(f"{path}: tensor {key} has dtype {info['dtype']}, expected one of "
                                     f"{sorted(_DTYPES)}")
                begin, _ = info["data_offsets"]
                self.entries[key] = (path, 8 + header_len + begin, _DTYPES[info["dtype"]], tuple(info["shape"]))

    def __contains__(self, key: str) -> bool:
        return key in self.entries

    def shape(self, key: str) -> tuple[int, ...]:
        return self.entries[key][3]

    def read_rows(self, key: str, start: int, stop: int) -> torch.Tensor:
        """Rows [start, stop) of tensor ``key`` (the whole tensor for 0-d), in the file's dtype, on CPU."""
        path, offset, dtype, shape = self.entries[key]
        if not shape:
            start, stop, row_shape = 0, 1, ()
        else:
            if not 0 <= start <= stop <= shape[0]:
                raise ValueError(f"{path}: rows [{start}, {stop}) of {key} outside its {shape[0]} rows")
            row_shape = shape[1:]
        row_bytes = math.prod(row_shape) * torch.empty((), dtype=dtype).element_size()
        out = torch.empty((stop - start, *row_shape) if shape else (), dtype=dtype)
        if stop > start and row_bytes:
            view = out.reshape(-1).view(torch.uint8).numpy()
            with open(path, "rb") as f:
                f.seek(offset + start * row_bytes)
                if f.readinto(view) != view.nbytes:
                    raise ValueError(f"{path}: tensor {key} is truncated")
        return out
