"""Instruction tokenizers. Text ids index only the frozen text embedding; action and BPT ids never do.

The tiny config uses a byte-level tokenizer built in code (no download); the 3B config uses the
checkpoint's Gemma tokenizer. Both produce the PaliGemma prefix ``<bos> instruction \\n``.
"""

from __future__ import annotations

from typing import Protocol, Sequence

import torch


class TextTokenizer(Protocol):
    vocab_size: int
    pad_id: int

    def encode_instruction(self, text: str, max_len: int) -> list[int]: ...


class ByteTokenizer:
    """UTF-8 bytes shifted past four special ids: 0 pad, 1 eos, 2 bos, 3 unused."""

    pad_id, eos_id, bos_id = 0, 1, 2
    _offset = 4
    vocab_size = 256 + _offset

    def encode_instruction(self, text: str, max_len: int) -> list[int]:
        ids = [self.bos_id] + [b + self._offset for b in (text + "\n").encode("utf-8")]
        return _truncate(ids, max_len)

    def decode(self, ids: Sequence[int]) -> str:
        return bytes(i - self._offset for i in ids if i >= self._offset).decode("utf-8", errors="replace")


class HFTextTokenizer:
    """The checkpoint's own tokenizer (Gemma SentencePiece for PaliGemma)."""

    def __init__(self, name_or_path: str) -> None:
        from transformers import AutoTokenizer

        self._tok = AutoTokenizer.from_pretrained(name_or_path)
        self.vocab_size = len(self._tok)
        self.pad_id = self._tok.pad_token_id if self._tok.pad_token_id is not None else 0
        self.bos_id = self._tok.bos_token_id

    def encode_instruction(self, text: str, max_len: int) -> list[int]:
        ids = [self.bos_id] + self._tok.encode(text + "\n", add_special_tokens=False)
        return _truncate(ids, max_len)


def _truncate(ids: list[int], max_len: int) -> list[int]:
    """Keep BOS and the trailing newline so the prefix always ends the same way."""
    if len(ids) <= max_len:
        return ids
    return ids[: max_len - 1] + ids[-1:]


def pad_instructions(batch: Sequence[Sequence[int]], pad_id: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Right-pad token lists to (B, T) ids and a (B, T) bool mask of real tokens."""
    width = max(len(ids) for ids in batch)
    ids = torch.full((len(batch), width), pad_id, dtype=torch.long)
    mask = torch.zeros((len(batch), width), dtype=torch.bool)
    for i, seq in enumerate(batch):
        ids[i, : len(seq)] = torch.as_tensor(seq, dtype=torch.long)
        mask[i, : len(seq)] = True
    return ids, mask
