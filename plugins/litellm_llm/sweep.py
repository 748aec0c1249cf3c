"""MLLM sweeps: refuse to start without the API keys, and write a Table 4-style summary."""
from __future__ import annotations

import csv
import io
import os
import sys
from pathlib import Path
from typing import Any, Optional

from hydra.experimental.callback import Callback
from omegaconf import OmegaConf

LLM_COUNTERS = ("llm_calls", "llm_reasks", "llm_fallbacks", "llm_transport_retries", "llm_requests", "llm_cache_hits",
                "llm_prompt_tokens", "llm_completion_tokens", "llm_cost_usd", "llm_cost_unknown")


def _options(value: Any) -> list[str]:
    """Option names of a sweep value such as ``gpt4o,qwen_vl_max`` or ``choice(a,b)``."""
    s = str(value).strip()
    for fn in ("choice(", "glob("):
        if s.startswith(fn) and s.endswith(")"):
            s = s[len(fn):-1]
    return [v.strip().strip("'\"") for v in s.split(",") if v.strip()]


def _option_file(group: str, option: str) -> Optional[Path]:
    from avos_core.cli import config_dirs

    for d in config_dirs():
        p = d / group / f"{option}.yaml"
        if p.is_file():
            return p
    return None


def missing_keys(options: list[str], key_env_override: Optional[str] = None) -> list[tuple[str, str]]:
    """(variable, option) for every swept llm option whose API key variable is unset."""
    from avos_plugins.litellm_llm.client import LiteLLMConfig

    out = []
    for opt in options:
        path = _option_file("llm", opt)
        node = OmegaConf.load(path) if path else OmegaConf.create({})
        if node.get("name", "litellm") != "litellm":
            continue  # e.g. llm=offline needs no key
        var = key_env_override if key_env_override is not None else node.get("api_key_env", LiteLLMConfig.api_key_env)
        if var and not os.environ.get(str(var)):
            out.append((str(var), opt))
    return out


class RequireKeys(Callback):
    """Hydra callback: before a sweep launches any job, fail on one line when API keys are missing."""

    def on_multirun_start(self, config: Any, **kwargs: Any) -> None:
        task = [str(o) for o in OmegaConf.select(config, "hydra.overrides.task", default=[]) or []]
        cli = {o.split("=", 1)[0].lstrip("+~"): o.split("=", 1)[1] for o in task if "=" in o}
        swept = cli.get("llm") or OmegaConf.select(config, "hydra.sweeper.params.llm", default=None)
        options = _options(swept) if swept else [str(OmegaConf.select(config, "llm.name", default="") or "")]
        missing = missing_keys([o for o in options if o], cli.get("llm.api_key_env"))
        if missing:
            names = ", ".join(f"{var} (llm={opt})" for var, opt in missing)
            print(f"avos: error: this sweep needs API keys that are not set: {names}; "
                  "export them (keys are read from the environment only) and start again", file=sys.stderr)
            sys.exit(2)  # SystemExit passes through Hydra's error handler: no job is launched


def _row(run: dict[str, Any]) -> Optional[dict[str, Any]]:
    m = run.get("metrics")
    if not m:
        return None
    total = m["groups"]["total"]
    n = total.get("n") or 0
    sums = m.get("counter_totals") or {k: v * n for k, v in total.get("counters", {}).items()}
    if not any(k.startswith("llm_") for k in sums):
        return None
    model = ""
    cfg_file = Path(run["dir"]) / ".hydra" / "config.yaml"
    if cfg_file.exists():
        model = str(OmegaConf.select(OmegaConf.load(cfg_file), "llm.model", default="") or "")
    steps = (total.get("MSS") or 0.0) * n
    calls = float(sums.get("llm_calls", 0.0))
    return {
        "method": run["label"] + (f" ({model})" if model else ""), "n": n, "errors": m.get("n_errors", 0),
        "SR": total.get("SR"), "MSS": total.get("MSS"), "SPL": total.get("SPL"), "NE": total.get("NE"),
        "calls_per_step": calls / steps if steps else None, **{k: float(sums.get(k, 0.0)) for k in LLM_COUNTERS},
    }


def write_llm_summary(sweep_dir: Path, runs: list[dict[str, Any]]) -> None:
    """``llm_summary.md`` / ``.csv``: Total SR, MSS, SPL, NE per run (Table 4) plus LLM calls, tokens and cost."""
    rows = [r for r in (_row(run) for run in runs) if r is not None]
    if not rows:
        return
    cols = ["method", "n", "errors", "SR", "MSS", "SPL", "NE", "calls_per_step", "llm_reasks", "llm_fallbacks",
            "llm_transport_retries", "llm_prompt_tokens", "llm_completion_tokens", "llm_cost_usd", "llm_cost_unknown"]

    def fmt(col: str, v: Any) -> str:
        if v is None:
            return "-"
        if col in ("SR", "MSS", "SPL", "NE", "calls_per_step"):
            return f"{v:.2f}"
        if col == "llm_cost_usd":
            return f"{v:.4f}"
        return str(v) if isinstance(v, str) else str(int(round(v)))

    md = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    md += ["| " + " | ".join(fmt(c, r[c]) for c in cols) + " |" for r in rows]
    missing = [f"- {run['label']}: {run.get('error') or 'no metrics.json'}" for run in runs if not run.get("metrics")]
    text = "# MLLM comparison (Total, as the paper's Table 4; LLM figures are run totals)\n\n" + "\n".join(md) + "\n"
    if missing:
        text += "\nMissing runs:\n" + "\n".join(missing) + "\n"
    Path(sweep_dir, "llm_summary.md").write_text(text)
    buf = io.StringIO()
    w = csv.DictWriter(buf, cols, extrasaction="ignore")
    w.writeheader()
    w.writerows(rows)
    Path(sweep_dir, "llm_summary.csv").write_text(buf.getvalue())
