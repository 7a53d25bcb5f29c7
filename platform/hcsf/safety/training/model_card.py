"""The model card of a monitor: what it was trained for and how, and how well it does.

Built from the monitor file's own metadata (config, steps, wall time, machine) and an
evaluation (`evaluate.EvalResult`), so the card always describes the file it sits beside.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from hcsf.safety.monitor import SafetyMonitor
from hcsf.safety.shaping import monitor_shaping
from hcsf.safety.training.config import departures
from hcsf.safety.training.evaluate import EvalResult, format_kinds, format_share, format_table


def _config_rows(config: dict[str, object]) -> list[str]:
    return [f"| `{key}` | `{value}` |" for key, value in sorted(config.items())]


def _shaping_line(training: dict[str, object]) -> str:
    """The margin shaping of the run, and whether it departs from the paper's plain margin."""
    shaping = monitor_shaping(training)
    if shaping.kind == "raw":
        return "the paper's plain margin g (V in metres)"
    return f"`{shaping.kind}` (departs from the paper; V's unit: {shaping.unit})"


def _shaping_departures(training: dict[str, object]) -> list[str]:
    """The departure lines of a shaped run (none for the paper's plain margin): the shaping
    itself, and Q_term, which then counts in V's shaped units."""
    shaping = monitor_shaping(training)
    if shaping.kind == "raw":
        return []
    config = dict(training.get("config", {}))
    size = (
        f"cap {shaping.cap_m:g} m" if shaping.kind == "capped" else f"scale {shaping.scale_m:g} m"
    )
    return [
        f"- `margin_shaping`: paper: the plain margin g in the safety Bellman equation; here "
        f"`{shaping.kind}` ({size}, failure value {shaping.failure_value:g}), "
        "a transform that keeps the sign of g and so the failure set, chosen so that V warns "
        "seconds rather than a fraction of a second before a failure at the paper's gamma "
        '(docs/training.md, "Margin shaping"); every evaluation still counts a failure as '
        "g < 0 of the raw margin.",
        f"- `init_q_term`: the initialization phase's Q_term in V's shaped units, "
        f"{config.get('init_q_term', '?')} (2 on the plain margin).",
    ]


def _novice_departures(training: dict[str, object]) -> list[str]:
    """The departure line of a run whose warmups a synthetic novice drove in part (none for
    the paper's expert warmups)."""
    config = dict(training.get("config", {}))
    share = float(config.get("warmup_p_novice", 0.0))
    if share <= 0:
        return []
    skills = [str(k) for k in config.get("warmup_novice_skills", [])]
    which = ", ".join(skills[:-1]) + f" or {skills[-1]}" if len(skills) > 1 else skills[0]
    return [
        "- `warmup_p_novice`: paper: the warmup is driven by its two experts (nominal and "
        f"overtaking); here {share:.0%} of the warmups by a synthetic novice of skill {which} "
        "(hcsf.sim.drivers.SyntheticDriver), so that the states novices' errors lead to are "
        'in the training data (docs/training.md, "Novice warmups").'
    ]


def _averaging_departures(training: dict[str, object]) -> list[str]:
    """The departure line of a monitor whose weights average several checkpoints (none for
    one checkpoint's networks, the paper's)."""
    names = list(training.get("averaged_from", []))  # type: ignore[call-overload]
    if len(names) < 2:
        return []
    return [
        "- `monitor_average_checkpoints`: paper: the monitor is the trained networks; here the "
        f"element-wise mean of the critic and policy weights of the run's {len(names)} newest "
        f"checkpoints ({names[0]} to {names[-1]}; stochastic weight averaging), because "
        "single checkpoints of one run differ by 20 points of failure cut "
        '(docs/training.md, "Averaging checkpoints").'
    ]


def render_model_card(monitor: SafetyMonitor, path: Path, result: EvalResult) -> str:
    """Markdown for the monitor file at ``path`` and its evaluation ``result``."""
    info = monitor.info
    t = info.training
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    wall = float(t.get("wall_s", 0.0))
    env_steps, grad_steps = int(t.get("env_steps", 0)), int(t.get("grad_steps", 0))
    rate = (
        f"{env_steps / wall:,.0f} environment steps/s, {grad_steps / wall:,.1f} gradient steps/s"
        if wall > 0
        else "throughput unknown (no wall time recorded)"
    )
    d = result.drawn
    lines = [
        f"# Model card: `{path.name}`",
        "",
        "The learned safety monitor (twin safety critics Q(x, u) and the fallback policy)",
        "that the HCSF and LRSF filters use by default. Method: docs/training.md.",
        "",
        "## What it is for",
        "",
        f"- car `{info.car_id}`, track `{info.track_id}`, observation layout "
        f"`{info.obs_layout_id}` (hash `{info.obs_layout_hash[:16]}…`), "
        f"{info.obs_dim} inputs, {info.action_dim} action channels (increments);",
        f"- networks: hidden layers {list(info.hidden)} (ReLU) for both twins and the policy;",
        f"- file: {path.stat().st_size / 1e6:.2f} MB, sha256 `{digest}`.",
        "",
        "Loading checks the layout id and hash, the dimensions, the car and the track, and",
        "refuses any mismatch. On another track or car, train a new monitor.",
        "",
        "It was trained in the embedded simulator (`hcsf.sim`: its car model on this track),",
        "not in Assetto Corsa: on the game, its Q and V are the embedded car's estimates for",
        'the game\'s state (docs/rig.md, "Monitors per track").',
        "",
        "## Training run",
        "",
        f"- environment steps: {env_steps:,}; gradient steps: {grad_steps:,};",
        f"- wall time: {wall:,.0f} s ({wall / 60:.1f} min), {rate};",
        f"- machine: {t.get('machine', '?')}; torch {t.get('torch', '?')};",
        f"- margin the critic target read: {_shaping_line(t)};",
        "- produced by `hcsf train`, with this configuration (the run's `config.json`):",
        "",
        "| key | value |",
        "|---|---|",
        *_config_rows(dict(t.get("config", {}))),
        "",
        "### Departures from the paper",
        "",
        *[f"- `{key}`: {why}." for key, why in departures(t.get("config")).items()],
        *_shaping_departures(t),
        *_novice_departures(t),
        *_averaging_departures(t),
        "",
        "## Evaluation (`hcsf evaluate-monitor`)",
        "",
        f"From {result.states} dangerous-but-recoverable start states drawn by the",
        f"initialization phase ({d.get('states', '?')} dangerous states drawn in all), the",
        f"fallback policy drove {result.horizon_s:g} s from each:",
        "",
        f"- **fallback failure rate: {result.failure_rate:.1%}** (goal ≤ 2%);",
        f"- **V sign accuracy: {result.sign_accuracy:.1%}** (goal ≥ 95%);",
        f"- failing starts that V called unsafe: {format_share(result.unsafe_recall)};",
        f"- how the fallback failed: {format_kinds(result.failure_kinds)};",
    ]
    if d:
        lines += [
            f"- over every dangerous state drawn: fallback failure rate {d['failure_rate']:.1%},"
            f" V sign accuracy {d['sign_accuracy']:.1%}, recoverable {d['recoverable_share']:.1%}.",
        ]
    lines += ["", "```", format_table(result), "```", ""]
    return "\n".join(lines)
