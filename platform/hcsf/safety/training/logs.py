"""The training log (one CSV row per logging window) and its plotly HTML report."""

from __future__ import annotations

import csv
from pathlib import Path

COLUMNS = (
    "env_steps",
    "grad_steps",
    "wall_s",
    "env_steps_per_s",
    "grad_steps_per_s",
    "failure_rate",
    "train_episodes",
    "failures",
    "critic_loss",
    "actor_loss",
    "alpha",
    "mean_q",
    "discount",
    "buffer_size",
)


class CsvLog:
    """Appends rows to ``path``; on resume, first drops rows logged after the checkpoint.

    Parameters
    ----------
    path : Path
    resume_env_steps : int or None
        When resuming, the checkpoint's step counter: rows beyond it are removed, so the log
        continues exactly where the restored run was.
    """

    def __init__(self, path: Path, resume_env_steps: int | None = None) -> None:
        self.path = path
        rows = read_log(path) if resume_env_steps is not None and path.exists() else []
        rows = [r for r in rows if r["env_steps"] <= (resume_env_steps or 0)]
        with open(path, "w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, COLUMNS)
            writer.writeheader()
            for r in rows:
                writer.writerow({k: _fmt(r[k]) for k in COLUMNS})

    def write(self, row: dict[str, float]) -> None:
        """Append one row (every column in COLUMNS) and flush it to disk."""
        with open(self.path, "a", newline="", encoding="utf-8") as fh:
            csv.DictWriter(fh, COLUMNS).writerow({k: _fmt(row[k]) for k in COLUMNS})


def _fmt(v: float) -> str:
    return str(int(v)) if float(v).is_integer() and abs(v) < 1e15 else f"{float(v):.6g}"


def read_log(path: Path) -> list[dict[str, float]]:
    """The rows of a training log, as floats."""
    with open(path, newline="", encoding="utf-8") as fh:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def write_report(log_path: Path, out: Path, title: str = "Safety monitor training") -> Path:
    """An HTML page of the log's curves (losses, α, mean Q, failure rate, throughput)."""
    from plotly.subplots import make_subplots

    rows = read_log(log_path)
    x = [r["env_steps"] for r in rows]
    panels = (
        ("critic_loss", "critic loss (sum of both MSEs)"),
        ("actor_loss", "actor loss"),
        ("alpha", "α (entropy temperature)"),
        ("mean_q", "mean Q on minibatches"),
        ("failure_rate", "failure rate of training-phase episodes"),
        ("env_steps_per_s", "environment steps / s"),
        ("grad_steps_per_s", "gradient steps / s"),
        ("discount", "γ (discount)"),
    )
    fig = make_subplots(rows=4, cols=2, subplot_titles=[t for _, t in panels])
    for i, (key, label) in enumerate(panels):
        fig.add_scatter(x=x, y=[r[key] for r in rows], name=label, row=i // 2 + 1, col=i % 2 + 1)
        fig.update_xaxes(title_text="environment steps", row=i // 2 + 1, col=i % 2 + 1)
    fig.update_layout(title=title, height=1200, showlegend=False)
    fig.write_html(out, include_plotlyjs=True, full_html=True)
    return out
