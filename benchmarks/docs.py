"""docs/benchmarks.md from the benchmark JSON: benchmarks/results.json (`make bench`, the default
tier) and benchmarks/results-full.json (`make bench-full`). A section whose JSON is missing says
"not measured"; the figures no benchmark writes to JSON come from benchmarks/by_hand.md.
`make bench-docs` = `python benchmarks/docs.py [--check]` (--check: fail when the page is stale)."""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_JSON, FULL_JSON = REPO / "benchmarks" / "results.json", REPO / "benchmarks" / "results-full.json"
BY_HAND = REPO / "benchmarks" / "by_hand.md"
PAGE = REPO / "docs" / "benchmarks.md"
TASKS = ("toaster", "drawer", "toy")
NOT_MEASURED = "not measured"

PROTOCOL = """\
- **Machine**: 2 CPU cores, no GPU, shared with other jobs: absolute times move by ±25% between
  runs of the same code; compare ratios measured in one run, not figures across runs. Each tier
  records the load average at its start and end.
- **Tiers.** `make bench` (the default tier, ≤ 15 min on 2 cores) measures the engine and runs one
  in-scene and one in-the-wild demo per task (the quick preset's `scene-000` and `wild-000`)
  through the whole pipeline in a cold cache: perception, alignment, a 200-step training on both
  demos, the replay and 10 oracle episodes; it writes `benchmarks/results.json`.
  `make bench-full` (hours) measures the simulator, every registry demo's physics, perception
  against the simulator's truth, alignment, the policy, IK, the scripted closed-loop baselines,
  the replay ceiling and Table I, and writes `benchmarks/results-full.json`. Both then regenerate
  this page (`make bench-docs` alone). The scripts in `benchmarks/` also run on their own
  (`perception.py --demos N`, `align.py --pipeline-preset full`, `evaluation.py --seeds N`,
  `robot.py --workspace`, `pipeline.py`).
- **Truth**: the simulator's ground truth unless a row says otherwise. Closed-loop evaluations use
  seeds 100000 onwards (the same placements for every policy compared) and vary by about ±3/50
  between runs of different settings; read smaller differences as noise.
- **Targets**: depth density ≥ 0.80, segment IoU ≥ 0.85, track δ_avg ≥ 0.85, 3D error ≤ 1.5 cm;
  alignment median ≤ 5° and ≤ 2 cm over a task's in-the-wild demos; stereo Middlebury bad-2.0
  ≤ 15%, rectify + disparity + depth ≥ 10 frames/s; a cold full-registry `make dataset` in
  ≤ 15 min on 2 cores; the store's crc32c read overhead ≤ 1.10."""


def get(d, *path, default=None):
    """d[path[0]][path[1]]…, or ``default`` where a key is missing."""
    for k in path:
        if isinstance(d, dict) and k in d:
            d = d[k]
        elif isinstance(d, list) and isinstance(k, int) and -len(d) <= k < len(d):
            d = d[k]
        else:
            return default
    return d


def f(v, spec: str = ".3g", scale: float = 1.0, unit: str = "") -> str:
    """A number formatted, or — when it is missing."""
    if v is None or isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
        return "—"
    return format(v * scale, spec) + unit


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def rate(d) -> str:
    k, n = get(d, "successes"), get(d, "n")
    if k is None or n is None:
        return "—"
    w = get(d, "wilson_95") or get(d, "wilson95")
    return f"{k}/{n}" + (f" ({100 * w[0]:.0f}–{100 * w[1]:.0f}%)" if w else "")


def run_line(res: dict | None, name: str) -> str:
    if not res:
        return f"- {name}: {NOT_MEASURED}."
    la = res.get("load_average_at_start") or []
    lb = res.get("load_average_at_end") or []
    return (f"- {name}: {res.get('time', '?')} on `{get(res, 'machine', 'host', default='?')}` "
            f"({get(res, 'machine', 'cpus', default='?')} CPUs), {f(res.get('wall_s'), '.1f', 1 / 60)} min, "
            f"load average (1 min) {f(get(la, 0), '.1f')} at the start, {f(get(lb, 0), '.1f')} at the end.")


# --- default tier ---------------------------------------------------------------------------------

