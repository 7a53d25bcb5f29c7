"""Rerun every deterministic closed-loop figure quoted in docs/ and compare it with the doc.

The figures are data: docs/reproduce.toml lists each one (the command that makes it, the docs
that quote it, how its output is rendered, the tolerance). Each doc quotes a figure inside a
marked block, ``<!-- reproduce:NAME -->`` … ``<!-- /reproduce:NAME -->``, whose text is this
script's rendering of the command's output: the docs are generated, not typed.

Run: ``make reproduce`` (every figure), ``make reproduce ONLY=NAME`` (one),
``make reproduce WRITE=1`` (regenerate the blocks instead of failing), i.e.
``python tests/bench/reproduce.py [--only NAME] [--write] [--manifest FILE]``.
One line per figure and doc: ``matches`` or ``differs`` (the cell, the quoted and the new
value); exit code 1 if any differs, 2 on bad input (a manifest entry without its block, a
block without an entry), nothing written then. docs/reproduce.md says more.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
import tomllib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from hcsf.files import write_atomic

ROOT = Path(__file__).resolve().parents[2]
MANIFEST = ROOT / "docs" / "reproduce.toml"
BLOCK = re.compile(
    r"^<!-- reproduce:(?P<name>[\w.-]+) -->\n(?P<body>.*?)^<!-- /reproduce:(?P=name) -->$",
    re.DOTALL | re.MULTILINE,
)
"""A block: its marks alone on their lines (a mark quoted in code or indented is not one)."""
MARK = re.compile(r"^<!-- (/?)reproduce:([\w.-]+) -->$", re.MULTILINE)
WINDOW_LABELS = {
    "share_0_0.5s": "0–0.5 s before",
    "share_0.5_1s": "0.5–1 s",
    "share_1_2s": "1–2 s",
    "share_2_4s": "2–4 s",
    "share_far": "> 4 s from any failure",
}
"""warnings.csv's share columns as the blocks head them."""
NUMBER = re.compile(r"^[+−-]?\d[\d,]*(\.\d+)?%?$")


class ReproduceError(Exception):
    """Bad input: a manifest or a doc that does not say what the script needs."""


@dataclass(frozen=True)
class Figure:
    """One manifest entry: a command, the docs quoting its output and how it is rendered."""

    name: str
    command: list[str]
    output: list[str]
    render: str
    docs: list[str]
    tolerance: str | float
    cost_s: float | None


# ---------------------------------------------------------------------------- the manifest


