"""Issue 18's targets for the study, each measured value beside its goal, computed from the results files.

Why a table of its own: the issue sets goals a reader must be able to check at a glance (CaB/full's detection, every
method above the constant control, the policies' Single-SR and Composite-SR), and a missed goal is a finding to
report with its numbers, not to leave out. "met" reads the point value; "CI clears" says whether the whole 95% CI
lies on the goal's side (for the control comparison the paired difference's CI must lie above 0, which is the goal
itself). The goals are the issue's: about half of the test bank's episodes holding an event (40-60%); CaB/full step
AUROC >= 0.90, E1 F1 >= 85, False Completion <= 20, one-shot F1 >= 70 (paper 90.5 / 13.4 for F1 / False
Completion); Single-SR >= 50% with a CI of at most +-10 points; learned-control Composite-SR > 0 under CD.
"""

from __future__ import annotations

from dataclasses import dataclass

from prismatic_cab.eval.closed_loop.e2_types import E2Results
from prismatic_cab.eval.core.results import E1Results
from prismatic_cab.study.bank_mixture import EVENT_SHARE_BAND, EventCount, wilson_interval
from prismatic_cab.study.claims import method_key, pct, with_ci
from prismatic_cab.study.presets import BPT_METHODS, METHODS


@dataclass(frozen=True)
class Target:
    """One goal: its ledger key, what (as the table shows it), the goal as text, the measured value and CI, and
    the two readings. ``key`` is ``what`` without the parts that change between studies (episode counts, "paired",
    "learned control"): the name a lever ledger (``study.levers``) files a lever under."""

    key: str
    what: str
    goal: str
    value: float | None
    ci: list | None
    met: bool | None        # None: not measured
    ci_clears: bool | None
    band: tuple[float, float] | None = None   # a two-sided goal (low, high) in the value's units; None: one-sided

    def row(self, percent: bool = True) -> str:
        shown = with_ci(self.value, self.ci) if percent else (
            "n/a" if self.value is None else f"{self.value:.3f}" + (
                f" [{self.ci[0]:.3f}, {self.ci[1]:.3f}]" if self.ci and None not in self.ci else ""))
        return f"| {self.what} | {self.goal} | {shown} | {_yes(self.met)} | {_yes(self.ci_clears)} |"


def _yes(flag: bool | None) -> str:
    return "n/a" if flag is None else ("yes" if flag else "**no**")


def _at_least(key: str, what: str, goal: float, cell: tuple, percent: bool = True, strict: bool = False) -> Target:
    value, ci = cell
    shown = pct(goal) if percent else f"{goal:.2f}"
    if value is None:
        return Target(key, what, (">" if strict else ">=") + f" {shown}", None, None, None, None)
    low = ci[0] if ci and ci[0] is not None else None
    ok = value > goal if strict else value >= goal
    clears = None if low is None else (low > goal if strict else low >= goal)
    return Target(key, what, (">" if strict else ">=") + f" {shown}", value, ci, ok, clears)


def _at_most(key: str, goal: float, cell: tuple) -> Target:
    value, ci = cell
    if value is None:
        return Target(key, key, f"<= {pct(goal)}", None, None, None, None)
    high = ci[1] if ci and ci[1] is not None else None
    return Target(key, key, f"<= {pct(goal)}", value, ci, value <= goal, None if high is None else high <= goal)


def detection_targets(e1: E1Results) -> list[tuple[Target, bool]]:
    """CaB/full on the test bank; each with whether it is shown in percent."""
    row = e1.row(method_key(e1, "cab", "full"))
    auroc, f1 = "cab/full step AUROC", "cab/full E1 F1"
    return [(_at_least(auroc, auroc, 0.90, (row.test.step_auroc, row.ci_of("step_auroc")), percent=False), False),
            (_at_least(f1, f1, 0.85, (row.test.f1, row.ci_of("f1"))), True),
            (_at_most("cab/full False Completion", 0.20, (row.test.false_completion, row.ci_of("false_completion"))),
             True),
            (_at_least("cab/full one-shot F1", "cab/full one-shot F1", 0.70,
                       (row.test.oneshot.f1, row.ci_of("oneshot_f1"))), True)]