def engine(res: dict | None, large: dict | None = None) -> str:
    """``large``: the full tier's no-op row at 500 recordings, when measured."""
    if not res or "noop" not in res:
        return NOT_MEASURED
    noop = res["noop"] + ([{**large, "tier": " (`make bench-full`)"}] if large else [])
    rows = [[f"no-op `aina run` / `aina status`, {r['recordings']} recordings × 7 stages + 2 ({r['entries']} entries)"
             + r.get("tier", ""), f"{f(r['noop_run_s'], '.2f')} s / {f(r['status_s'], '.2f')} s"] for r in noop]
    ref = res.get("reference") or {}
    rows[0][1] += f" (DVC on the same shape: `repro` {ref.get('dvc_repro_noop_s')} s, `status` {ref.get('dvc_status_s')} s)"
    g = res.get("noop_growth")
    if g:
        rows.append(["… per extra entry", f"run {f(g['run_ms_per_entry_marginal'], '.3f')} ms, "
                                          f"status {f(g['status_ms_per_entry_marginal'], '.3f')} ms"])
    for s in res.get("store", []):
        rows.append([f"store write / read of {f(s['megabytes'], '.0f')} MB float32 vs numpy.save / numpy.load "
                     f"(`cache.codec={s['codec']}`)", f"write ratio {f(s['write_ratio_store_over_numpy'], '.2f')}, "
                                                     f"read {f(s['read_ratio_store_over_numpy'], '.2f')}"])
    ro = res.get("read_checksum_overhead")
    if ro:
        def crc(codec):  # through the entry (the read path stages use); an older JSON has one path per codec
            r = get(ro, codec, "entry") or get(ro, codec) or {}
            cpu = f" (CPU {f(r['ratio_cpu'], '.3f')})" if "ratio_cpu" in r else ""
            return f"{f(r.get('ratio_with_over_without'), '.3f')}{cpu}"
        alone = ro.get("megabytes", 0) / 1e3 / ro["crc32c_alone_s"] if ro.get("crc32c_alone_s") else None
        rows.append(["read with / without the crc32c codec through the entry, `cache.codec=none`; `auto` "
                     "(paired wall-time median)", f"{crc('none')}; {crc('auto')}; crc32c alone {f(alone, '.1f')} GB/s"])
    e = res.get("executors")
    if e:
        rows.append([f"CPU-bound stage, {e['items']} items × {e['cpu_seconds_per_item']} s: `-j 1` → `-j 2`",
                     f"{f(e['local_j1_s'], '.1f')} s → {f(e['local_j2_s'], '.1f')} s (×{f(e['speedup_local_j2'], '.2f')}); "
                     f"Dask `-j 2` {f(e.get('dask_j2_s'), '.1f')} s"])
        rows.append(["per-task overhead, trivial jobs", f"local {f(e.get('overhead_ms_per_task_local_j2'), '.0f')} ms, "
                                                         f"Dask {f(e.get('overhead_ms_per_task_dask_j2'), '.0f')} ms (`-j 2`)"])
    r = res.get("remote") or {}
    rows.append(["fully cached task from the remote tier (S3 API on loopback) vs local",
                 r["skipped"] if "skipped" in r else
                 f"{f(r.get('remote_hit_s'), '.2f')} s vs {f(r.get('local_hit_s'), '.2f')} s for "
                 f"{f(r.get('megabytes'), '.0f')} MB: {f(r.get('remote_hit_ms_per_MB'), '.1f')} ms per MB"])
    return table(["engine", "figure"], rows)


