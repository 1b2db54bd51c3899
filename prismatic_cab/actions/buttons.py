"""The joint button token: VPT's mutually exclusive groups, plus an exclusive ``inventory`` class.

Groups (most significant first): hotbar (none, 1..9), forward/back, left/right, sprint/sneak, use,
drop, attack, jump -> 10*3*3*3*2*2*2*2 = 4320 combinations; ``inventory`` is class 4320, which
makes 4321. Conflicts resolve as in VPT: forward+back (left+right) together mean neither, otherwise
the later option of a group wins; inventory overrides every other button.
"""

from __future__ import annotations

import numpy as np

#: The 20 binary keys of the MineStudio/MineRL "env" action, in a fixed column order.
ENV_BUTTON_KEYS: tuple[str, ...] = (
    "attack", "back", "forward", "jump", "left", "right", "sneak", "sprint", "use", "drop", "inventory",
    *(f"hotbar.{i}" for i in range(1, 10)),
)

#: Mutually exclusive groups; option 0 of each is "none".
BUTTON_GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("hotbar", ("none", *(f"hotbar.{i}" for i in range(1, 10)))),
    ("fore_back", ("none", "forward", "back")),
    ("left_right", ("none", "left", "right")),
    ("sprint_sneak", ("none", "sprint", "sneak")),
    ("use", ("none", "use")),
    ("drop", ("none", "drop")),
    ("attack", ("none", "attack")),
    ("jump", ("none", "jump")),
)

#: Groups in which pressing both options cancels out (VPT); elsewhere the later option wins.
_CANCELLING_GROUPS = frozenset({"fore_back", "left_right"})


class ButtonCodec:
    """Vectorised mapping between (N, 20) binary key arrays and joint button ids."""

    def __init__(self) -> None:
        self._col = {k: i for i, k in enumerate(ENV_BUTTON_KEYS)}
        self._sizes = np.array([len(opts) for _, opts in BUTTON_GROUPS], dtype=np.int64)
        # Mixed-radix place values, first group most significant (itertools.product order).
        self._place = np.concatenate([np.cumprod(self._sizes[::-1])[::-1][1:], [1]]).astype(np.int64)
        self.num_combinations = int(np.prod(self._sizes))
        self.inventory_id = self.num_combinations
        self.num_classes = self.num_combinations + 1
        self.null_id = 0  # every group on "none"

    @property
    def group_sizes(self) -> tuple[int, ...]:
        """Number of options of each of ``BUTTON_GROUPS``, in their order."""
        return tuple(int(n) for n in self._sizes)

    def group_choices(self, ids: np.ndarray) -> np.ndarray:
        """(..., num_groups) option index per group for joint ids below ``inventory_id`` (the factorised head's
        table: a joint id is its groups' choices in mixed radix)."""
        ids = np.asarray(ids, dtype=np.int64)
        if ids.size and (ids.min() < 0 or ids.max() >= self.num_combinations):
            raise ValueError(f"group choices exist for ids in [0, {self.num_combinations}): {ids.min()}..{ids.max()}")
        return (ids[..., None] // self._place) % self._sizes

    def encode(self, keys: np.ndarray) -> np.ndarray:
        """Joint ids for binary key arrays of shape (..., 20) in ``ENV_BUTTON_KEYS`` order."""
        keys = np.asarray(keys)
        if keys.shape[-1:] != (len(ENV_BUTTON_KEYS),):
            raise ValueError(f"button array must have a last axis of {len(ENV_BUTTON_KEYS)}, got {keys.shape}")
        pressed = keys.astype(bool)
        ids = np.zeros(pressed.shape[:-1], dtype=np.int64)
        for (name, options), place in zip(BUTTON_GROUPS, self._place):
            choice = np.zeros(pressed.shape[:-1], dtype=np.int64)
            for j, opt in enumerate(options[1:], start=1):  # later options overwrite earlier ones
                choice = np.where(pressed[..., self._col[opt]], j, choice)
            if name in _CANCELLING_GROUPS:
                both = pressed[..., self._col[options[1]]] & pressed[..., self._col[options[2]]]
                choice = np.where(both, 0, choice)
            ids += choice * place
        return np.where(pressed[..., self._col["inventory"]], self.inventory_id, ids)

    def decode(self, ids: np.ndarray) -> np.ndarray:
        """Binary key arrays (..., 20) for joint ids."""
        ids = np.asarray(ids, dtype=np.int64)
        if ids.size and (ids.min() < 0 or ids.max() >= self.num_classes):
            raise ValueError(f"button id outside [0, {self.num_classes}): {ids.min()}..{ids.max()}")
        keys = np.zeros((*ids.shape, len(ENV_BUTTON_KEYS)), dtype=np.int64)
        is_inv = ids == self.inventory_id
        rest = np.where(is_inv, 0, ids)
        for (_, options), place, size in zip(BUTTON_GROUPS, self._place, self._sizes):
            choice = (rest // place) % size
            for j, opt in enumerate(options[1:], start=1):
                keys[..., self._col[opt]] = np.where(choice == j, 1, keys[..., self._col[opt]])
        keys[is_inv] = 0
        keys[..., self._col["inventory"]] = is_inv.astype(np.int64)
        return keys
