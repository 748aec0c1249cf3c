"""The main comparison table: the core sweep summary re-labelled in the paper's Table 2 order,
with the Human row (pooled from the `agent=human` runs under outputs/ on the same dataset, "not
run" when there is none) and the paper's numbers beside ours.

Written by the `summarize_sweep` hook for any sweep whose runs are agents of the main table
(so `avos -m agent=re,fbe,...` gets it too), as main_table.{md,csv,tex}. The paired comparisons
are the ones the core summary computed (each run's ``paired``, avos_core/sweep.py).
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from avos_core import metrics as M
from avos_core import stats
from avos_core.results import RESULTS, RUN_META, read_results

# agent name -> row label, in the paper's Table 2 order (VLFM is not in the paper)
ROWS = {
    "human": "Human",
    "re": "RE",
    "fbe": "FBE",
    "fbe_paper": "FBE (paper variant)",
    "l3mvn": "L3MVN",
    "wmnav": "WMNav",
    "stmr": "STMR",
    "vlfm": "VLFM",
    "prpsearcher_wo_exploitation": "PRPSearcher w/o exploitation",
    "prpsearcher_wo_exploration": "PRPSearcher w/o exploration",
    "prpsearcher": "PRPSearcher",
}
# Table 2 Total columns of the paper (605 tasks, EmbodiedCity, GPT-4o): SR, MSS, SPL, NE
PAPER = {
    "human": (78.68, 17.26, 70.92, 32.90), "re": (7.93, 60.97, 4.90, 131.41), "fbe": (11.07, 48.62, 8.33, 142.33),
    "l3mvn": (17.87, 46.05, 13.57, 132.90), "wmnav": (14.82, 54.02, 12.20, 106.99), "stmr": (27.35, 44.70, 19.03, 91.33),
    "prpsearcher_wo_exploitation": (10.41, 48.63, 8.23, 116.57), "prpsearcher_wo_exploration": (49.19, 37.37, 39.06, 80.16),
    "prpsearcher": (53.50, 35.26, 40.57, 64.86),
}
HUMAN_NOTE = "Human: not run (fly tasks with `avos agent=human`, docs/web.md; its runs on this dataset fill the row)"


def _dataset_of(run_dir: Path) -> Any:
    meta = run_dir / RUN_META
    try:
        return (json.loads(meta.read_text()).get("config") or {}).get("dataset") if meta.is_file() else None
    except json.JSONDecodeError:
        return None


def human_runs(roots: list[Path], dataset: Any) -> tuple[list[Path], list[dict[str, Any]]]:
    """The agent=human run dirs under `roots` on `dataset` (its result-affecting options, as in
    run.json) and their episodes pooled, the last record of a task kept: people fly a few tasks
    per session, so the row is over every task flown so far."""
    dirs, by_task = [], {}
    for root in roots:
        for d, subdirs, files in os.walk(root):
            subdirs[:] = sorted(x for x in subdirs if x not in (".hydra", "visuals"))
            if RESULTS not in files or _dataset_of(Path(d)) != dataset:
                continue
            recs = [r for r in read_results(Path(d)) if r.get("agent") == "human"]
            if recs:
                dirs.append(Path(d))
                by_task.update({r["task_id"]: r for r in recs})
    return dirs, list(by_task.values())


def _human_row(sweep_dir: Path, runs: list[dict[str, Any]]) -> tuple[dict[str, Any] | None, str]:
    dataset = next((d for d in (_dataset_of(Path(r["dir"])) for r in runs) if d is not None), None)
    roots = [Path("outputs").resolve()] + [p for p in Path(sweep_dir).resolve().parents if p.name == "outputs"]
    dirs, recs = human_runs(list(dict.fromkeys(r for r in roots if r.is_dir())), dataset) if dataset else ([], [])
    if not recs:
        return None, HUMAN_NOTE
    m = M.compute(recs)
    m["agent"] = "human"
    return m, (f"Human: {len(recs)} tasks flown by people in {len(dirs)} agent=human run(s) on this dataset "
               "(the other rows are over every task of the sweep)")


def _agent_of(run: dict[str, Any]) -> str | None:
    m = run.get("metrics")
    if m and m.get("agent"):
        return str(m["agent"])
    for o in run.get("overrides", []):
        k, _, v = o.partition("=")
        if k.lstrip("+~") == "agent":
            return v
    return None


def is_main_table(runs: list[dict[str, Any]]) -> bool:
    """The sweep compares agents of the main table (at least two known ones, nothing else varies)."""
    agents = [_agent_of(r) for r in runs]
    return len(runs) >= 2 and all(a in ROWS for a in agents) and len(set(agents)) == len(agents)


def _empty() -> dict[str, Any]:
    return {"groups": {g: {} for g in M.GROUPS}}


def rows(runs: list[dict[str, Any]], human: tuple[dict[str, Any] | None, str] = (None, HUMAN_NOTE)
         ) -> tuple[list[tuple[str, dict[str, Any]]], list[str]]:
    """(label, metrics) in the paper's order, Human first (`human`: its metrics or None, and its
    note), and notes on missing runs."""
    by_agent = {_agent_of(r): r for r in runs}
    metrics, note = human
    out: list[tuple[str, dict[str, Any]]] = [(ROWS["human"] if metrics else "Human (not run)", metrics or _empty())]
    notes = [note]
    for agent, label in ROWS.items():
        if agent == "human" or agent not in by_agent:
            continue
        r = by_agent[agent]
        if r.get("metrics") is None:
            notes.append(f"{label}: missing ({r.get('error') or 'no metrics.json'})")
            out.append((label + " (missing)", _empty()))
        else:
            out.append((label, r["metrics"]))
    return out, notes


def sr_order(pairs: list[tuple[str, float]]) -> str:
    """Methods by SR, best first; equal SRs are joined with "=" ."""
    ranked = sorted(pairs, key=lambda p: -p[1])
    out = ""
    for k, (a, v) in enumerate(ranked):
        if k:
            out += " = " if abs(v - ranked[k - 1][1]) < 1e-9 else " > "
        out += f"{ROWS.get(a, a)} ({v:.1f})"
    return out


def kendall_tau(a: dict[str, float], b: dict[str, float]) -> tuple[float, float]:
    """Kendall's tau-b of two scorings of the methods in both (1: same order, -1: reversed) and its
    two-sided p-value; with a handful of methods even a perfect agreement can be chance."""
    common = [x for x in a if x in b]
    return stats.kendall_tau([a[x] for x in common], [b[x] for x in common])


def write(sweep_dir: Path, runs: list[dict[str, Any]]) -> dict[str, Any]:
    from avos_core.sweep import paired_table

    table, notes = rows(runs, _human_row(sweep_dir, runs))
    extra = M.shown_counters(table)
    md = ["# Main table (Table 2 layout)", "", "SR with its 95% Wilson interval.", "", M.render(table, "md", extra)]
    ours = [(a, r["metrics"]["groups"]["total"]["SR"]) for a, r in ((_agent_of(r), r) for r in runs)
            if r.get("metrics") and r["metrics"]["groups"]["total"].get("SR") is not None]
    paper = [(a, PAPER[a][0]) for a, _ in ours if a in PAPER]
    ours_in_paper = [(a, v) for a, v in ours if a in PAPER]
    tau, tau_p = kendall_tau(dict(ours_in_paper), dict(paper))
    done = {_agent_of(r): r for r in runs if r.get("metrics")}
    paired = [(M.marked(label, done[a]["metrics"]), done[a].get("paired")) for a, label in ROWS.items() if a in done]
    reference = next((p["reference"] for _, p in paired if p), None)
    if reference is not None:
        ref_agent = next((a for a, r in done.items() if r.get("label") == reference), None)
        md += ["## Paired comparisons", "", paired_table(paired, ROWS.get(ref_agent, reference))]
    fails = M.failure_table([(M.marked(label, m), m["groups"]["total"]) for label, m in table])
    if fails:
        md += ["## Failure breakdown (Total)", "", fails]
    md += ["## SR ordering", "", f"- ours: {sr_order(ours)}", f"- paper (EmbodiedCity, GPT-4o): {sr_order(paper)}",
           f"- Kendall tau-b over the methods in both: {tau:.2f} (two-sided p = {tau_p:.3g})", "",
           "## Paper, Total columns", "", "| Method | SR | MSS | SPL | NE |", "|---|---|---|---|---|"]
    md += [f"| {ROWS[a]} | " + " | ".join(f"{v:.2f}" for v in vals) + " |" for a, vals in PAPER.items()]
    if notes:
        md += ["", "## Notes", ""] + [f"- {n}" for n in notes]
    (sweep_dir / "main_table.md").write_text("\n".join(md) + "\n")
    (sweep_dir / "main_table.csv").write_text(M.render(table, "csv", extra))
    (sweep_dir / "main_table.tex").write_text(M.render(table, "latex", extra))
    _plot(sweep_dir / "main_table.png", [(lbl, m) for lbl, m in table if m["groups"]["total"]])
    return {"tau": tau, "tau_p": tau_p, "ours": ours, "notes": notes}


def _plot(path: Path, table: list[tuple[str, dict[str, Any]]]) -> None:
    if not table:
        return
    from avos_core.sweep import plot

    plot(table, path)

