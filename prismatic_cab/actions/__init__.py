"""Structured action tokens: one button token (4321 classes) and one mouse token (441 classes) per step."""

from prismatic_cab.actions.buttons import BUTTON_GROUPS, ENV_BUTTON_KEYS, ButtonCodec
from prismatic_cab.actions.camera import MuLawCameraQuantizer
from prismatic_cab.actions.tokenizer import ActionTokenizer

__all__ = ["BUTTON_GROUPS", "ENV_BUTTON_KEYS", "ButtonCodec", "MuLawCameraQuantizer", "ActionTokenizer"]
