"""`make bench` (the default tier, ≤ 15 min on 2 cores) and `make bench-full`: figures written to
benchmarks/results.json and benchmarks/results-full.json; `benchmarks/docs.py` turns them into
docs/benchmarks.md.

The default tier: the engine figures below and one in-scene + one wild demo per task through the
whole pipeline (benchmarks/pipeline.py). The full tier: the simulator, every registry demo's
physics, the perception evaluation against the simulator's truth, alignment, policy, IK, the
scripted closed-loop baselines, the replay ceiling and Table I (the ablation, quick preset).

Engine figures:
- no-op `aina run` / `aina status` on a fully cached pipeline shaped like the dataset
  (7 per-recording stages x R recordings + 2 per-task stages), R = 51 and larger,
  wall time of the whole command (interpreter start included), median of repeats;
- store throughput: a ~200 MB float32 entry written (write + checksums + publish) and
  read back through the store vs numpy.save / numpy.load on the same disk, as ratios;
- read overhead of the per-chunk crc32c codec: the same entry written with and without
  it, read back interleaved, as the with/without ratio per codec (budget: <= 1.10).
Compare ratios, not absolute numbers: machines are noisy.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PER_RECORDING = ["ingest", "rectify", "disparity", "depth", "segment", "track", "unproject"]

STAGES_PY = '''"""Cheap stand-in stages with the real pipeline's shape."""
import numpy as np


def source(recording):
    return {"x": np.load(recording["path"])}


def burn(prev, *, seconds: float = 0.3, megabytes: float = 0.0):
    """CPU-bound for about `seconds` (single-threaded numpy sorts), then `megabytes` of output."""
    import time

    rng = np.random.default_rng(int(np.asarray(prev["x"])[0]))
    t = time.process_time()
    while time.process_time() - t < seconds:
        np.sort(rng.random(200_000))
    n = int(megabytes * (1 << 20) / 4)
    return {"x": np.asarray(prev["x"]) + 1, "payload": rng.random(n, dtype=np.float32)}


def step(prev):
    return {"x": np.asarray(prev["x"]) + 1}


def gather(prev):
    return {"x": np.stack([np.asarray(prev[k]["x"]) for k in sorted(prev)])}


def single(prev):
    return {"x": np.asarray(prev["x"]) * 2}