def load_manifest(path: Path) -> list[Figure]:
    """The figures of docs/reproduce.toml, each entry checked for its keys."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ReproduceError(f"{path}: cannot read the manifest: {exc}") from exc
    figures = []
    for entry in data.get("figure", []):
        name = entry.get("name", "?")
        missing = [k for k in ("name", "command", "output", "render", "docs") if k not in entry]
        if missing:
            raise ReproduceError(f"{path}: figure {name!r} lacks {', '.join(missing)}")
        if entry["render"] not in RENDERERS:
            raise ReproduceError(
                f"{path}: figure {name!r}: unknown render {entry['render']!r}"
                f" (known: {', '.join(RENDERERS)})"
            )
        tolerance = entry.get("tolerance", "exact")
        if tolerance != "exact" and not isinstance(tolerance, int | float):
            raise ReproduceError(f"{path}: figure {name!r}: tolerance must be 'exact' or a number")
        figures.append(
            Figure(
                name=name,
                command=list(entry["command"]),
                output=list(entry["output"]),
                render=entry["render"],
                docs=list(entry["docs"]),
                tolerance=tolerance,
                cost_s=entry.get("cost_s"),
            )
        )
    names = [f.name for f in figures]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ReproduceError(f"{path}: figure {twice[0]!r} listed twice")
    return figures


def blocks(text: str, doc: str) -> dict[str, str]:
    """name → body of every marked block of one doc; an unclosed or repeated mark is refused."""
    found: dict[str, str] = {}
    for match in BLOCK.finditer(text):
        if match["name"] in found:
            raise ReproduceError(f"{doc}: block {match['name']!r} appears twice")
        found[match["name"]] = match["body"]
    opened = [m[2] for m in MARK.finditer(text) if not m[1]]
    for name in opened:
        if name not in found:
            raise ReproduceError(f"{doc}: block {name!r} is not closed")
    return found


def check_pairs(figures: list[Figure], root: Path) -> dict[str, dict[str, str]]:
    """doc → its blocks, once every entry has its block in each of its docs and every block
    of docs/*.md (and of the docs the manifest names) has an entry."""
    paths = {p.relative_to(root).as_posix() for p in (root / "docs").glob("*.md")}
    paths |= {doc for f in figures for doc in f.docs}
    texts: dict[str, dict[str, str]] = {}
    for doc in sorted(paths):
        try:
            texts[doc] = blocks((root / doc).read_text(encoding="utf-8"), doc)
        except OSError as exc:
            raise ReproduceError(f"{doc}: cannot read it: {exc.strerror}") from exc
    for figure in figures:
        for doc in figure.docs:
            if figure.name not in texts[doc]:
                raise ReproduceError(
                    f"figure {figure.name!r}: {doc} has no block <!-- reproduce:{figure.name} -->"
                )
    known = {f.name: f.docs for f in figures}
    for doc, found in texts.items():
        for name in found:
            if name not in known:
                raise ReproduceError(f"{doc}: block {name!r} has no entry in the manifest")
            if doc not in known[name]:
                raise ReproduceError(
                    f"{doc}: block {name!r} is not among the docs its manifest entry names"
                )
    return texts


# ---------------------------------------------------------------------------- comparing


def cells(body: str) -> dict[str, str]:
    """The values of a block by a readable key: a table cell as ``row / column`` (prefixed
    with the table's first heading where an earlier table has that key), any other line as
    ``line N``."""
    out: dict[str, str] = {}
    header: list[str] | None = None
    for number, line in enumerate(body.splitlines(), start=1):
        if not line.startswith("|"):
            header = None
            if line.strip():
                out[f"line {number}"] = line.strip()
            continue
        row = [c.strip() for c in line.strip().strip("|").split("|")]
        if header is None:
            header = row
        elif not set("".join(row)) <= set("-: "):
            for column, value in zip(header[1:], row[1:], strict=False):
                key = f"{row[0]} / {column}"
                out[f"{header[0]}: {key}" if key in out else key] = value
    return out


def same(quoted: str, new: str, tolerance: str | float) -> bool:
    """Whether a quoted value matches the new one: exactly, or within an absolute tolerance
    where both are numbers."""
    if quoted == new or tolerance == "exact":
        return quoted == new
    if not (NUMBER.match(quoted) and NUMBER.match(new)):
        return False
    return abs(_value(quoted) - _value(new)) <= float(tolerance)


def _value(text: str) -> float:
    """A quoted number as a float: thousands commas, a percent sign, a minus sign (−) read."""
    return float(text.replace(",", "").replace("%", "").replace("−", "-"))


def compare(figure: Figure, doc: str, quoted: str, new: str) -> tuple[bool, str]:
    """One line: ``matches`` or ``differs`` naming the figure, the doc, and the first cell
    that differs with its quoted and new value (and how many more do)."""
    old, now = cells(quoted), cells(new)
    keys = list(dict.fromkeys([*now, *old]))
    diffs = [
        k for k in keys if not same(old.get(k, "(none)"), now.get(k, "(none)"), figure.tolerance)
    ]
    if not diffs:
        return True, f"matches: {figure.name} in {doc} ({len(now)} values)"
    first = diffs[0]
    more = f" (and {len(diffs) - 1} more of {len(keys)})" if len(diffs) > 1 else ""
    return False, (
        f"differs: {figure.name} in {doc}: {first}: quoted {old.get(first, '(none)')},"
        f" new {now.get(first, '(none)')}{more}"
    )


def replace_block(text: str, name: str, body: str) -> str:
    """The doc's text with block ``name`` (its marks alone on their lines) holding ``body``."""
    match = next(m for m in BLOCK.finditer(text) if m["name"] == name)
    return text[: match.start("body")] + body + text[match.end("body") :]


# ---------------------------------------------------------------------------- rendering


def _pct(v: float) -> str:
    """A share as a percentage with one decimal."""
    return "-" if pd.isna(v) else f"{100 * v:.1f}%"


def _num(v: float, digits: int) -> str:
    """A number with ``digits`` decimals, ``-`` when missing."""
    return "-" if pd.isna(v) else f"{v:.{digits}f}"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    """A Markdown table's lines."""
    return [
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
        *("| " + " | ".join(r) + " |" for r in rows),
    ]


def render_filters(out: Path) -> list[str]:
    """``hcsf evaluate-filters``' filters.csv and warnings.csv: each condition's figures by
    skill and pooled, the cut against unassisted, and HCSF's constraint before failures
    (latency columns left out: wall time, not deterministic)."""
    table = pd.read_csv(out / "filters.csv", keep_default_na=False, na_values=[""])
    pooled = table.groupby("condition", sort=False).mean(numeric_only=True)
    none = pooled.loc["unassisted", "failures_per_min"] if "unassisted" in pooled.index else None
    n_skills = table["skill"].nunique()
    rows = []
    for (code, skill), r in _with_pooled(table, pooled):
        cut = (
            "-" if none is None or code == "unassisted" else _pct(1 - r["failures_per_min"] / none)
        )
        count = r["failures_per_min"] * r["minutes"] * (1 if skill != "pooled" else n_skills)
        rows.append(
            [
                f"{code}, skill {skill}",
                f"{count:.0f}",
                _num(r["failures_per_min"], 3),
                cut,
                _pct(r["intervention_rate"]),
                _num(r["im_mean"], 4),
                _num(r["id_mean"], 3),
                _num(r["jerk_mean"], 2),
                _pct(r["failures_warned"]),
                _num(r["warning_median_s"], 2),
            ]
        )
    header = ["condition, skill", "failures", "failures/min", "cut vs unassisted", "intervention rate",
              "mean I.M.", "mean I.D.", "mean jerk (m/s³)", "failures warned",
              "warning median (s)"]  # fmt: skip
    lines = _table(header, rows)
    warnings = pd.read_csv(out / "warnings.csv", keep_default_na=False, na_values=[""])
    shares = [c for c in warnings.columns if c.startswith("share_")]
    wrows = [
        [
            f"{r['alarm']}, skill {r['skill']}",
            str(int(r["failures"])),
            *(_pct(r[c]) for c in shares),
        ]
        for _, r in warnings.iterrows()
    ]
    windows = [WINDOW_LABELS.get(c, c) for c in shares]
    return [*lines, "", *_table(["alarm on unassisted drives", "failures", *windows], wrows)]


def _with_pooled(
    table: pd.DataFrame, pooled: pd.DataFrame
) -> Iterator[tuple[tuple[str, str], pd.Series]]:
    """Each condition's rows by skill, then its mean over the skills (``skill pooled``)."""
    for code in pooled.index:
        for _, r in table[table["condition"] == code].iterrows():
            yield (code, str(r["skill"])), r
        if table["skill"].nunique() > 1:
            yield (code, "pooled"), pooled.loc[code]


def render_sweep(out: Path) -> list[str]:
    """``--gamma-sweep``'s gamma_sweep.csv by γ, and the paper's trend by Spearman's ρ."""
    from hcsf_analysis.filter_report import sweep_against_paper

    sweep = pd.read_csv(out / "gamma_sweep.csv")
    rows = [
        [
            f"{r['gamma']:.1f}",
            _num(r["im_mean"], 4),
            _num(r["id_mean"], 4),
            _num(r["jerk_mean"], 2),
            _pct(r["intervention_rate"]),
            _num(r["failures_per_min"], 3),
        ]
        for _, r in sweep.iterrows()
    ]
    header = ["γ", "mean I.M.", "mean I.D. (all steps)", "mean jerk (m/s³)",
              "intervention rate", "failures/min"]  # fmt: skip
    trend = [
        f"- {claim}: {'met' if met else 'not met' if met is False else 'n/a'}, {figures}"
        for claim, met, figures in sweep_against_paper(sweep)
    ]
    return [*_table(header, rows), "", *trend]


def render_handover(out: Path) -> list[str]:
    """tests/bench/bench_handover.py's handover.json: the bound and the windows before the
    failures HCSF missed."""
    data = json.loads((out / "handover.json").read_text(encoding="utf-8"))
    bound = [
        [code, _num(r["failures_per_min"], 3), _pct(r["cut"])] for code, r in data["bound"].items()
    ]
    h = data["handover"]
    windows = [
        [
            key.strip("(]").replace(", ", "–"),
            _pct(r["v_le0"]),
            _pct(r["acted"]),
            _num(r["lam_mean"], 2),
            _pct(r["fallback"]),
            _num(r["margin_median"], 1),
            _num(r["speed_median"], 1),
        ]
        for key, r in h["windows"].items()
    ]
    return [
        *_table(["condition (skills 1–3 pooled, seed 0)", "failures/min", "cut"], bound),
        "",
        f"HCSF (γ = 0.7), 4 drivers per skill, seed 7: {h['failures']} failures in"
        f" {h['driver_minutes']:g} driver-minutes; {_pct(h['steer_error_in_last_second'])}"
        " start with a steering increment of 0.7 or more in the last second.",
        "",
        *_table(
            [
                "seconds before the failure",
                "V ≤ 0",
                "HCSF acting, λ > 0",
                "mean λ",
                "fallback applied, λ = 1",
                "median margin (m)",
                "median speed (m/s)",
            ],
            windows,
        ),
    ]


RENDERERS: dict[str, Callable[[Path], list[str]]] = {
    "filters": render_filters,
    "gamma_sweep": render_sweep,
    "handover": render_handover,
}


# ---------------------------------------------------------------------------- running


def argv(command: list[str], out: Path) -> list[str]:
    """The process to start: ``hcsf`` as ``python -m hcsf.cli``, a ``.py`` script with this
    Python; ``{out}`` is the folder the output goes to."""
    args = [a.replace("{out}", str(out)) for a in command]
    if args[0] == "hcsf":
        return [sys.executable, "-m", "hcsf.cli", *args[1:]]
    if args[0].endswith(".py"):
        return [sys.executable, str(ROOT / args[0]), *args[1:]]
    return args


def shown(command: list[str]) -> str:
    """The command as the block's first line quotes it."""
    return " ".join(a.replace("{out}", "DIR") for a in command)


def rerun(figure: Figure) -> tuple[str, float]:
    """Run the figure's command into a temporary folder and render the block's body."""
    with tempfile.TemporaryDirectory(prefix=f"reproduce-{figure.name}-") as tmp:
        out = Path(tmp)
        t0 = time.perf_counter()
        done = subprocess.run(argv(figure.command, out), cwd=ROOT, capture_output=True, text=True)
        took = time.perf_counter() - t0
        if done.returncode != 0:
            last = (done.stderr.strip() or done.stdout.strip()).splitlines()[-1:] or ["?"]
            raise ReproduceError(
                f"figure {figure.name!r}: {shown(figure.command)} failed"
                f" (exit {done.returncode}): {last[0]}"
            )
        lines = RENDERERS[figure.render](out)
    head = f"Generated by `make reproduce` from `{shown(figure.command)}`; do not edit by hand."
    return "\n".join([head, "", *lines]) + "\n", took


def reproduce(manifest: Path, only: str | None, write: bool, root: Path = ROOT) -> int:
    """Rerun the figures (or one), print a line per figure and doc; 0 when all match (or were
    written), 1 when one differs. Bad input raises `ReproduceError` before anything runs."""
    figures = load_manifest(manifest)
    texts = check_pairs(figures, root)
    if only is not None:
        figures = [f for f in figures if f.name == only]
        if not figures:
            raise ReproduceError(f"no figure named {only!r} in {manifest}")
    status = 0
    for figure in figures:
        body, took = rerun(figure)
        for doc in figure.docs:
            ok, line = compare(figure, doc, texts[doc][figure.name], body)
            print(f"{line} [{took:.0f} s]", flush=True)
            if ok:
                continue
            if write:
                path = root / doc
                write_atomic(
                    path, replace_block(path.read_text(encoding="utf-8"), figure.name, body)
                )
                print(f"wrote: {figure.name} in {doc}", flush=True)
            else:
                status = 1
    return status


def main(args: list[str] | None = None) -> int:
    """The command line: one line per figure; exit 1 if one differs, 2 on bad input."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--manifest", type=Path, default=MANIFEST)
    parser.add_argument("--root", type=Path, default=ROOT, help="the folder docs/ paths are in")
    parser.add_argument("--only", default=None, help="one figure by name")
    parser.add_argument("--write", action="store_true", help="regenerate the blocks that differ")
    ns = parser.parse_args(args)
    try:
        return reproduce(ns.manifest, ns.only, ns.write, ns.root)
    except ReproduceError as exc:
        print(f"reproduce: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