def pipeline(res: dict | None) -> str:
    p = get(res, "pipeline")
    if not p:
        return NOT_MEASURED
    tasks = [t for t in TASKS if t in p["tasks"]]
    T = {t: p["tasks"][t] for t in tasks}
    perception = ("ingest", "rectify", "disparity", "depth", "hands2d", "triangulate", "segment", "track", "unproject")

    def stage(t, names):
        return sum(v for k, v in T[t]["stage_s"].items() if k in names)

    def iou(t):
        vals = [v for per in T[t].get("segment_iou", {}).values() for v in per.values()]
        return ", ".join(f(v, ".3f") for v in vals) or "—"

    rows = [
        ["build (`aina run evaluate`, `-j 2`): wall; entries computed"] + [f"{f(T[t]['wall_s'], '.0f')} s; {T[t]['executed']}" for t in tasks],
        ["stage time: simulate"] + [f"{f(T[t]['stage_s'].get('simulate'), '.0f')} s" for t in tasks],
        ["… perception (ingest → unproject)"] + [f"{f(stage(t, perception), '.0f')} s" for t in tasks],
        ["… align, retarget, augment"] + [f"{f(stage(t, ('align', 'retarget', 'augment')), '.0f')} s" for t in tasks],
        ["… train; replay + evaluate"] + [f"{f(T[t]['stage_s'].get('train'), '.0f')} s; "
                                          f"{f(stage(t, ('replay', 'evaluate')), '.0f')} s" for t in tasks],
        ["segment IoU, wild-000 (per prompt)"] + [iou(t) for t in tasks],
        ["alignment, wild-000: yaw; translation at the object centroid"] + [
            f"{f(get(T[t], 'alignment', 'yaw_abs_deg_median'), '.2f')}°; "
            f"{f(get(T[t], 'alignment', 'translation_m_median'), '.2f', 100)} cm" for t in tasks],
        ["training: windows; windows/s"] + [
            f"{get(T[t], 'train', 'train_windows', default='—')}; {f(get(T[t], 'train', 'train_windows_per_s'), '.0f')}"
            for t in tasks],
        [f"oracle evaluation ({get(T[tasks[0]], 'evaluate', 'n', default='?')} episodes)"] + [
            rate(T[t].get("evaluate")) for t in tasks],
    ]
    failed = [f"{t}: {'; '.join(T[t]['failed'])}" for t in tasks if T[t].get("failed")]
    text = table(["one demo per task", *tasks], rows)
    text += f"\n\nOverrides: `{' '.join(p['overrides'])}`."
    if failed:
        text += "\n\nFailed: " + " / ".join(failed)
    return text


# --- full tier ------------------------------------------------------------------------------------

def simulation(res: dict | None) -> str:
    s, d = get(res, "simulation"), get(res, "demo_success")
    if not s and not d:
        return NOT_MEASURED
    rows = []
    if d:
        rows.append(["registry demos doing their task (physics only, `demo_outcome`)",
                     ", ".join(f"{t} {rate({**d[t], 'successes': d[t]['success']})}" for t in TASKS if t in d)])
    if s and "skipped" not in s:
        rows.append([f"{get(s, 'wild', 'frames')} frames of toaster seed 1 in the wild: whole fisheye images vs "
                     "only the pixels rectify reads (the default)",
                     f"{f(get(s, 'wild_whole_fisheye', 'wall_s'), '.1f')} s → {f(get(s, 'wild', 'wall_s'), '.1f')} s "
                     f"(×{f(s.get('wild_speedup_rendering_for_rectification'), '.2f')}); in scene "
                     f"{f(get(s, 'scene', 'wall_s'), '.1f')} s"])
    return table(["simulated recordings", "figure"], rows)


