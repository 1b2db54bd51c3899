"""The E1 banks' behaviour mixture: episodes and events per behaviour of the pool, and the share holding an event.

Why: issue 18 asks for banks drawn as an equal mixture over the behaviour pool with about half the episodes holding
an event, because that share p sets the always-fire floor 2p / (1 + p) every detector's F1 is read against. The
per-group table cannot show where p comes from; this one gives each behaviour's own success rate (the noised
experts succeed most of the time, the trained policies rarely), which is what a change of the pool moves. Read from
each bank's ``bank.json`` (every episode's behaviour), so it needs nothing beyond what the banks stage wrote.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from prismatic_cab.eval.core.metrics import always_fire_f1
from prismatic_cab.eval.detection.bank import Bank
from prismatic_cab.study.claims import pct
from prismatic_cab.study.presets import METHODS

#: "about half" as a band: the +-10 points the issue asks of the banks' CIs
EVENT_SHARE_BAND = (0.40, 0.60)


@dataclass(frozen=True)
class EventCount:
    """Episodes with an event among some episodes of a bank."""

    events: int
    episodes: int

    @property
    def share(self) -> float | None:
        return self.events / self.episodes if self.episodes else None

    def cell(self) -> str:
        return f"{self.events}/{self.episodes} ({pct(self.share)}%)" if self.episodes else "-"


def behaviour_label(entry: str) -> str:
    """``expert:0.1`` as it is; ``export:/.../exports/cab`` by its folder's name (the method)."""
    kind, _, arg = entry.partition(":")
    return Path(arg).name if kind == "export" else entry


def _order(label: str) -> tuple:
    """Experts by noise, then the methods in the tables' order, then anything else by name."""
    kind, _, arg = label.partition(":")
    if kind == "expert":
        return (0, float(arg), "")
    return (1, METHODS.index(label), "") if label in METHODS else (2, 0, label)


def is_expert(label: str) -> bool:
    return label.startswith("expert:")


def per_behaviour(bank: Bank) -> dict[str, EventCount]:
    """Each behaviour's episodes and events in ``bank``, in ``_order``."""
    counts: dict[str, list[int]] = {}
    for episode in bank.episodes:
        c = counts.setdefault(behaviour_label(episode.behaviour), [0, 0])
        c[0] += episode.t_star is not None
        c[1] += 1
    return {label: EventCount(*counts[label]) for label in sorted(counts, key=_order)}


def event_share(bank: Bank) -> EventCount:
    return EventCount(sum(e.t_star is not None for e in bank.episodes), len(bank.episodes))


def wilson_interval(count: EventCount, z: float = 1.959964) -> tuple[float, float] | None:
    """The 95% Wilson score interval of the share (the episodes are independent draws; no resampling needed)."""
    n = count.episodes
    if n == 0:
        return None
    p = count.events / n
    centre, half = (p + z * z / (2 * n)) / (1 + z * z / n), z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (
        1 + z * z / n)
    return centre - half, centre + half


def _subtotal(rates: dict[str, EventCount], expert: bool) -> EventCount:
    picked = [c for label, c in rates.items() if is_expert(label) == expert]
    return EventCount(sum(c.events for c in picked), sum(c.episodes for c in picked))


def mixture_section(banks: dict[str, Bank]) -> list[str]:
    """Events per behaviour for each split's bank, the two kinds' subtotals, and each bank's share and floor."""
    rates = {split: per_behaviour(b) for split, b in banks.items()}
    labels = sorted({label for r in rates.values() for label in r}, key=_order)
    L = ["", "## Bank behaviour mixture (episodes with an event, per behaviour of the pool)", "",
         "Each episode's behaviour is drawn uniformly from the pool; the share of episodes with an event, p, sets the "
         "always-fire F1 2p / (1 + p). The issue asks for about half (here "
         f"{pct(EVENT_SHARE_BAND[0])}-{pct(EVENT_SHARE_BAND[1])}%).", "",
         "| behaviour | " + " | ".join(rates) + " |", "|---|" + "---|" * len(rates)]
    L += [f"| {label} | " + " | ".join(r[label].cell() if label in r else "-" for r in rates.values()) + " |"
          for label in labels]
    L.append("| noised experts | " + " | ".join(_subtotal(r, True).cell() for r in rates.values()) + " |")
    L.append("| trained policies and others | " + " | ".join(_subtotal(r, False).cell() for r in rates.values())
             + " |")
    shares = {split: event_share(b) for split, b in banks.items()}
    L.append("| **all** | " + " | ".join(f"**{c.cell()}**" for c in shares.values()) + " |")
    L += ["", "Always-fire F1 from p: " + "; ".join(
        f"{split} {pct(always_fire_f1(c.events, c.episodes))}" for split, c in shares.items() if c.episodes) + "."]
    return L
