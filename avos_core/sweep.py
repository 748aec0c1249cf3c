"""Sweep summaries: one table (Markdown, CSV, LaTeX) and one plot for any multirun.

The summary reads each run's ``metrics.json``, so a sweep with a failed or missing run still
summarises what finished and names what is missing. It runs as a Hydra callback at the end
of every ``avos -m`` sweep, and as ``avos-summarize SWEEP_DIR`` on a sweep dir.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml
from hydra.experimental.callback import Callback

from avos_core import metrics as M


def _label(overrides: list[str], varying: set[str]) -> str:
    overrides = [o.lstrip("+~") for o in overrides]
    parts = [o for o in overrides if o.split("=", 1)[0] in varying]
    return ", ".join(parts) or ", ".join(overrides) or "default"


def collect(sweep_dir: Path) -> tuple[list[dict[str, Any]], list[str]]:
    """Runs of a sweep dir, in job order: overrides, metrics (None when missing), error text."""
    runs = []
    for d in sorted((p for p in Path(sweep_dir).iterdir() if (p / ".hydra").is_dir()),
                    key=lambda p: (int(p.name.split("_")[0]) if p.name.split("_")[0].isdigit() else 1 << 30, p.name)):
        ov_file = d / ".hydra" / "overrides.yaml"
        overrides = [str(o) for o in (yaml.safe_load(ov_file.read_text()) or [])] if ov_file.exists() else []
        mfile = d / "metrics.json"
        metrics = json.loads(mfile.read_text()) if mfile.exists() else None
        err = (d / "error.txt").read_text().strip() if (d / "error.txt").exists() else None
        runs.append({"dir": str(d), "overrides": overrides, "metrics": metrics, "error": err})
    keys: dict[str, set[str]] = {}
    for r in runs:
        for o in r["overrides"]:
            k, _, v = o.partition("=")
            keys.setdefault(k.lstrip("+~"), set()).add(v)
    varying = {k for k, vals in keys.items() if len(vals) > 1 or len(runs) == 1}
    for r in runs:
        r["label"] = _label(r["overrides"], varying)
    missing = [f"{r['label']} ({Path(r['dir']).name}): {r['error'] or 'no metrics.json'}" for r in runs if r["metrics"] is None]
    return runs, missing


def summarize(sweep_dir: Path, extra: list[str] | None = None, console=None) -> dict[str, Any]:
    """Write summary.{md,csv,tex,json} and summary.png into the sweep dir; return the summary."""
    sweep_dir = Path(sweep_dir)
    runs, missing = collect(sweep_dir)
    done = [(r["label"], r["metrics"]) for r in runs if r["metrics"] is not None]
    counters = sorted({k for _, m in done for k in m["groups"]["total"].get("counters", {})})
    extra = extra if extra is not None else [c for c in counters if c == "N_theta"]
    md = M.render(done, "md", extra)
    if missing:
        md += "\nMissing runs:\n" + "".join(f"- {m}\n" for m in missing)
    (sweep_dir / "summary.md").write_text(md)
    (sweep_dir / "summary.csv").write_text(M.render(done, "csv", extra))
    (sweep_dir / "summary.tex").write_text(M.render(done, "latex", extra))
    summary = {"runs": [{k: r[k] for k in ("label", "dir", "overrides", "error")} | {"metrics": r["metrics"]} for r in runs],
               "missing": missing}
    (sweep_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    if done:
        plot(done, sweep_dir / "summary.png")
    if console is not None:
        console.print(M.rich_table(done, f"sweep {sweep_dir}", extra))
        for m in missing:
            console.print(f"[yellow]missing: {m}[/]")
    from avos_core import plugins

    plugins.load_plugins()  # avos-summarize runs without the CLI, so plugins' summary hooks load here
    plugins.pm.hook.summarize_sweep(sweep_dir=sweep_dir, runs=summary["runs"])
    return summary


def plot(rows: list[tuple[str, dict[str, Any]]], path: Path) -> None:
    """SR and SPL per difficulty, one bar per run."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    import numpy as np

    groups = list(M.GROUPS)
    fig, axes = plt.subplots(1, 2, figsize=(max(8, 1.2 * len(rows) + 6), 4), sharey=True)
    width = 0.8 / max(1, len(rows))
    for ax, key in zip(axes, ("SR", "SPL")):
        for i, (label, m) in enumerate(rows):
            vals = [m["groups"][g][key] or 0.0 for g in groups]
            ax.bar(np.arange(len(groups)) + i * width, vals, width, label=label)
        ax.set_xticks(np.arange(len(groups)) + 0.4 - width / 2, [g.capitalize() for g in groups])
        ax.set_title(f"{key} (%)")
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


class SweepSummary(Callback):
    """Hydra callback: summarise a multirun when it ends."""

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        from rich.console import Console

        sweep_dir = Path(config.hydra.sweep.dir)
        if sweep_dir.is_dir():
            summarize(sweep_dir, console=Console(stderr=True))


def main() -> None:
    """``avos-summarize SWEEP_DIR``: (re)write the summary of a sweep dir."""
    import argparse

    from rich.console import Console

    ap = argparse.ArgumentParser(prog="avos-summarize", description="(Re)write summary.{md,csv,tex,json,png} of a sweep "
                                 "dir written by `avos -m`, from each run's metrics.json.")
    ap.add_argument("sweep_dir", type=Path, help="the multirun directory (hydra.sweep.dir)")
    args = ap.parse_args()
    if not args.sweep_dir.is_dir():
        ap.exit(2, f"avos-summarize: error: {args.sweep_dir} is not a directory\n")
    summarize(args.sweep_dir, console=Console())
