"""Robot figures: fingertip IK speed and residual, model facts, and the table workspace.

- ``bench_robot()``: mink IK (dt = 0.1 s, velocity limits on) on reachable targets (fingertips
  of a random in-limit configuration within 90% of one control period's motion of the start)
  and on the same targets + N(0, 1 cm) per coordinate: solve time (wall and this thread's CPU;
  median, p95 ms), residual (worst fingertip: median, p95 mm), iterations, and for the noisy
  ones the reached fingertips' error to the noise-free target; the DLS oracle on the reachable.
- ``bench_workspace()``: for table-top heights in the base frame, the fraction of the region
  x 0.35..0.75, y -0.25..0.25, z table+0.02..table+0.25 (m) where IK (no velocity limit) puts
  the fingertips of the pre-grasp hand (``HAND_PREGRASP``) with their centroid on the point,
  within 2 mm and without the robot (fingertips excepted) touching the table, for approach
  orientations palm-down with the fingers pitched 0/30/60 deg below the horizontal and
  palm-sideways (thumb up) at 0/30 deg, fingers along the radial direction from the base;
  ``bench_tracking()``: how many 0.1 s control periods the velocity-limited IK needs to get there.

Standalone: ``.venv/bin/python benchmarks/robot.py [--workspace]`` prints JSON.
Timings are wall clock on a shared machine: the load average is recorded with them.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

REGION_X, REGION_Y, REGION_DZ = (0.35, 0.75), (-0.25, 0.25), (0.02, 0.25)
TABLE_HALF = (0.4, 0.6)  # the scenes' 1.2 x 0.8 m table turned by the scene yaw (-pi/2)
APPROACHES = {"palm_down_0": (0.0, 0.0), "palm_down_30": (30.0, 0.0), "palm_down_60": (60.0, 0.0),
              "side_0": (0.0, 90.0), "side_30": (30.0, 90.0)}  # (pitch, roll) deg


def _stats(x, scale: float = 1.0) -> dict:
    x = np.asarray(x, dtype=float) * scale
    return {"median": float(np.median(x)), "p95": float(np.percentile(x, 95)), "max": float(np.max(x))}


def bench_robot(n: int = 200, seed: int = 0) -> dict:
    import mujoco

    from aina_pipe.robot import model as M
    from aina_pipe.robot.ik import FingertipIK, solve_ik_dls

    ik = FingertipIK()
    rng = np.random.default_rng(seed)
    step = M.Q13_VELOCITY_LIMIT * ik.dt
    runs = {"reachable": [], "noisy_1cm": [], "dls_reachable": []}
    cpu = {k: [] for k in runs}
    clean = []
    ik.solve(ik.kin.fingertips(M.HOME_Q13), M.HOME_Q13)  # warm-up

    def timed(key, fn, *a, **kw):
        t = time.thread_time()
        runs[key].append(fn(*a, **kw))
        cpu[key].append(time.thread_time() - t)

    for _ in range(n):
        q_start = M.clip_q13(M.HOME_Q13 + rng.uniform(-0.4, 0.4, M.N_DOF))
        q_goal = M.clip_q13(q_start + rng.uniform(-0.9, 0.9, M.N_DOF) * step)
        F = ik.kin.fingertips(q_goal)
        noise = rng.normal(0.0, 0.01, (5, 3))
        timed("reachable", ik.solve, F, q_start)
        timed("noisy_1cm", ik.solve, F + noise, q_start)
        clean.append(np.linalg.norm(runs["noisy_1cm"][-1].fingertips - F, axis=1).max())
        timed("dls_reachable", solve_ik_dls, F, q_start, kinematics=ik.kin)
    full = mujoco.MjModel.from_xml_string(M.robot_mjcf())
    out = {"model": {"actuated_dof": M.N_DOF, "actuated_joints": list(M.ACTUATED_JOINTS), "nq": int(full.nq),
                     "nu": int(full.nu), "equalities": int(full.neq),
                     "mass_kg": float(full.body_subtreemass[full.body("base_link").id])},
           "targets": n, "load_average_1min": os.getloadavg()[0]}
    for name, rs in runs.items():
        out[name] = {
            "solve_ms": _stats([r.solve_time_s for r in rs], 1e3),
            "solve_cpu_ms": _stats(cpu[name], 1e3),
            "worst_tip_residual_mm": _stats([r.residual_m.max() for r in rs], 1e3),
            "fraction_within_2mm": float(np.mean([r.residual_m.max() <= 2e-3 for r in rs])),
            "iterations": _stats([r.iterations for r in rs]),
        }
    out["noisy_1cm"]["worst_tip_error_to_noise_free_target_mm"] = _stats(clean, 1e3)
    return out


def _table_world(table_height: float):
    import mujoco

    from aina_pipe.robot.model import FINGERS, robot_fragments
    from aina_pipe.world.layout import SceneLayout

    TABLE_CENTER_XY = SceneLayout().table_center_xy
    hx, hy = TABLE_HALF
    xml = ('<mujoco><compiler angle="radian" autolimits="true"/><worldbody>'
           f'<geom name="table" type="box" size="{hx} {hy} 0.02" '
           f'pos="{TABLE_CENTER_XY[0]} {TABLE_CENTER_XY[1]} {table_height - 0.02}" contype="1" conaffinity="3"/>'
           '</worldbody></mujoco>')
    m = mujoco.MjModel.from_xml_string(robot_fragments().insert_into(xml))
    tips = {m.geom(f"{f}_tip_geom").id for f in (*FINGERS, "thumb")}
    return m, mujoco.MjData(m), m.geom("table").id, tips


def workspace_reachability(table_height: float, q_start, *, ik=None, nx: int = 5, ny: int = 5, nz: int = 4,
                           tol_m: float = 2e-3) -> dict:
    """Reachable fractions of the region (see module docstring) from ``q_start``."""
    import mujoco

    from aina_pipe.robot import model as M
    from aina_pipe.robot.ik import FingertipIK
    from aina_pipe.robot.workspace import approach_rotation, pregrasp_fingertips

    ik = ik or FingertipIK(dt=None, max_iterations=200)
    m, d, table, tips = _table_world(table_height)
    grid = np.array([(x, y, table_height + z) for x in np.linspace(*REGION_X, nx)
                     for y in np.linspace(*REGION_Y, ny) for z in np.linspace(*REGION_DZ, nz)])
    ok = np.zeros((len(grid), len(APPROACHES)), bool)
    collided = np.zeros_like(ok)
    margins = []
    for i, p in enumerate(grid):
        yaw = math.atan2(p[1], p[0])
        for j, (pitch, roll) in enumerate(APPROACHES.values()):
            F = pregrasp_fingertips(p, approach_rotation(math.radians(pitch), yaw, math.radians(roll)))
            r = ik.solve(F, q_start)
            d.qpos[:] = ik.kin.qpos(r.q)
            mujoco.mj_forward(m, d)
            collided[i, j] = any((c.geom1 == table and c.geom2 not in tips) or (c.geom2 == table and c.geom1 not in tips)
                                 for c in d.contact[:d.ncon])
            ok[i, j] = r.residual_m.max() <= tol_m and not collided[i, j]
            if ok[i, j]:  # joints 2, 4, 6 are the limited arm joints (symmetric ranges)
                margins.append(float(np.min(M.Q13_UPPER[[1, 3, 5]] - np.abs(r.q[[1, 3, 5]]))))
    by_z = {f"{dz:.3f}": float(ok[np.isclose(grid[:, 2] - table_height, dz)].any(axis=1).mean())
            for dz in np.linspace(*REGION_DZ, nz)}
    return {"points": len(grid), "any_approach": float(ok.any(axis=1).mean()),
            "by_approach": {k: float(v) for k, v in zip(APPROACHES, ok.mean(axis=0))},
            "table_collision_by_approach": {k: float(v) for k, v in zip(APPROACHES, collided.mean(axis=0))},
            "any_approach_by_height_above_table": by_z,
            "median_joint_246_limit_margin_rad": float(np.median(margins)) if margins else None}


def bench_workspace(heights=tuple(np.round(np.arange(-0.10, 0.751, 0.05), 3))) -> dict:
    """Per table height: reachability from ``HOME_Q13`` and from ``start_configuration``."""
    from aina_pipe.robot import model as M
    from aina_pipe.robot.ik import FingertipIK
    from aina_pipe.robot.workspace import start_configuration
    from aina_pipe.world.layout import SceneLayout

    ik = FingertipIK(dt=None, max_iterations=200)
    out = {}
    for h in heights:
        start = start_configuration(SceneLayout(table_height=float(h)), ik=ik)
        row = out[f"{h:.2f}"] = {
            "from_home": workspace_reachability(float(h), M.HOME_Q13, ik=ik),
            "from_start": workspace_reachability(float(h), start.q, ik=ik),
            "start_q13": [round(float(v), 4) for v in start.q],
            "start_residual_mm": float(start.residual_m.max() * 1e3)}
        print(f"table {h:.2f}: home {row['from_home']['any_approach']:.2f} start {row['from_start']['any_approach']:.2f}",
              file=sys.stderr, flush=True)
    return out


def bench_tracking(table_height: float = 0.0, max_periods: int = 60) -> dict:
    """Control periods (0.1 s, velocity limits on) until the palm-down-30 pre-grasp fingertips
    are within 2 mm, for the region's grid points, from ``HOME_Q13`` and from the start."""
    from aina_pipe.robot import model as M
    from aina_pipe.robot.ik import FingertipIK
    from aina_pipe.robot.workspace import approach_rotation, pregrasp_fingertips, start_configuration
    from aina_pipe.world.layout import SceneLayout

    ik = FingertipIK()
    grid = [(x, y, table_height + z) for x in np.linspace(*REGION_X, 5) for y in np.linspace(*REGION_Y, 5)
            for z in np.linspace(*REGION_DZ, 4)]
    out = {"table_height": table_height}
    start = start_configuration(SceneLayout(table_height=table_height))
    for name, q_start in (("from_home", M.HOME_Q13), ("from_start", start.q)):
        periods = []
        for p in grid:
            F = pregrasp_fingertips(p, approach_rotation(math.radians(30), math.atan2(p[1], p[0])))
            q = q_start
            for k in range(1, max_periods + 1):
                r = ik.solve(F, q)
                q = r.q
                if r.residual_m.max() <= 2e-3:
                    periods.append(k)
                    break
        out[name] = {"reached": len(periods) / len(grid),
                     "periods": _stats(periods) if periods else None}
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workspace", action="store_true", help="also sweep table heights (a few minutes)")
    args = ap.parse_args()
    result = {"robot": bench_robot()}
    if args.workspace:
        result["workspace"] = bench_workspace()
        result["tracking"] = [bench_tracking(0.0), bench_tracking(0.75)]
    print(json.dumps(result, indent=1))