def perception(res: dict | None) -> str:
    p = get(res, "perception")
    if not p:
        return NOT_MEASURED
    d = p.get("sim_depth", {})
    tasks = [t for t in TASKS if t in d]
    ious = {t: ", ".join(f"{k} {f(v, '.3f')}" for k, v in (get(d, t, "segment_iou") or {}).items()) or "—" for t in tasks}
    rows = [
        ["depth: median \\|relative error\\|, true 0.3–1.0 m"] + [f(get(d, t, "median_abs_rel"), ".2%") for t in tasks],
        ["depth density on pixels truly at 0.3–1.0 m; on those both cameras see"] + [
            f"{f(get(d, t, 'density_gt_0.3_1.0m'), '.2f')}; {f(get(d, t, 'seen_by_both', 'density'), '.2f')}" for t in tasks],
        ["segment IoU"] + [ious[t] for t in tasks],
        ["track δ_avg; OA"] + [f"{f(get(d, t, 'tracking_tapvid', 'delta_avg'), '.3f')}; "
                               f"{f(get(d, t, 'tracking_tapvid', 'occlusion_accuracy'), '.2f')}" for t in tasks],
        ["unproject: median / p90 3D error"] + [f"{f(get(d, t, 'unproject_error_m', 'median'), '.2f', 100)} / "
                                                f"{f(get(d, t, 'unproject_error_m', 'p90'), '.2f', 100)} cm" for t in tasks],
        ["frames/s: rectify, disparity, depth, track (tables cached)"] + [
            ", ".join(f(get(d, t, "stage_frames_per_s", k), ".1f") for k in ("rectify", "disparity", "depth", "track"))
            for t in tasks],
        ["rectify + disparity + depth frames/s; with the remap tables"] + [
            f"{f(get(d, t, 'stereo_frames_per_s'), '.1f')}; {f(get(d, t, 'stereo_frames_per_s_with_tables'), '.1f')}"
            for t in tasks],
    ]
    errors = [f"{t}: {d[t]['error']}" for t in tasks if "error" in d[t]]
    text = "**In the wild** (`perception.sim_depth`, wild-000 of each task, whole demo):\n\n"
    text += table(["wild-000", *tasks], rows) + ("\n\nFailed: " + "; ".join(errors) if errors else "")
    sc = p.get("sim_scene", {})
    st = [t for t in TASKS if t in sc]
    if st:
        def rng(v):
            vals = list((v or {}).values())
            return f"{min(vals):.3f}–{max(vals):.3f}" if vals else "—"
        rows = [["triangulated fingertips median / p90 (frames dropped)"] + [
                    f"{f(get(sc, t, 'fingertip_error_m', 'median'), '.1f', 1e3)} / "
                    f"{f(get(sc, t, 'fingertip_error_m', 'p90'), '.1f', 1e3)} mm "
                    f"({get(sc, t, 'dropped_frames', default='—')} of {get(sc, t, 'frames', default='—')})" for t in st],
                ["segment IoU (both views)"] + [rng(get(sc, t, "segment_iou")) for t in st],
                ["track δ_avg; 3D error median"] + [f"{rng(get(sc, t, 'tracking_delta_avg'))}; "
                                                    f"{f(get(sc, t, 'unproject_error_m', 'median'), '.1f', 1e3)} mm" for t in st]]
        text += "\n\n**In scene** (`perception.sim_scene`, scene-000):\n\n" + table(["scene-000", *st], rows)
    m = p.get("motorcycle", {})
    mrows = [[k, f(v.get("bad"), ".1%"), f(v.get("density"), ".2f"), f(v.get("ms_per_pair"), ".0f")]
             for k, v in m.items() if isinstance(v, dict)]
    if mrows:
        text += ("\n\n**Stereo on real ground truth** (`perception.motorcycle`: Middlebury Motorcycle, bad-2.0 with "
                 "missing counted as error):\n\n" + table(["matcher", "bad-2.0", "density", "ms per pair"], mrows))
    pc = get(p, "perturbed_calibration", "summary")
    if pc:
        text += (f"\n\n**A turned calibration** (`perception.perturbed_calibration`, right camera turned 0.3–1.0°, "
                 f"refinement applied {pc.get('applied')}): median \\|rel err\\| as given "
                 f"{f(pc.get('as_given_median_abs_rel'), '.2%')}, refined {f(pc.get('refined_median_abs_rel'), '.2%')}; "
                 f"density {f(pc.get('as_given_density_gt_0.3_1.0m'), '.3f')} → "
                 f"{f(pc.get('refined_density_gt_0.3_1.0m'), '.3f')}; refined rotation "
                 f"{f(pc.get('rotation_error_deg_median'), '.3f')}° from the truth (median), "
                 f"{f(pc.get('refinement_seconds_median'), '.1f')} s per refinement.")
    a = p.get("aria_sample", {})
    if a:
        text += "\n\n**The real Aria Gen 2 sample** (`perception.aria_sample`): " + (a["skipped"] if "skipped" in a else (
            f"{a.get('frames')} frames; stereo depth at the on-device hand landmarks' pixels vs their own depth, median "
            f"\\|difference\\| {f(get(a, 'pipeline_defaults', 'median_abs_diff_m'), '.2f')} m (refined calibration), "
            f"{f(get(a, 'factory_calibration', 'median_abs_diff_m'), '.2f')} m (factory)."))
    text += real_hands(p.get("real_hands"))
    return text


