"""Learning curves from ``metrics.jsonl``: training and held-out dev records, against steps or CPU-minutes.

Why one reader: a run's ``metrics.jsonl`` holds two kinds of line, the training records of log steps
(``loss``, ``loss_<part>``, throughput) and the dev pass's records (``dev_loss``, ``dev_window_auroc``,
...; ``dev_pass.py``), possibly on the same step. ``vla_scripts/plot_metrics.py`` and the study report
read them through ``read_metrics`` and draw them with ``plot_runs``, so both show the same curves.

The x axis in minutes is the training loop's own clock: each training record's ``step_time_s`` times the
steps since the previous record, plus the dev passes' ``dev_seconds`` (start-up and checkpoints excluded),
i.e. the wall time this box spent on the run's steps. For a comparison of settings at equal cost.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class MetricsHistory:
    """The two kinds of record of one run, in file order, each with its ``minutes`` on the loop's clock."""

    train: list[dict] = field(default_factory=list)
    dev: list[dict] = field(default_factory=list)

    @property
    def last_train(self) -> dict:
        return self.train[-1] if self.train else {}


def read_metrics(path: str | Path) -> MetricsHistory:
    """``run_dir/metrics.jsonl`` (or the file itself) as a ``MetricsHistory``; an absent file is empty.

    A line that is not a JSON object is refused naming file:line (a half-written last line of a killed run is
    cut by the trainer's resume, never left in a finished run)."""
    path = Path(path)
    if path.is_dir():
        path = path / "metrics.jsonl"
    history = MetricsHistory()
    if not path.exists():
        return history
    seconds, previous_step = 0.0, 0
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as err:
            raise ValueError(f"{path}:{number}: not a JSON line ({err.msg})") from None
        if not isinstance(record, dict) or not isinstance(record.get("step"), int):
            raise ValueError(f"{path}:{number}: expected a JSON object with an integer 'step'")
        if "dev_loss" in record:
            seconds += float(record.get("dev_seconds") or 0.0)
            history.dev.append({**record, "minutes": seconds / 60.0})
        else:
            seconds += float(record.get("step_time_s", 0.0)) * max(record["step"] - previous_step, 0)
            previous_step = record["step"]
            history.train.append({**record, "minutes": seconds / 60.0})
    return history


#: the panels of ``plot_runs``: (title, record kind, key); a panel none of the runs has is left out
PANELS: tuple[tuple[str, str, str], ...] = (
    ("training loss", "train", "loss"),
    ("dev loss (held out)", "dev", "dev_loss"),
    ("dev window AUROC of s_t (held out)", "dev", "dev_window_auroc"),
    ("dev BPT accuracy at position 0", "dev", "dev_bpt_acc_pos0"),
    ("dev button loss (dashed: its task-lookup control)", "dev", "dev_loss_button"),
)
#: a panel's control line per run, read from the run's own dev records (``dev_pass.action_controls``)
CONTROLS = {"dev_loss_button": "dev_control_button_task"}


def plot_runs(runs: dict[str, str | Path], out: str | Path, x: str = "step", title: str = "") -> Path:
    """One PNG with training and dev curves of every run (``name -> run dir``), against ``step`` or ``minutes``."""
    if x not in ("step", "minutes"):
        raise ValueError(f"x: expected 'step' or 'minutes', got {x!r}")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    histories = {name: read_metrics(path) for name, path in runs.items()}
    panels = [p for p in PANELS if any(any(r.get(p[2]) is not None for r in getattr(h, p[1]))
                                       for h in histories.values())]
    if not panels:
        raise ValueError(f"no metrics to plot in {sorted(str(p) for p in runs.values())}")
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.6), squeeze=False)
    for ax, (panel_title, kind, key) in zip(axes[0], panels):
        for name, history in histories.items():
            rows = [r for r in getattr(history, kind) if r.get(key) is not None]
            if rows:
                line, = ax.plot([r[x] for r in rows], [r[key] for r in rows], marker="." if kind == "dev" else None,
                                label=name)
                control = rows[-1].get(CONTROLS.get(key, ""))
                if control is not None:
                    ax.axhline(control, color=line.get_color(), lw=0.8, ls="--")
        if key == "dev_window_auroc":
            ax.axhline(0.5, color="grey", lw=0.8, ls=":")
        ax.set_title(panel_title, fontsize=9)
        ax.set_xlabel("step" if x == "step" else "minutes of this box (training loop + dev passes)")
        ax.legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(out)
    return out
