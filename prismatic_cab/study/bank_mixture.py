"""The E1 banks' behaviour mixture: episodes and events per behaviour of the pool, and the share holding an event.

Why: issue 18 asks for banks drawn as an equal mixture over the behaviour pool with about half the episodes holding
an event, because that share p sets the always-fire floor 2p / (1 + p) every detector's F1 is read against. The
per-group table cannot show where p comes from; this one gives each behaviour's own success rate (the noised
experts succeed most of the time, the trained policies rarely), which is what a change of the pool moves. Read from
each bank's ``bank.json`` (every episode's behaviour), so it needs nothing beyond what the banks stage wrote. The
same split of Table 1's counts (recall and False Completion on the experts' and on the policies' episodes) says where
a row's false completions are made.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from prismatic_cab.eval.core.calibration_file import CalibrationFile
from prismatic_cab.eval.core.metrics import always_fire_f1, episode_indicators
from prismatic_cab.eval.core.scores_io import ScoreRecord
from prismatic_cab.eval.core.switching import triggers
from prismatic_cab.eval.detection.bank import Bank, read_bank_json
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


def behaviour_deal(bank: Bank) -> str | None:
    """How the bank's builder assigned behaviours (``bank_settings``' ``behaviour_deal``, kept in ``bank.json``);
    None for a bank built before the deal, whose episodes each drew one independently."""
    settings = read_bank_json(bank.root).get("settings")
    return settings.get("behaviour_deal") if isinstance(settings, dict) else None


def _assignment(deals: dict[str, str | None]) -> str:
    return "; ".join(f"{split}: " + ("dealt round-robin from the pool, an equal mixture" if deal else
                                     "drawn independently per episode (a bank built before the deal)")
                     for split, deal in deals.items())


def mixture_section(banks: dict[str, Bank], deals: dict[str, str | None]) -> list[str]:
    """Events per behaviour for each split's bank, the two kinds' subtotals, and each bank's share and floor;
    ``deals``: each split's ``behaviour_deal``."""
    rates = {split: per_behaviour(b) for split, b in banks.items()}
    labels = sorted({label for r in rates.values() for label in r}, key=_order)
    L = ["", "## Bank behaviour mixture (episodes with an event, per behaviour of the pool)", "",
         f"Behaviours -- {_assignment(deals)}. The share of episodes with an event, p, sets the always-fire F1 "
         f"2p / (1 + p); the issue asks for about half (here {pct(EVENT_SHARE_BAND[0])}-{pct(EVENT_SHARE_BAND[1])}%).",
         "",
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


KINDS = ("noised experts", "trained policies")


def kind_of(label: str) -> str:
    return KINDS[0] if is_expert(label) else KINDS[1]


@dataclass(frozen=True)
class KindOutcome:
    """One method on one kind of behaviour: events hit in the window (E1's recall) and no-event episodes fired on
    (its False Completion)."""

    hits: EventCount         # events = episodes with a trigger in the window, episodes = episodes with an event
    false: EventCount        # events = episodes with any trigger, episodes = episodes without an event


def e1_by_kind(records: list[ScoreRecord], calibration: CalibrationFile, bank: Bank,
               methods: list[str]) -> dict[str, dict[str, KindOutcome]]:
    """Each method's E1 outcomes split by the kind of behaviour that played the episode, under its frozen dev rule
    (``triggers`` and ``episode_indicators``: the very rule and indicators Table 1 counts)."""
    kinds = {e.recording: kind_of(behaviour_label(e.behaviour)) for e in bank.episodes}
    out = {}
    for method in methods:
        rule = calibration.entry(method).rule
        counts = {k: [0, 0, 0, 0] for k in KINDS}   # hit, events, fired, no-event
        for r in (r for r in records if r.method == method):
            if r.episode not in kinds:
                raise ValueError(f"{bank.root}: episode {r.episode!r} of the {method} scores is not in the bank")
            has_event, fired, hit = episode_indicators(triggers(r.scores, rule), r.t_star, calibration.delta)
            c = counts[kinds[r.episode]]
            if has_event:
                c[0], c[1] = c[0] + hit, c[1] + 1
            else:
                c[2], c[3] = c[2] + fired, c[3] + 1
        out[method] = {k: KindOutcome(EventCount(c[0], c[1]), EventCount(c[2], c[3])) for k, c in counts.items()}
    return out


def e1_by_kind_section(outcomes: dict[str, dict[str, KindOutcome]]) -> list[str]:
    """Table 1's rows with recall and False Completion on each kind's episodes (where the False Completions are)."""
    L = ["", "## E1 by behaviour (test bank, frozen dev rules: which episodes the events are missed and the false "
         "completions made on)", "",
         "Recall: events with a trigger in the window, of the events; False Completion: no-event episodes with any "
         "trigger, of those episodes; each on the episodes the noised experts played and on those the trained "
         "policies played.", "",
         "| method | " + " | ".join(f"recall, {k}" for k in KINDS) + " | " + " | ".join(
             f"False Completion, {k}" for k in KINDS) + " |", "|---|" + "---|" * (2 * len(KINDS))]
    for method, by in outcomes.items():
        L.append(f"| {method} | " + " | ".join(by[k].hits.cell() for k in KINDS) + " | "
                 + " | ".join(by[k].false.cell() for k in KINDS) + " |")
    return L