def real_hands(rh: dict | None) -> str:
    if not rh:
        return ""
    sc, am = rh.get("rgbd_scene") or {}, rh.get("aria_mediapipe") or {}
    text = "\n\n**Real hands and real RGB-D folders** (`perception.real_hands`)"
    if sc:
        d = get(sc, "rgbd_vs_sim") or {}
        mp = sc.get("mediapipe") or {}
        text += (f": the in-scene {sc.get('task')} demo (seed {sc.get('seed')}, {sc.get('frames')} frames) written as an "
                 f"`aina-rgbd/1` folder gives the simulator's own folder's fingertips and object points within "
                 f"{f(get(d, 'fingertips', 'max_m'), '.1f', 1e3)} / {f(get(d, 'object_points', 'max_m'), '.1f', 1e3)} mm "
                 f"(tolerance {f(sc.get('tolerance_m'), '.0f', 1e3)} mm), the same visibility: "
                 f"{d.get('object_visible_equal', '—')}; with MediaPipe on it: "
                 + (mp.get("skipped") or mp.get("error") or
                    f"{mp.get('triangulated_frames')} frames triangulated, fingertips "
                    f"{f(get(mp, 'fingertip_error_m', 'median'), '.1f', 100)} cm from the truth (median)") + ".")
    if am:
        if "skipped" in am:
            text += f" Aria Gen 2 sample with MediaPipe: {am['skipped']}."
        else:
            px = "; ".join(f"{k} {v.get('frames_detected')} frames, {f(v.get('median_px'), '.1f')} px"
                           for k, v in (am.get("px_2d") or {}).items())
            cm = "; ".join(f"{k} {f(v.get('median_cm'), '.1f')} cm" for k, v in (am.get("cm_3d") or {}).items())
            text += (f" Aria Gen 2 sample ({am.get('frames')} frames), MediaPipe against the on-device hand tracking, "
                     f"2D: {px}; 3D (`ingest.hands=stereo_mediapipe`): {cm} (target ≤ {am.get('target_cm')} cm).")
    return text


def alignment(res: dict | None) -> str:
    al = get(res, "alignment")
    if not al:
        return NOT_MEASURED
    labels = {"method_aina": "AINA's method, true inputs (every registry demo)",
              "method_refined": "+ object-cloud refinement within ±90°, true inputs",
              "pipeline_quick": "through perception, `PRESET=quick`"}
    rows = []
    for mode, label in labels.items():
        per = al.get(mode, {})
        rows.append([label] + [f"{f(get(per, t, 'yaw_abs_deg_median'), '.2f')}° / {f(get(per, t, 'yaw_abs_deg_max'), '.1f')}°; "
                               f"{f(get(per, t, 'translation_m_median'), '.2f', 100)} cm" for t in TASKS])
    return table(["yaw median / max; translation median at the object centroid", *TASKS], rows)


def contact_error(c: dict | None) -> str:
    """``median; (bx, by, bz)`` in cm of a contact-error summary, or a dash."""
    if not c or not c.get("contacts"):
        return "—"
    return f"{f(c.get('median_cm'), '.1f')}; (" + ", ".join(f(b, '+.1f') for b in c.get("bias_cm") or []) + ")"


def learning(res: dict | None) -> str:
    tr, pol, rob = get(res, "training"), get(res, "policy"), get(res, "robot")
    if not (tr or pol or rob):
        return NOT_MEASURED
    parts = []
    if tr:
        rows = [[label] + [f"{f(get(tr, t, key, 'val_ade_cm'), '.1f')} / {f(get(tr, t, key, 'val_fde_cm'), '.1f')}"
                           for t in TASKS]
                for key, label in (("model", "the defaults"), ("no_objects", "without object points"),
                                   ("constant_velocity", "constant velocity"))]
        parts.append("**Policy** (`training`: the cached `train` stage, quick preset; val ADE / FDE, cm):\n\n"
                     + table(["quick preset", *TASKS], rows))
        contact = [[label] + [contact_error(get(tr, t, "model", key)) for t in TASKS]
                   for key, label in (("val_contact_error", "the whole plan (Tp frames)"),
                                      ("val_contact_error_executed", "the executed chunk (`evaluate.execute_steps`)"))]
        parts.append("Its error at the held-out demos' contacts (the press, the hook, the grasp: target fingertips "
                     "touching the object): median; mean error vector x / y / z, cm:\n\n"
                     + table(["held-out contacts", *TASKS], contact))
    if pol:
        c, pa = get(pol, "presets", "cpu") or {}, get(pol, "presets", "paper") or {}
        parts.append(f"Parameters (`policy`): `cpu` {f(c.get('parameters'), '.3g', 1e-6)} M "
                     f"({f(c.get('train_samples_per_s_1_thread'), '.0f')} training windows/s on one thread"
                     + (f"; {f(c['train_samples_per_s_1_thread_random_tokens'], '.0f')} with a uniform object-token "
                        "subset instead of farthest-point" if "train_samples_per_s_1_thread_random_tokens" in c else "")
                     + "), "
                     f"`paper` {f(pa.get('parameters'), '.4g', 1e-6)} M ({f(pa.get('train_samples_per_s'), '.2f')} windows/s).")
    if rob:
        parts.append(f"IK (`robot`, {rob.get('targets')} reachable targets): "
                     f"{f(get(rob, 'reachable', 'solve_ms', 'median'), '.2f')} ms per solve (median), worst-fingertip "
                     f"residual {f(get(rob, 'reachable', 'worst_tip_residual_mm', 'median'), '.2f')} mm (median), "
                     f"{f(get(rob, 'reachable', 'fraction_within_2mm'), '.0%')} within 2 mm.")
    return "\n\n".join(parts)


