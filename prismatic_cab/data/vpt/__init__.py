"""The VPT contractor recording format: reading (jsonl + mp4, with VPT's quirks) and writing."""

from prismatic_cab.data.vpt.errors import RecordingError
from prismatic_cab.data.vpt.jsonl import RecordingActions, jsonl_to_actions, read_jsonl
from prismatic_cab.data.vpt.video import count_frames, decode_frames

__all__ = ["RecordingError", "RecordingActions", "jsonl_to_actions", "read_jsonl", "count_frames", "decode_frames"]
