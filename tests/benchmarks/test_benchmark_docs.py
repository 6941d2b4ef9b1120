"""docs/benchmarks.md is generated from the benchmark JSON (benchmarks/docs.py): the committed page
is what the committed JSON gives, a missing tier reads "not measured", and a partial JSON renders."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _docs():
    spec = importlib.util.spec_from_file_location("bench_docs", REPO / "benchmarks" / "docs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _load(path: Path):
    return json.loads(path.read_text()) if path.is_file() else None


def test_committed_page_is_what_the_json_gives():
    docs = _docs()
    page = docs.render(_load(docs.DEFAULT_JSON), _load(docs.FULL_JSON), docs.BY_HAND.read_text())
    assert docs.PAGE.read_text() == page, "docs/benchmarks.md is stale: run make bench-docs"


def test_missing_tiers_read_not_measured_and_keep_the_hand_figures():
    docs = _docs()
    by_hand = docs.BY_HAND.read_text()
    page = docs.render(None, None, by_hand)
    assert page.count("Not measured: `make bench` has not written its JSON.") == 2
    assert page.count("Not measured: `make bench-full` has not written its JSON.") == 5
    assert page.count("## Protocol") == 1 and by_hand.strip() in page


def test_partial_json_renders_what_it_has():
    docs = _docs()
    default = {"time": "2026-01-01T00:00:00Z", "wall_s": 600.0, "machine": {"host": "h", "cpus": 2},
               "noop": [{"recordings": 51, "entries": 359, "noop_run_s": 0.16, "status_s": 0.12}],
               "pipeline": {"overrides": ["preset=quick"], "tasks": {"toaster": {
                   "wall_s": 300.0, "executed": 20, "stage_s": {"simulate": 40.0, "track": 10.0}, "failed": [],
                   "evaluate": {"successes": 3, "n": 10, "wilson_95": [0.1, 0.6]}}}}}
    contact = {"contacts": 12, "median_cm": 2.84, "bias_cm": [-0.6, -1.2, 1.9]}
    full = {"noop_large": {"recordings": 500, "entries": 3502, "noop_run_s": 0.33, "status_s": 0.28},
            "training": {"toaster": {"model": {"val_ade_cm": 6.2, "val_fde_cm": 9.4, "val_contact_error": contact,
                                               "val_contact_error_executed": {**contact, "median_cm": 1.5}}}},
            "ablation": {"overrides": ["task=toaster"], "task": "toaster",
                         "rows": [{"variant": "aina", "row": "AINA", "successes": 13, "n": 50, "paper": 0.86},
                                  {"variant": "wild_only", "row": "In-The-Wild Only", "error": "train[toaster]: boom"}]}}
    page = docs.render(default, full, "")
    assert "| no-op `aina run` / `aina status`, 51 recordings × 7 stages + 2 (359 entries) | 0.16 s / 0.12 s" in page
    assert "(3502 entries) (`make bench-full`) | 0.33 s / 0.28 s" in page
    assert "3/10 (10–60%)" in page and "| 40 s |" in page and "| 10 s |" in page
    assert "| AINA | 13/50 | 86% |" in page and "train[toaster]: boom" in page
    assert "| the whole plan (Tp frames) | 2.8; (-0.6, -1.2, +1.9) | — | — |" in page
    assert "| the executed chunk (`evaluate.execute_steps`) | 1.5; (-0.6, -1.2, +1.9) | — | — |" in page
    assert "Not measured: `make bench-full` has not written its JSON." in page  # perception etc.
