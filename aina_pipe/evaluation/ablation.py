"""The paper's data ablation (its Table I) in simulation: every dataset variant trained and
evaluated on the same seeded episodes, next to the paper's real-robot numbers.

`make ablation TASK=toaster` = ``python -m aina_pipe.evaluation.ablation task=toaster [overrides]``:
runs `evaluate` (and what it needs, all cached) once per variant and writes
``<cache>/reports/<task>/ablation.{md,json,png}`` (the figure: success per variant with its Wilson
interval, beside the paper's).
"""
from __future__ import annotations

import json
import sys

VARIANT_ROWS = (  # variant, the paper's row name
    ("aina", "AINA"),
    ("in_scene_only", "In-Scene Only"),
    ("wild_only", "In-The-Wild Only"),
    ("scene_transform_wild", "In-Scene Transform + ITW"),
    ("scene_train_wild", "In-Scene Training + ITW"),
)
PAPER = {  # real-robot success rates reported by the paper (Table I; drawer: AINA only, 11/15)
    "toaster": {"aina": 0.86, "in_scene_only": 0.30, "wild_only": 0.0, "scene_transform_wild": 0.0,
                "scene_train_wild": 0.60},
    "toy": {"aina": 0.86, "in_scene_only": 0.10, "wild_only": 0.0, "scene_transform_wild": 0.10,
            "scene_train_wild": 0.20},
    "drawer": {"aina": 11 / 15},
}


def run_ablation(overrides: list[str], jobs: int = 1) -> dict:
    from aina_pipe.engine.project import Context
    from aina_pipe.plots import success_by_variant

    rows = []
    task = None
    for variant, label in VARIANT_ROWS:
        ctx = Context([*overrides, f"variant={variant}"])
        task = ctx.task
        print(f"ablation {task}: variant {variant}", flush=True)
        summary = ctx.build("evaluate", jobs=jobs, quiet=False)
        evaluated = ctx.entry("evaluate")
        row = {"variant": variant, "row": label, "paper": PAPER.get(task, {}).get(variant)}
        if evaluated is not None:
            a = evaluated.attrs
            tr = ctx.entry("train").attrs
            row.update(successes=a["successes"], n=a["n"], rate=a["success_rate"], wilson_95=a["wilson_95"],
                       reasons=a["reasons"], progress_mean=a.get("progress_max_mean"),
                       val_ade_cm=tr.get("val_ade_cm"), train_windows=tr.get("train_windows"))
        else:
            row["error"] = "; ".join(f"{f.stage}[{f.item}]: {f.error}" for f in summary.failed) or "not computed"
        rows.append(row)
    report = {"task": task, "overrides": overrides, "rows": rows}
    out_dir = ctx.store.root / "reports" / task
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "ablation.json").write_text(json.dumps(report, indent=1))
    (out_dir / "ablation.md").write_text(ablation_markdown(report))
    success_by_variant(rows, task, out_dir / "ablation.png")
    report["written"] = str(out_dir / "ablation.md")
    return report


def ablation_markdown(report: dict) -> str:
    lines = [f"# Data ablation, {report['task']} (simulation; the paper's Table I for comparison)", "",
             "| training data | success (sim) | Wilson 95% | mean best progress | val ADE (cm) | paper (real robot) |",
             "|---|---|---|---|---|---|"]
    for r in report["rows"]:
        paper = "—" if r.get("paper") is None else f"{100 * r['paper']:.0f}%"
        if "error" in r:
            lines.append(f"| {r['row']} | failed: {r['error']} | | | | {paper} |")
            continue
        lo, hi = r["wilson_95"]
        ade = "—" if r.get("val_ade_cm") is None else f"{r['val_ade_cm']:.1f}"
        prog = "—" if r.get("progress_mean") is None else f"{r['progress_mean']:.2f}"
        lines.append(f"| {r['row']} | {r['successes']}/{r['n']} ({100 * r['rate']:.0f}%) | "
                     f"[{100 * lo:.0f}%, {100 * hi:.0f}%] | {prog} | {ade} | {paper} |")
    lines += ["", "Same seeded episodes for every row; overrides: " + (" ".join(report["overrides"]) or "none") + ".",
              "Mean best progress: each episode's best value of the task's success measure (e.g. the lever's fraction "
              "of its travel; success at 0.8), averaged — it separates policies that all fail.", "",
              "![success per variant beside the paper's](ablation.png)"]
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> int:
    jobs = 1
    if "-j" in argv:
        i = argv.index("-j")
        jobs = int(argv[i + 1])
        argv = argv[:i] + argv[i + 2:]
    report = run_ablation(argv, jobs)
    print(ablation_markdown(report))
    print(f"wrote {report['written']}")
    return 0 if all("error" not in r for r in report["rows"]) else 1


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