def control_targets(e1: E1Results, controls: dict[str, dict]) -> list[tuple[Target, bool]]:
    """Every method's paired F1 difference against the constant control (``versus_controls``'s rows)."""
    out = []
    for m in METHODS:
        key = str(method_key(e1, m))
        diff = controls[key]["minus_constant"]["f1"]
        low = diff["ci"][0]
        out.append((Target(f"{key} F1 minus constant", f"{key} F1 minus constant (paired)", "CI above 0",
                           diff["diff"], diff["ci"],
                           diff["diff"] > 0, None if low is None else low > 0), True))
    return out


def policy_targets(e2: E2Results, e2_single: E2Results) -> list[tuple[Target, bool]]:
    """Single-SR of each method (goal 50%, CI half-width <= 10 points) and the BPT methods' Composite-SR under CD."""
    out = []
    for m in METHODS:
        entry = e2_single.entry(m, "fs")
        if entry is None:
            continue
        value, ci = entry.cell("single_sr")
        out.append((_at_least(f"{m} Single-SR", f"{m} Single-SR ({entry.n_single} episodes)", 0.50, (value, ci)),
                    True))
        if value is not None and ci and None not in ci:
            half = (ci[1] - ci[0]) / 2
            width = f"{m} Single-SR CI half-width"
            out.append((Target(width, width, "<= 10.0", half, None, half <= 0.10, None), True))
    for m in BPT_METHODS:
        entry = e2.entry(m, "cd")
        cell = (None, None) if entry is None else entry.cell("composite_sr")
        out.append((_at_least(f"{m} Composite-SR, CD", f"{m} Composite-SR, CD, learned control", 0.0, cell,
                              strict=True), True))
    return out


def bank_target(test: EventCount) -> Target:
    """The test bank's share of episodes with an event, about half (``EVENT_SHARE_BAND``); its CI is the Wilson
    interval (the episodes' behaviours are independent draws from the pool), "clears" when it lies in the band."""
    low, high = EVENT_SHARE_BAND
    key = "test bank episodes with an event"
    goal = f"{pct(low)}-{pct(high)} (about half)"
    if not test.episodes:
        return Target(key, key, goal, None, None, None, None, EVENT_SHARE_BAND)
    ci = wilson_interval(test)
    return Target(key, f"{key} ({test.events}/{test.episodes})", goal, test.share, list(ci),
                  low <= test.share <= high, low <= ci[0] and ci[1] <= high, EVENT_SHARE_BAND)


def target_rows(e1: E1Results, controls: dict[str, dict], e2: E2Results, e2_single: E2Results,
                test_bank: EventCount | None = None) -> list[tuple[Target, bool]]:
    """Every goal of the study, each with whether it is shown in percent (the table's order); the bank's share
    first when ``test_bank`` is given."""
    bank = [] if test_bank is None else [(bank_target(test_bank), True)]
    return [*bank, *detection_targets(e1), *control_targets(e1, controls), *policy_targets(e2, e2_single)]


def targets_section(rows: list[tuple[Target, bool]]) -> list[str]:
    L = ["", "## Issue 18's targets (test bank and learned control; 95% CIs)", "",
         "\"met\" reads the point value, \"CI clears\" whether the whole CI is on the goal's side. Rates in percent; "
         "step AUROC as a fraction.", "", "| target | goal | measured | met | CI clears |", "|---|---|---|---|---|"]
    L += [t.row(percent) for t, percent in rows]
    missed = sum(t.met is False for t, _ in rows)
    return L + ["", f"{len(rows) - missed} of {len(rows)} goals met at the point value; {missed} missed."]