def closed_loop(res: dict | None) -> str:
    ev, rc, ab = get(res, "evaluation"), get(res, "replay_ceiling"), get(res, "ablation")
    if not (ev or rc or ab):
        return NOT_MEASURED
    parts = []
    if ev:
        tasks = [t for t in TASKS if t in ev.get("tasks", {})]
        labels = (("replay_pose", "retargeted in-scene demo replayed by the object's pose"),
                  ("replay_pose_perception", "… observing through `obs=perception`"),
                  ("replay_relative", "… shifted by the object's centroid only"),
                  ("human_relative", "the human fingertips unchanged, centroid-shifted"),
                  ("hold_still", "hold still"))
        rows = [[label] + [rate(get(ev, "tasks", t, key)) for t in tasks] for key, label in labels]
        rows.append(["ms per control step without the policy: oracle; perception"] + [
            f"{f(get(ev, 'tasks', t, 'timing', 'ms_step_without_policy', 'median'), '.1f')}; "
            f"{f(get(ev, 'tasks', t, 'timing_perception', 'ms_step_without_policy', 'median'), '.0f')}" for t in tasks])
        parts.append(f"**What the robot can do when it knows where the object is** (`evaluation`, "
                     f"{len(ev.get('seeds', []))} seeds, above-table start):\n\n" + table(["scripted", *tasks], rows))
    if rc:
        parts.append("**The data's ceiling** (`replay_ceiling`, quick preset: every training episode × the first "
                     "seeds): " + ", ".join(f"{t} {rate(rc[t])}" for t in TASKS if t in rc) + ".")
    if ab:
        rows = [[r.get("row", r["variant"]), rate(r) if "successes" in r else r.get("error", "—"),
                 f(r.get("paper"), ".0%")] for r in ab["rows"]]
        parts.append(f"**Table I** (`ablation`: `make ablation` with `{' '.join(ab['overrides'])}`; every variant "
                     f"trained and evaluated on the same seeds):\n\n"
                     + table(["variant", "success (Wilson 95%)", "paper (real robot)"], rows))
    return "\n\n".join(parts)


def render(default: dict | None, full: dict | None, by_hand: str) -> str:
    sections = [  # (title, body, the command that measures it)
        ("Engine", engine(default, get(full, "noop_large")), "make bench"),
        ("One demo per task through the pipeline", pipeline(default), "make bench"),
        ("Simulation", simulation(full), "make bench-full"),
        ("Perception", perception(full), "make bench-full"),
        ("Alignment", alignment(full), "make bench-full"),
        ("Policy, IK", learning(full), "make bench-full"),
        ("Closed loop", closed_loop(full), "make bench-full"),
    ]
    out = ["# Benchmarks", "",
           "<!-- generated by benchmarks/docs.py from benchmarks/results*.json and benchmarks/by_hand.md:",
           "     edit those, then `make bench-docs` -->", "",
           "The current figures: those of the last `make bench` and `make bench-full`, then, apart, the",
           "figures measured by other commands and kept by hand.", "", "## Protocol", "", PROTOCOL, "",
           "The runs on this page:", "", run_line(default, "`make bench`"), run_line(full, "`make bench-full`"), ""]
    for title, body, command in sections:
        out += [f"## {title}", "", f"Not measured: `{command}` has not written its JSON." if body == NOT_MEASURED
                else f"`{command}`:\n\n{body}", ""]
    out += [by_hand.rstrip(), ""]
    return "\n".join(out)


def _load(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.is_file() else None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 when docs/benchmarks.md is not what the JSON gives")
    args = ap.parse_args()
    page = render(_load(DEFAULT_JSON), _load(FULL_JSON), BY_HAND.read_text())
    if args.check:
        stale = not PAGE.is_file() or PAGE.read_text() != page
        print(f"{PAGE.relative_to(REPO)} is {'stale: run make bench-docs' if stale else 'up to date'}")
        return int(stale)
    PAGE.write_text(page)
    print(f"wrote {PAGE.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
