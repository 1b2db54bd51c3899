"""``ActionTokenizer``: env action dicts <-> (button_id, mouse_id) integer tokens.

An action is the MineStudio/MineRL "env" dict: the 20 binary keys of ``ENV_BUTTON_KEYS`` plus
``camera = [pitch, yaw]`` in degrees. Pressing ``inventory`` makes the whole step the inventory
class and nulls the camera, as VPT and MineStudio do. The ids are separate vocabularies that never
overlap text ids: they index the policy's own button/mouse embeddings.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from prismatic_cab.actions.buttons import ENV_BUTTON_KEYS, ButtonCodec
from prismatic_cab.actions.camera import MuLawCameraQuantizer


class ActionTokenizer:
    """Structured keyboard/mouse tokenizer with configurable mu-law camera bins."""

    def __init__(self, camera_binsize: float = 1.0, camera_maxval: float = 10.0, camera_mu: float = 20.0) -> None:
        self.buttons = ButtonCodec()
        self.camera = MuLawCameraQuantizer(camera_binsize, camera_maxval, camera_mu)
        self.num_buttons = self.buttons.num_classes
        self.num_mouse = self.camera.num_classes
        self.null_button_id = self.buttons.null_id
        self.null_mouse_id = self.camera.null_id
        self.inventory_button_id = self.buttons.inventory_id

    # --- batch API (the data pipeline's path) ---------------------------------------------------
    def encode_batch(self, keys: np.ndarray, camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 20) binary keys + (N, 2) camera degrees -> (button_ids, mouse_ids), both int64 (N,)."""
        button_ids = self.buttons.encode(keys)
        mouse_ids = self.camera.encode(camera)
        return button_ids, np.where(button_ids == self.inventory_button_id, self.null_mouse_id, mouse_ids)

    def decode_batch(self, button_ids: np.ndarray, mouse_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(button_ids, mouse_ids) -> ((N, 20) binary keys, (N, 2) bin-centre camera degrees)."""
        button_ids = np.asarray(button_ids, dtype=np.int64)
        keys = self.buttons.decode(button_ids)
        camera = self.camera.decode(mouse_ids)
        camera[button_ids == self.inventory_button_id] = 0.0
        return keys, camera

    # --- single-action API (the environment's path) ---------------------------------------------
    def encode(self, action: Mapping[str, object]) -> tuple[int, int]:
        """Env action dict -> (button_id, mouse_id). Missing keys count as not pressed."""
        unknown = set(action) - set(ENV_BUTTON_KEYS) - {"camera", "ESC", "swapHands", "pickItem"}
        if unknown:
            raise ValueError(f"unknown action keys {sorted(unknown)}; expected {list(ENV_BUTTON_KEYS)} and 'camera'")
        keys = np.array([[int(np.asarray(action.get(k, 0)).item() != 0) for k in ENV_BUTTON_KEYS]])
        camera = np.asarray(action.get("camera", (0.0, 0.0)), dtype=np.float64).reshape(1, 2)
        b, m = self.encode_batch(keys, camera)
        return int(b[0]), int(m[0])

    def decode(self, button_id: int, mouse_id: int) -> dict[str, object]:
        """(button_id, mouse_id) -> env action dict with int keys and ``camera`` as float64 [pitch, yaw]."""
        keys, camera = self.decode_batch(np.array([button_id]), np.array([mouse_id]))
        action: dict[str, object] = {k: int(v) for k, v in zip(ENV_BUTTON_KEYS, keys[0])}
        action["camera"] = camera[0]
        return action
