"""``avos-dataset``: validate task files, plan and generate citysim benchmarks (docs/benchmark.md)."""
from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from pathlib import Path

from avos_core.errors import AvosError
from avos_core.tasks import PAPER_CATEGORY_COUNTS, PAPER_GRADE_COUNTS
from avos_core.types import CATEGORIES, DIFFICULTIES


def cmd_validate(args: argparse.Namespace) -> int:
    # the audit is the registered ``cityavos`` dataset's (it knows the published files' defects);
    # reached through the registry, since one plugin does not import another
    from avos_core import config, plugins

    plugins.load_plugins()
    cityavos = plugins.get("dataset", "cityavos")
    if args.paths:
        reports = [cityavos.audit(p, expected_grades=PAPER_GRADE_COUNTS, expected_categories=PAPER_CATEGORY_COUNTS)
                   for p in args.paths]
    else:
        reports = [config.build("dataset", {"name": "cityavos", "subset": s}, "dataset").report() for s in (605, 2420)]
    if args.json:
        print(json.dumps([r.to_dict() for r in reports], indent=2))
    else:
        print("\n\n".join(r.format() for r in reports))
    return 1 if args.strict and any(r.findings for r in reports) else 0


def _table(specs) -> str:
    cells = Counter((s.difficulty, s.category) for s in specs)
    head = f"{'':10s}" + "".join(f"{c:>10s}" for c in CATEGORIES) + f"{'total':>8s}"
    rows = [head]
    for d in DIFFICULTIES:
        rows.append(f"{d:10s}" + "".join(f"{cells[d, c]:10d}" for c in CATEGORIES)
                    + f"{sum(cells[d, c] for c in CATEGORIES):8d}")
    rows.append(f"{'total':10s}" + "".join(f"{sum(cells[d, c] for d in DIFFICULTIES):10d}" for c in CATEGORIES)
                + f"{len(specs):8d}")
    scenes = Counter(s.scene_id for s in specs)
    rows.append("scenes: " + ", ".join(f"{k}: {v}" for k, v in sorted(scenes.items()))
                + f"; cities: {len({(s.scene_id, s.city) for s in specs})}")
    return "\n".join(rows)


def cmd_plan(args: argparse.Namespace) -> int:
    from avos_plugins.citysim.benchmark.plan import plan, stratified_subset

    specs = plan(args.size, args.seed)
    if args.subset:
        specs = stratified_subset(specs, seed=args.seed)
    print(_table(specs))
    return 0


def cmd_generate(args: argparse.Namespace) -> int:
    from avos_plugins.citysim.benchmark.generate import generate

    t0 = time.perf_counter()
    scenes = [x.strip() for x in args.scenes.split(",") if x.strip()] if args.scenes else None
    report = generate(size=args.size, seed=args.seed, out=Path(args.out), subset_only=args.subset,
                      workers=args.workers, progress=not args.no_progress, scenes=scenes)
    wall = time.perf_counter() - t0
    print(f"wrote {report['n_tasks']} tasks to {args.out} in {wall:.1f} s with {args.workers} worker(s); "
          f"regenerated {report['regenerated']} task(s) that failed validation")
    return 0


def cmd_path(args: argparse.Namespace) -> int:
    from avos_plugins.citysim.benchmark.dataset import ensure_generated
    from avos_core.cachedir import cache_root

    print(ensure_generated(args.size, args.subset, args.seed, cache_root(args.cache_dir), args.workers,
                           not args.no_progress))
    return 0


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="avos-dataset", description="CityAVOS task files: validate, plan, generate.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    v = sub.add_parser("validate", help="print the validation report of task files (default: the published ones)")
    v.add_argument("paths", nargs="*", metavar="PATH", help="task files; none: the published 605 and 2420 files")
    v.add_argument("--json", action="store_true", help="print JSON")
    v.add_argument("--strict", action="store_true", help="exit 1 when anything is flagged")
    v.set_defaults(func=cmd_validate)

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("--size", type=int, default=2420, help="tasks of the full benchmark (default 2420)")
        p.add_argument("--seed", type=int, default=0, help="generator seed (default 0)")
        p.add_argument("--subset", action="store_true", help="only the stratified 25%% subset (605 of 2420)")

    p = sub.add_parser("plan", help="print the task mix (difficulty x category, scenes) without rendering")
    common(p)
    p.set_defaults(func=cmd_plan)
    g = sub.add_parser("generate", help="generate a benchmark into a folder")
    common(g)
    g.add_argument("--out", required=True, help="output folder (created; must be empty or absent)")
    g.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    g.add_argument("--scenes", default="", help="comma-separated scene ids: keep only their planned tasks (quick looks)")
    g.set_defaults(func=cmd_generate)
    c = sub.add_parser("path", help="print the cached benchmark's task file, generating it on first use")
    common(c)
    c.add_argument("--cache-dir", default="", help="cache root (default $AVOS_CACHE or ~/.cache/avos)")
    c.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.set_defaults(func=cmd_path)
    return ap


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    try:
        code = args.func(args)
    except AvosError as exc:
        print(f"avos-dataset: error: {exc}", file=sys.stderr)
        sys.exit(2)
    sys.exit(code)