'''


def make_project(root: Path, recordings: int, chain: list[str] | None = None, fn: str = "step",
                 per_task: bool = True, burn: str = "{seconds: 0.3, megabytes: 0.0}") -> None:
    (root / "benchstages").mkdir(parents=True)
    (root / "benchstages" / "__init__.py").write_text("")
    (root / "benchstages" / "chain.py").write_text(STAGES_PY)
    (root / "data_registry").mkdir()
    (root / "raw").mkdir()
    recs = []
    for i in range(recordings):
        np.save(root / "raw" / f"r{i:04d}.npy", np.full(16, i, np.float32))
        recs.append(f"  - {{id: wild-{i:04d}, role: wild, path: raw/r{i:04d}.npy}}")
    (root / "data_registry" / "bench.yaml").write_text("name: bench\nrecordings:\n" + "\n".join(recs) + "\n")
    lines = ["defaults:", "  - data_registry@task: bench", "  - _self_", "cache: {dir: .aina-cache}", "stages:"]
    prev = None
    for s in chain or PER_RECORDING:
        lines += [f"  {s}:", f"    fn: benchstages.chain:{'source' if prev is None else fn}", "    per: recording"]
        lines += ["    source: path"] if prev is None else [f"    inputs: [{{stage: {prev}, as: prev}}]"]
        lines += ["    params: {}"] if prev is None or fn != "burn" else [f"    params: {burn}"]
        prev = s
    if per_task:
        lines += ["  align_all:", "    fn: benchstages.chain:gather", "    per: task",
                  f"    inputs: [{{stage: {prev}, as: prev}}]", "  train:", "    fn: benchstages.chain:single",
                  "    per: task", "    inputs: [{stage: align_all, as: prev}]"]
    (root / "pipeline.yaml").write_text("\n".join(lines) + "\n")


def timed(cmd: list[str], env: dict, cwd: Path, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        subprocess.run(cmd, env=env, cwd=cwd, check=True, capture_output=True)
        out.append(time.perf_counter() - t)
    return out


def bench_noop(recordings: int, repeats: int, workdir: Path) -> dict:
    root = workdir / f"noop-{recordings}"
    make_project(root, recordings)
    env = {**os.environ, "AINA_PROJECT": str(root), "XDG_CACHE_HOME": str(root / "xdg"), "CI": "1",
           "PYTHONPATH": str(REPO)}
    aina = [sys.executable, "-m", "aina_pipe.cli"]
    t = time.perf_counter()
    subprocess.run([*aina, "run", "-q", "-j", "2"], env=env, cwd=root, check=True, capture_output=True)
    cold = time.perf_counter() - t
    entries = recordings * len(PER_RECORDING) + 2
    sys.path.insert(0, str(REPO))
    from aina_pipe.engine.ledger import read_rows

    ledger = read_rows(root / ".aina-cache" / "ledger")  # what the cold run executed, from the run ledger
    assert len(ledger) == entries and all(r["status"] == "done" for r in ledger)
    # first cached run composes the config once more only if the memo is missing; drop it to measure that too
    shutil.rmtree(root / "xdg", ignore_errors=True)
    first_noop = timed([*aina, "run", "-q"], env, root, 1)[0]
    run = timed([*aina, "run", "-q"], env, root, repeats)
    status = timed([*aina, "status"], env, root, repeats)
    status_json = timed([*aina, "status", "--json"], env, root, repeats)
    return {"recordings": recordings, "entries": entries, "cold_run_j2_s": cold,
            "cold_mean_job_ms_from_ledger": 1e3 * statistics.mean(r["seconds"] for r in ledger),
            "noop_run_first_after_config_change_s": first_noop,
            "noop_run_s": statistics.median(run), "status_s": statistics.median(status),
            "status_json_s": statistics.median(status_json), "noop_run_all_s": run, "status_all_s": status}


def _env(root: Path) -> dict:
    return {**os.environ, "AINA_PROJECT": str(root), "XDG_CACHE_HOME": str(root / "xdg"), "CI": "1",
            "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


def _run(root: Path, *args: str) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "aina_pipe.cli", "run", "-q", *args], env=_env(root), cwd=root, check=True,
                   capture_output=True)
    return time.perf_counter() - t


def bench_executors(workdir: Path, items: int = 24, seconds: float = 0.6) -> dict:
    """-j 1 vs -j 2 on a CPU-bound stage (local and Dask), and per-task overhead on trivial jobs."""
    root = workdir / "exec"
    make_project(root, items, chain=["ingest", "work"], fn="burn", per_task=False,
                 burn=f"{{seconds: {seconds}, megabytes: 0.0}}")
    res = {"items": items, "cpu_seconds_per_item": seconds}
    have_dask = True
    try:
        import distributed  # noqa: F401
    except ImportError:
        have_dask = False
    _run(root, "ingest")  # the sources, so that only `work` is timed
    for label, args in [("local_j1", ["-j", "1"]), ("local_j2", ["-j", "2"])] + \
            ([("dask_j2", ["-j", "2", "executor.name=dask"])] if have_dask else []):
        shutil.rmtree(root / ".aina-cache" / "objects" / "work", ignore_errors=True)
        res[label + "_s"] = _run(root, "work", *args)
    res["speedup_local_j2"] = res["local_j1_s"] / res["local_j2_s"]
    if have_dask:
        res["speedup_dask_j2_vs_local_j1"] = res["local_j1_s"] / res["dask_j2_s"]
    # per-task overhead: trivial jobs, minus the same command with everything cached
    triv = workdir / "trivial"
    make_project(triv, 60, chain=["ingest", "work"], fn="step", per_task=False)
    _run(triv, "ingest")
    noop = statistics.median(_run(triv, "ingest") for _ in range(3))
    for label, args in [("local_j1", ["-j", "1"]), ("local_j2", ["-j", "2"])] + \
            ([("dask_j2", ["-j", "2", "executor.name=dask"])] if have_dask else []):
        shutil.rmtree(triv / ".aina-cache" / "objects" / "work", ignore_errors=True)
        res[f"overhead_ms_per_task_{label}"] = 1e3 * (_run(triv, "work", *args) - noop) / 60
    return res


def bench_remote(workdir: Path, items: int = 12, megabytes: float = 8.0) -> dict:
    """Satisfying a fully cached task from the remote tier (S3 API on loopback) vs locally."""
    try:
        import boto3
        from moto.server import ThreadedMotoServer
    except ImportError:
        return {"skipped": "moto/boto3 not installed"}
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=port, verbose=False)
    server.start()
    creds = {"AWS_ACCESS_KEY_ID": "bench", "AWS_SECRET_ACCESS_KEY": "bench", "AWS_DEFAULT_REGION": "us-east-1"}
    os.environ.update(creds)
    try:
        boto3.client("s3", endpoint_url=f"http://127.0.0.1:{port}", region_name="us-east-1").create_bucket(Bucket="bench")
        root = workdir / "remote"
        make_project(root, items, chain=["ingest", "work"], fn="burn", per_task=False,
                     burn=f"{{seconds: 0.0, megabytes: {megabytes}}}")
        remote = ["cache.remote=s3://bench/aina", f"+cache.remote_options.endpoint_url=http://127.0.0.1:{port}"]
        a = _run(root, "cache.dir=" + str(root / "cache-a"), *remote)
        local_hit = statistics.median(_run(root, "cache.dir=" + str(root / "cache-a"), *remote) for _ in range(3))
        b = _run(root, "cache.dir=" + str(root / "cache-b"), *remote)
        mb = sum(f.stat().st_size for f in (root / "cache-b" / "objects").rglob("*") if f.is_file()) / 1e6
        return {"entries": 2 * items, "megabytes": mb, "compute_and_upload_s": a, "local_hit_s": local_hit,
                "remote_hit_s": b, "remote_hit_ms_per_MB": 1e3 * (b - local_hit) / mb,
                "remote_over_local": b / local_hit}
    finally:
        server.stop()


def bench_simulation(workdir: Path, frames: int = 30) -> dict:
    """Recording simulator speed (frames/s) and bytes per frame, in the wild and in scene. In the
    wild twice, one after the other: rendering only the SLAM pixels the default rectification reads
    (as the simulate stage does) and the whole fisheye images; their ratio is the figure to quote.
    Each variant first simulates one frame, so the timed run finds its tables built, as a worker does
    from its second recording on (rectification and remap tables: ~5 s once per process)."""
    import functools

    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.path.insert(0, str(REPO))
    try:
        from aina_pipe.sim.recording import simulate_scene_recording, simulate_wild_recording
    except ImportError as exc:
        return {"skipped": str(exc)}
    from stage_params import stage_params

    rect = stage_params("rectify")
    for_rect = {k: rect[k] for k in ("focal_scale", "width", "height", "min_depth_m")}
    variants = {"wild_whole_fisheye": functools.partial(simulate_wild_recording, render_for_rectification=None),
                "wild": functools.partial(simulate_wild_recording, render_for_rectification=for_rect),
                "scene": simulate_scene_recording}
    out = {}
    for label, fn in variants.items():
        fn("toaster", 2, workdir / f"warm-{label}", max_frames=1)
        t = time.perf_counter()
        summary = fn("toaster", 1, workdir / f"sim-{label}", max_frames=frames)
        wall = time.perf_counter() - t
        out[label] = {"frames": summary["frames"], "wall_s": wall, "frames_per_s": summary["frames"] / wall,
                      "megabytes_per_frame": summary["bytes"] / 1e6 / summary["frames"]}
    out["wild_speedup_rendering_for_rectification"] = out["wild_whole_fisheye"]["wall_s"] / out["wild"]["wall_s"]
    return out


def bench_demo_success(limit: int | None = None) -> dict:
    """Physics-only outcome of every simulated demo in each task's registry (the default 1 + 50):
    how many do their task, with a Wilson 95 % interval and the failing recordings."""
    import yaml

    sys.path.insert(0, str(REPO))
    from aina_pipe.metrics import wilson_interval
    from aina_pipe.sim.episode import demo_outcome
    from stage_params import scene_layout

    out = {}
    for task in ("toaster", "drawer", "toy"):
        recs = yaml.safe_load((REPO / "data_registry" / f"{task}.yaml").read_text())["recordings"][:limit]
        t = time.perf_counter()
        scene_kw = {"layout": scene_layout((f"task={task}",))}  # the in-scene layout the simulate stage composes
        ok = {r["id"]: demo_outcome(task, r["seed"], r["kind"], **(scene_kw if r["kind"] == "sim_scene" else {}))["success"]
              for r in recs}
        k = sum(ok.values())
        out[task] = {"success": k, "n": len(ok), "wilson95": wilson_interval(k, len(ok)),
                     "failed": [i for i, v in ok.items() if not v], "s_per_demo": (time.perf_counter() - t) / len(ok)}
    return out


def _depth_like(mb: int):
    """(frames, 512, 512) float32, ~`mb` MB: a smooth surface plus sensor noise, metres."""
    frames = mb * (1 << 20) // (512 * 512 * 4)
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:512, 0:512].astype(np.float32) / 512
    base = 0.8 + 0.3 * xx + 0.1 * np.sin(6 * yy)
    return (base[None] + rng.normal(0, 0.004, (frames, 512, 512))).astype(np.float32)


def _write_entry(store, key: str, data, codec: str, checksums: bool = True) -> None:
    from aina_pipe.engine.writer import EntryWriter

    staging = store.new_staging_dir()
    w = EntryWriter(staging, codec=codec, checksums=checksums)
    w.write("depth", data, frame="rectified_left", units="m")
    written = w.finish()
    store.seal(staging, {"stage": "depth", "key": key, "record": {}, "arrays": w.arrays, "attrs": w.attrs}, written)
    store.publish(staging, "depth", key)


def bench_read_checksum_overhead(workdir: Path, mb: int = 200, repeats: int = 11) -> dict:
    """One depth-like entry written with and without the crc32c codec, per cache codec, read whole
    `repeats` times each way, interleaved (the order rotates), from the page cache (the CPU cost is
    what the checksum adds): through the entry (`entry["depth"][:]`, the chunk-file path) and
    through zarr's own pipeline (`._target[:]`). Per path: the median of the paired with/without
    wall-time ratios, fastest over fastest, and the ratio of median process CPU times (threads
    included; the least disturbed by other load). And one crc32c pass over the bytes alone."""
    sys.path.insert(0, str(REPO))
    from aina_pipe.engine.store import Store

    data = _depth_like(mb)
    out = {"array": f"{len(data)}x512x512 float32 (depth-like)", "megabytes": data.nbytes / 1e6, "repeats": repeats}
    ways = {"entry_with": (True, "entry"), "entry_without": (False, "entry"),
            "zarr_with": (True, "zarr"), "zarr_without": (False, "zarr")}
    for codec in ("none", "auto"):
        store = Store(workdir / f"crc-{codec}")
        keys = {True: "c1" * 32, False: "c0" * 32}
        for checksums, key in keys.items():
            _write_entry(store, key, data, codec, checksums)
        wall: dict[str, list[float]] = {w: [] for w in ways}
        cpu: dict[str, list[float]] = {w: [] for w in ways}
        names = list(ways)
        for rep in range(repeats + 1):  # round 0 warms the page cache and is dropped
            for way in names[rep % len(names):] + names[:rep % len(names)]:
                checksums, path = ways[way]
                t, c = time.perf_counter(), time.process_time()
                array = store.open_entry("depth", keys[checksums])["depth"]
                back = array[:] if path == "entry" else array._target[:]
                if rep:
                    wall[way].append(time.perf_counter() - t)
                    cpu[way].append(time.process_time() - c)
                assert np.array_equal(back, data)
        shutil.rmtree(store.root)
        out[codec] = {}
        for path in ("entry", "zarr"):
            w, wo = f"{path}_with", f"{path}_without"
            out[codec][path] = {"read_with_crc32c_s": statistics.median(wall[w]),
                                "read_without_s": statistics.median(wall[wo]),
                                "ratio_with_over_without": statistics.median(a / b for a, b in zip(wall[w], wall[wo])),
                                "ratio_fastest": min(wall[w]) / min(wall[wo]),
                                "ratio_cpu": statistics.median(cpu[w]) / statistics.median(cpu[wo])}
        out[codec]["entry_over_zarr_without"] = statistics.median(
            a / b for a, b in zip(wall["entry_with"], wall["zarr_without"]))
    out["crc32c_alone_s"] = _crc32c_seconds(data)
    return out


def _crc32c_seconds(data, repeats: int = 5) -> float:
    """The fastest of `repeats` crc32c passes over `data`: the work the checksum adds to a read."""
    from aina_pipe.engine.chunk_read import crc32c

    view = memoryview(data).cast("B")
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        crc32c(view)
        best = min(best, time.perf_counter() - t)
    return best


def bench_store(workdir: Path, mb: int = 200, codec: str = "auto", repeats: int = 7) -> dict:
    """Interleaved rounds of numpy.save/load and store write/read on the same disk, each write
    starting after os.sync() (no earlier dirty pages throttling it); ratios are medians of the
    per-round ratios (paired, so machine noise largely cancels)."""
    sys.path.insert(0, str(REPO))
    from aina_pipe.engine.store import Store

    data = _depth_like(mb)
    frames, nbytes = len(data), data.nbytes
    times: dict[str, list[float]] = {k: [] for k in ("numpy_save", "numpy_load", "store_write", "store_read", "store_verify")}
    for rep in range(repeats):
        npy = workdir / f"plain-{rep}.npy"
        os.sync()
        t = time.perf_counter(); np.save(npy, data); times["numpy_save"].append(time.perf_counter() - t)
        t = time.perf_counter(); np.load(npy); times["numpy_load"].append(time.perf_counter() - t)
        npy.unlink()
        store = Store(workdir / f"cache-{codec}-{rep}")
        key = "ee" * 32
        os.sync()
        t = time.perf_counter()
        _write_entry(store, key, data, codec)
        times["store_write"].append(time.perf_counter() - t)
        t = time.perf_counter()
        back = store.open_entry("depth", key)["depth"][:]
        times["store_read"].append(time.perf_counter() - t)
        assert np.array_equal(back, data)
        t = time.perf_counter(); assert not store.verify_entry("depth", key); times["store_verify"].append(time.perf_counter() - t)
        on_disk = sum(f.stat().st_size for f in store.layout.entry_dir("depth", key).rglob("*")) / 1e6
        shutil.rmtree(store.root)
    res = {"array": f"{frames}x512x512 float32 (depth-like)", "megabytes": nbytes / 1e6, "codec": codec,
           "repeats": repeats, "store_bytes_on_disk_mb": on_disk}
    for k, v in times.items():
        res[k + "_s"] = statistics.median(v)
        res[k + "_MBps"] = nbytes / 1e6 / res[k + "_s"]
    res["write_ratio_store_over_numpy"] = statistics.median(
        a / b for a, b in zip(times["numpy_save"], times["store_write"]))
    res["read_ratio_store_over_numpy"] = statistics.median(
        a / b for a, b in zip(times["numpy_load"], times["store_read"]))
    return res


TIERS = ("default", "full")
OUT = {"default": REPO / "benchmarks" / "results.json", "full": REPO / "benchmarks" / "results-full.json"}
ABLATION = ("task=toaster", "preset=quick", "evaluate.obs=oracle")  # Table I: `make ablation` with these


def engine_sections(results: dict, tmp: Path, recordings: list[int], repeats: int) -> None:
    results["noop"] = []
    for r in recordings:
        row = bench_noop(r, repeats, tmp)
        results["noop"].append(row)
        print(f"no-op R={r:4d} ({row['entries']} entries): run {row['noop_run_s']:.3f} s, "
              f"status {row['status_s']:.3f} s (cold run -j2 {row['cold_run_j2_s']:.1f} s)", flush=True)
    if len(results["noop"]) > 1:
        a, b = results["noop"][0], results["noop"][-1]
        results["noop_growth"] = {
            "entries_ratio": b["entries"] / a["entries"],
            "run_time_ratio": b["noop_run_s"] / a["noop_run_s"],
            "status_time_ratio": b["status_s"] / a["status_s"],
            "run_ms_per_entry_marginal": 1e3 * (b["noop_run_s"] - a["noop_run_s"]) / (b["entries"] - a["entries"]),
            "status_ms_per_entry_marginal": 1e3 * (b["status_s"] - a["status_s"]) / (b["entries"] - a["entries"]),
        }
    results["store"] = [bench_store(tmp, codec=c) for c in ("none", "auto")]
    for s in results["store"]:
        print(f"store ({s['codec']}): write {s['store_write_MBps']:.0f} MB/s vs numpy {s['numpy_save_MBps']:.0f} "
              f"(ratio {s['write_ratio_store_over_numpy']:.2f}); read {s['store_read_MBps']:.0f} vs "
              f"{s['numpy_load_MBps']:.0f} (ratio {s['read_ratio_store_over_numpy']:.2f})", flush=True)
    results["read_checksum_overhead"] = ro = bench_read_checksum_overhead(tmp)
    print("crc32c read overhead (with / without: paired wall median; fastest; CPU): " + ", ".join(
        f"{c} {p} {r['ratio_with_over_without']:.3f}; {r['ratio_fastest']:.3f}; {r['ratio_cpu']:.3f}"
        for c in ("none", "auto") for p, r in ((p, ro[c][p]) for p in ("entry", "zarr"))), flush=True)
    results["executors"] = e = bench_executors(tmp)
    print(f"executors: -j1 {e['local_j1_s']:.1f} s, -j2 {e['local_j2_s']:.1f} s (x{e['speedup_local_j2']:.2f})"
          + (f", dask -j2 {e['dask_j2_s']:.1f} s" if "dask_j2_s" in e else "")
          + "; overhead ms/task " + ", ".join(f"{k[21:]} {v:.0f}" for k, v in e.items() if k.startswith("overhead")),
          flush=True)
    results["remote"] = bench_remote(tmp)
    print(f"remote: {results['remote']}", flush=True)


def pipeline_section(results: dict, cache_dir: Path) -> None:
    from pipeline import bench_pipeline

    results["pipeline"] = p = bench_pipeline(cache_dir)
    for task, v in p["tasks"].items():
        print(f"pipeline {task}: {v['wall_s']:.0f} s ({v['executed']} entries), stage s {v['stage_s']}; "
              f"train {v.get('train')}; evaluate {v.get('evaluate')}"
              + (f"; failed {v['failed']}" if v["failed"] else ""), flush=True)


def simulation_sections(results: dict, tmp: Path) -> None:
    results["simulation"] = bench_simulation(tmp)
    print(f"simulation: {results['simulation']}", flush=True)
    results["demo_success"] = bench_demo_success()
    print("simulated demos doing their task: " + ", ".join(
        f"{t} {v['success']}/{v['n']} (failed {v['failed']})" for t, v in results["demo_success"].items()), flush=True)


def perception_section(results: dict, tmp: Path) -> None:
    from perception import bench_perception

    results["perception"] = p = bench_perception(tmp / "perception")
    print("stereo, Motorcycle bad-2.0 (missing = error): " + ", ".join(
        f"{k} {v['bad']:.3f} (density {v['density']:.2f}, {v['ms_per_pair']:.0f} ms)"
        for k, v in p["motorcycle"].items() if isinstance(v, dict)), flush=True)
    for task, v in p["sim_depth"].items():
        if "error" in v:
            print(f"depth, simulated {task}: {v['error']}", flush=True)
            continue
        print(f"depth, simulated {task}: median |rel| {v['median_abs_rel']:.4f}, density "
              f"{v['density_gt_0.3_1.0m']:.2f}; rectify + disparity + depth {v['stereo_frames_per_s']:.1f} "
              f"frames/s ({v['stereo_frames_per_s_with_tables']:.1f} with the {v['rectify_tables_s']:.1f} s "
              f"remap tables); frames/s per stage {v['stage_frames_per_s']}", flush=True)
    print(f"aria sample: {p['aria_sample']}", flush=True)
    pc = p["perturbed_calibration"]
    print(f"calibration turned 0.3-1.0 deg ({pc['task']}, {pc['frames']} frames): true calibration "
          f"{pc['true_calibration']}; {pc['summary']}", flush=True)


def learning_sections(results: dict) -> None:
    from align import bench_alignment_method, bench_alignment_pipeline
    from evaluation import bench_evaluation, bench_replay_ceiling, sweep_contact_thresholds
    from policy import bench_policy
    from robot import bench_robot
    from training import bench_training

    results["alignment"] = al = {"method_aina": bench_alignment_method(fit_prompts="all"),
                                 "method_refined": bench_alignment_method(refine_search_deg=90.0),
                                 "pipeline_quick": bench_alignment_pipeline("quick")}
    for mode, per_task in al.items():
        print(f"alignment {mode}: " + ", ".join(
            f"{t} yaw {v.get('yaw_abs_deg_median', float('nan')):.1f}° (max {v.get('yaw_abs_deg_max', float('nan')):.1f}°), "
            f"translation {100 * v.get('translation_m_median', float('nan')):.1f} cm" for t, v in per_task.items()), flush=True)
    results["policy"] = bench_policy()
    results["training"] = tr = bench_training("quick")
    for t, v in tr.items():
        print(f"training {t} (quick): " + ", ".join(f"{k} ADE {x.get('val_ade_cm')}" for k, x in v.items()), flush=True)
    results["robot"] = bench_robot()
    print(f"robot: {json.dumps({k: v for k, v in results['robot'].items() if not isinstance(v, dict)})}", flush=True)
    results["evaluation"] = ev = bench_evaluation(range(10))
    results["replay_ceiling"] = rc = bench_replay_ceiling("quick")
    results["contact_threshold_sweep"] = sweep_contact_thresholds()
    for t, v in rc.items():
        print(f"replay ceiling {t} (quick): {v.get('successes')}/{v.get('n')}", flush=True)
    for t, v in ev["tasks"].items():
        print(f"closed loop {t}: " + ", ".join(f"{k} {v[k]['successes']}/{v[k]['n']}" for k in (
            "replay_relative", "replay_pose", "replay_pose_perception", "human_relative", "hold_still")
            if k in v) + f"; ms/step oracle {v['timing']['ms_step_without_policy']['median']}"
            + (f", perception {v['timing_perception']['ms_step_without_policy']['median']}"
               if "timing_perception" in v else ""), flush=True)


def ablation_section(results: dict, jobs: int = 2) -> None:
    from aina_pipe.evaluation.ablation import run_ablation

    report = run_ablation(list(ABLATION), jobs=jobs)
    results["ablation"] = {"overrides": list(ABLATION), "task": report["task"], "rows": report["rows"]}
    print("Table I: " + ", ".join(f"{r['variant']} {r.get('successes')}/{r.get('n')}" for r in report["rows"]),
          flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tier", choices=TIERS, default="default")
    ap.add_argument("--out", default=None, help="default: benchmarks/results.json (results-full.json for --tier full)")
    ap.add_argument("--recordings", default="51,150", help="no-op DAG sizes (default tier; the full tier adds 500)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cache-dir", default=None, help="the default tier's pipeline cache, kept (default: a temporary one)")
    ap.add_argument("--skip-perception", action="store_true", help="full tier: no perception evaluation")
    ap.add_argument("--skip-learning", action="store_true", help="full tier: no alignment / robot / policy / Table I")
    args = ap.parse_args()
    sys.path.insert(0, str(REPO))
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("AINA_PROJECT", str(REPO))
    t0 = time.perf_counter()
    results = {"tier": args.tier,
               "machine": {"python": platform.python_version(), "cpus": os.cpu_count(), "host": platform.node()},
               "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
               "load_average_at_start": list(os.getloadavg()),
               "reference": {"dvc_repro_noop_s": 3.8, "dvc_status_s": 1.8,
                             "note": "DVC on a DAG of the 51-recording shape, measured on this machine kind "
                                     "(the reference DVC figures the project was designed against)"}}
    with tempfile.TemporaryDirectory(prefix="aina-bench-") as tmp:
        tmp = Path(tmp)
        if args.tier == "default":
            engine_sections(results, tmp, [int(x) for x in args.recordings.split(",")], args.repeats)
            pipeline_section(results, Path(args.cache_dir) if args.cache_dir else tmp / "pipeline-cache")
        else:
            results["noop_large"] = bench_noop(500, args.repeats, tmp)
            simulation_sections(results, tmp)
            if not args.skip_perception:
                perception_section(results, tmp)
            if not args.skip_learning:
                learning_sections(results)
                ablation_section(results)
    results["wall_s"] = round(time.perf_counter() - t0, 1)
    results["load_average_at_end"] = list(os.getloadavg())
    out = Path(args.out) if args.out else OUT[args.tier]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1))
    print(f"wrote {out} ({results['wall_s'] / 60:.1f} min)")


if __name__ == "__main__":
    main()
