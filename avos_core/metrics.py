"""CityAVOS metrics (SR, SPL, MSS, NE) and the paper's Table 2 layout.

SR  = share of episodes that succeeded (percent).
SPL = mean of S_i * l_i / max(p_i, l_i) (Anderson et al. 2018), percent; l = optimal path
      length, p = path flown. Episodes without a known l count as SPL 0 and are reported in
      ``spl_missing``.
MSS = mean actions per episode (Stop counts as an action).
NE  = mean final Euclidean distance to the target, metres.
Errored episodes are left out of every metric and counted in ``n_errors``.
"""
from __future__ import annotations

import csv
import io
import math
from typing import Any, Iterable

from avos_core.types import CATEGORIES, DIFFICULTIES

GROUPS = ("easy", "medium", "hard", "total")
COLUMNS = ("SR", "MSS", "SPL", "NE")


def spl(success: bool, optimal: float | None, path: float) -> float:
    if not success or optimal is None or optimal <= 0:
        return 0.0
    return float(optimal / max(path, optimal))


def summarize(records: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """Metrics of one group of episode records."""
    recs = [r for r in records if not r.get("error")]
    n = len(recs)
    if n == 0:
        return {"n": 0, "SR": None, "MSS": None, "SPL": None, "NE": None, "counters": {}, "spl_missing": 0}
    counters: dict[str, float] = {}
    keys = sorted({k for r in recs for k in r.get("counters", {})})
    for k in keys:
        counters[k] = sum(float(r.get("counters", {}).get(k, 0.0)) for r in recs) / n
    return {
        "n": n,
        "SR": 100.0 * sum(bool(r["success"]) for r in recs) / n,
        "MSS": sum(int(r["steps"]) for r in recs) / n,
        "SPL": 100.0 * sum(float(r.get("spl", 0.0)) for r in recs) / n,
        "NE": sum(float(r["final_distance"]) for r in recs) / n,
        "counters": counters,
        "spl_missing": sum(1 for r in recs if r.get("optimal_path_length") is None),
    }


def compute(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Metrics for Easy / Medium / Hard / Total and per category, plus error counts."""
    out: dict[str, Any] = {"groups": {}, "by_category": {}}
    for d in DIFFICULTIES:
        out["groups"][d] = summarize(r for r in records if r.get("difficulty") == d)
    out["groups"]["total"] = summarize(records)
    for c in CATEGORIES:
        sub = [r for r in records if r.get("category") == c]
        if sub:
            out["by_category"][c] = summarize(sub)
    # run totals of the agent counters (LLM calls, tokens, cost_usd), errored episodes included:
    # what a run spent is what it spent, whether or not the episode finished
    totals: dict[str, float] = {}
    for r in records:
        for k, v in (r.get("counters") or {}).items():
            totals[k] = totals.get(k, 0.0) + float(v)
    out["counter_totals"] = dict(sorted(totals.items()))
    out["n_episodes"] = len(records)
    out["n_errors"] = sum(1 for r in records if r.get("error"))
    protocols = sorted({r.get("protocol") for r in records if r.get("protocol")})
    out["protocol"] = protocols[0] if len(protocols) == 1 else protocols
    return out


def _fmt(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:.2f}"


def table_header() -> list[str]:
    return ["Method"] + [f"{g.capitalize()} {c}" for g in GROUPS for c in COLUMNS]


def table_row(label: str, metrics: dict[str, Any]) -> list[str]:
    return [label] + [_fmt(metrics["groups"].get(g, {}).get(c)) for g in GROUPS for c in COLUMNS]


def render(rows: list[tuple[str, dict[str, Any]]], fmt: str = "md", extra: Iterable[str] = ()) -> str:
    """The Table 2 layout (Easy / Medium / Hard / Total x SR, MSS, SPL, NE) as md, csv or latex.

    `extra` names agent counters (e.g. ``N_theta``) appended as Total-only columns.
    """
    extra = list(extra)
    header = table_header() + extra
    body = [table_row(label, m) + [_fmt(m["groups"]["total"].get("counters", {}).get(k)) for k in extra] for label, m in rows]
    if fmt == "csv":
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(header)
        w.writerows(body)
        return buf.getvalue()
    if fmt == "latex":
        cols = "l" + "|cccc" * len(GROUPS) + "c" * len(extra)
        lines = [f"\\begin{{tabular}}{{{cols}}}", "\\toprule",
                 "Method & " + " & ".join(f"\\multicolumn{{4}}{{c}}{{{g.capitalize()}}}" for g in GROUPS)
                 + "".join(f" & {e.replace('_', chr(92) + '_')}" for e in extra) + " \\\\",
                 " & " + " & ".join(["SR & MSS & SPL & NE"] * len(GROUPS)) + " & " * len(extra) + " \\\\", "\\midrule"]
        lines += [" & ".join(c.replace("_", "\\_") for c in row) + " \\\\" for row in body]
        lines += ["\\bottomrule", "\\end{tabular}"]
        return "\n".join(lines) + "\n"
    if fmt != "md":
        raise ValueError(f"unknown table format {fmt!r}; valid: md, csv, latex")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return "\n".join(lines) + "\n"


def rich_table(rows: list[tuple[str, dict[str, Any]]], title: str, extra: Iterable[str] = ()):
    """One run: difficulties as rows. Several runs: the Table 2 layout, one row per run."""
    from rich.table import Table

    extra = list(extra)
    t = Table(title=title)
    if len(rows) == 1:
        label, m = rows[0]
        t.add_column(label, style="bold")
        t.add_column("n", justify="right")
        for c in COLUMNS + tuple(extra):
            t.add_column(c, justify="right")
        for g in GROUPS:
            s = m["groups"][g]
            t.add_row(g.capitalize(), str(s["n"]), *[_fmt(s.get(c)) for c in COLUMNS],
                      *[_fmt(s.get("counters", {}).get(k)) for k in extra])
        return t
    t.add_column("Method", style="bold")
    for g in GROUPS:
        for c in COLUMNS:
            t.add_column(f"{g[:1].upper()}{g[1:3]}\n{c}", justify="right")
    for e in extra:
        t.add_column(e, justify="right")
    for label, m in rows:
        t.add_row(*table_row(label, m), *[_fmt(m["groups"]["total"].get("counters", {}).get(k)) for k in extra])
    return t
