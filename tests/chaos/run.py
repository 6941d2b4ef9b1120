"""`make chaos`: kill, corrupt and misuse the toy project and print what survived.

    python tests/chaos/run.py [--only kills|corruption|bad-input] [--out chaos.json]

Every probe gets its own copy of the toy project (tests/toy_project): kill probes start from an
empty cache, the others from a complete one. A probe survives when nothing published is lost, no
traceback reaches the user and the next run (where there is one) recovers the same output.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bad_input  # noqa: E402
import corruption  # noqa: E402
import kills  # noqa: E402
from sandbox import Sandbox  # noqa: E402

FAMILIES = {  # family -> (its probes, whether a probe starts from a complete cache)
    "kills": (kills.probes, False),
    "corruption": (corruption.probes, True),
    "bad-input": (bad_input.probes, True),
}


def _template(root: Path) -> tuple[Sandbox, object]:
    """The toy project with a complete cache, and its final output (the reference)."""
    sb = Sandbox(root / "template")
    proc = sb.aina("run", "-q")
    reference = sb.pooled()
    if proc.returncode != 0 or reference is None:
        sys.exit(f"the toy project does not run cleanly, nothing to probe:\n{proc.stderr[-2000:]}")
    return sb, reference


def run_family(name: str, template: Sandbox, reference, root: Path) -> list[dict]:
    make, with_cache = FAMILIES[name]
    rows = []
    for i, (label, probe) in enumerate(make()):
        sb = template.copy(root / f"{name}-{i}", with_cache=with_cache)
        t0 = time.time()
        try:
            result = probe(sb, reference)
        except Exception as exc:  # noqa: BLE001  (a probe that breaks is reported, the others go on)
            result = {"survived": False, "lost": 0, "traceback": False, "note": f"probe failed: {exc!r}"[:200]}
        result.update(family=name, probe=label, seconds=round(time.time() - t0, 1))
        rows.append(result)
        mark = "ok  " if result["survived"] and not result["traceback"] else "FAIL"
        print(f"  {mark} {name:<10} {label:<58} {result['note'][:90]}", flush=True)
    return rows


def table(rows: list[dict]) -> str:
    lines = [f"{'family':<12}{'tried':>6}{'survived':>10}{'lost':>6}{'tracebacks':>12}"]
    for name in FAMILIES:
        mine = [r for r in rows if r["family"] == name]
        if mine:
            lines.append(f"{name:<12}{len(mine):>6}{sum(r['survived'] and not r['traceback'] for r in mine):>10}"
                         f"{sum(r['lost'] for r in mine):>6}{sum(r['traceback'] for r in mine):>12}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=sorted(FAMILIES), action="append", help="run only this family (repeatable)")
    ap.add_argument("--out", type=Path, help="write every probe's result as JSON here")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="aina-chaos-") as tmp:
        root = Path(tmp)
        template, reference = _template(root)
        rows = []
        for name in args.only or FAMILIES:
            rows += run_family(name, template, reference, root)
    print()
    print(table(rows))
    if args.out:
        args.out.write_text(json.dumps(rows, indent=1) + "\n")
    failed = [r for r in rows if not r["survived"] or r["traceback"] or r["lost"]]
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
