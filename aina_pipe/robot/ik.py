"""Fingertip inverse kinematics: five fingertip positions (base frame, m) -> q13 (rad).

15 target coordinates against 13 DOF: the solution is a least-squares projection and every
result reports its per-fingertip residual.

:class:`FingertipIK` (and :func:`solve_ik`, which shares one instance) iterates mink's
differential IK on the full 17-joint model: five site position tasks (``FrameTask`` with
orientation cost 0), a small posture task, the PIP coupling as a hard equality constraint
(``EqualityConstraintTask`` on the model's joint equalities), joint limits and the velocity
limits over one control period ``dt`` as hard inequality constraints.  An optional per-fingertip
``weights`` (5,) scales each fingertip task's position cost (the QP weighs fingertip i's squared
error by ``weights[i]**2``), e.g. to let the fingertips in contact win over the others when the
targets are not a constellation the robot hand can make.  The velocity limit bounds
the whole solve, not one iteration: the returned q13 lies within ``v_max * dt`` of
``q_current``, so a position servo can reach it within the period.  Each iteration's step is
scaled to move no joint more than ``max_step_rad`` (a trust region: Gauss-Newton steps on far
or infeasible targets otherwise overshoot and spin the unlimited joints).  QP solver: daqp.

:func:`solve_ik_dls` is a damped-least-squares oracle over the 13 reduced coordinates (the
coupling enters the Jacobian by the chain rule), with joint limits by clipping, the same trust
region, and no velocity limits.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mink
import numpy as np
import qpsolvers

from aina_pipe.robot.kinematics import RobotKinematics
from aina_pipe.robot.model import (FINGERTIP_SITES, N_DOF, Q13_LOWER, Q13_UPPER, Q13_VELOCITY_LIMIT,
                                   RobotConfig, check_q13, clip_q13)


@dataclass
class IKResult:
    """``q`` (13,) rad within the deployable limits; ``fingertips`` (5, 3) m reached by ``q``
    and ``residual_m`` (5,) their distances to the targets, base frame, thumb..pinky;
    ``converged``: every residual below the solver's tolerance."""

    q: np.ndarray
    fingertips: np.ndarray
    residual_m: np.ndarray
    iterations: int
    converged: bool
    solve_time_s: float


def check_targets(F_target) -> np.ndarray:
    """``F_target`` as a float (5, 3) array; ValueError if the shape is wrong or a value not finite."""
    F = np.asarray(F_target, dtype=float)
    if F.shape != (5, 3):
        raise ValueError(f"F_target must have shape (5, 3) (thumb..pinky, base frame, m), got {F.shape}")
    if not np.all(np.isfinite(F)):
        raise ValueError(f"F_target has non-finite values: {F.tolist()}")
    return F


def _assert_in_limits(q: np.ndarray) -> None:
    assert np.all(np.isfinite(q)) and np.all(q >= Q13_LOWER) and np.all(q <= Q13_UPPER), q


class _ControlPeriodLimit(mink.Limit):
    """|q - q_start| <= v_max * dt on the actuated dofs, summed over all iterations of a solve."""

    def __init__(self, nv: int, dof_adr: np.ndarray, v_max: np.ndarray, dt: float):
        P = np.zeros((N_DOF, nv))
        P[np.arange(N_DOF), dof_adr] = 1.0
        self.G = np.vstack([P, -P])
        self.dof_adr = dof_adr
        self.max_step = v_max * dt
        self.q_start = np.zeros(N_DOF)

    def compute_qp_inequalities(self, configuration, dt):
        del dt  # the bound is fixed by the control period, not the iteration step
        dq = configuration.data.qpos[self.dof_adr] - self.q_start  # hinge joints: qpos adr = dof adr
        h = np.concatenate([self.max_step - dq, self.max_step + dq])
        return mink.Constraint(G=self.G, h=np.maximum(h, 0.0))


class FingertipIK:
    """mink fingertip IK with reusable configuration, tasks and limits (not thread-safe).

    ``dt``: control period (s) over which the velocity limits bound the motion (None: no
    velocity limit); ``posture_cost``: weight of the pull towards the posture (per rad, against
    1 per m of fingertip error); ``tol_m``: stop when every fingertip is this close;
    ``max_iterations``: iteration cap; ``max_step_rad``: trust region of one iteration;
    ``min_improvement_m``: stop when two full (not trust-limited) steps improve the best
    fingertip error (root of the summed squared distances) by less (a least-squares minimum);
    ``damping``: Tikhonov term on
    every dof of the QP; while some fingertip is farther than ``far_m`` from its target the
    hand joints' posture cost is ``far_hand_posture_cost``, so the arm carries the hand and the
    fingers do the last centimetres (from far starts, fingers otherwise run into their limits
    compensating the first, poorly linearised steps: 93% -> 97% of far targets reached).
    """

    def __init__(self, config: RobotConfig = RobotConfig(), *, dt: float | None = 0.1,
                 posture_cost: float = 1e-3, far_m: float = 0.02, far_hand_posture_cost: float = 1e-2,
                 damping: float = 1e-6, tol_m: float = 1e-4, max_iterations: int = 20,
                 max_step_rad: float = 0.3, min_improvement_m: float = 1e-5, solver: str = "daqp"):
        if dt is not None and not dt > 0:
            raise ValueError(f"dt must be > 0 s or None, got {dt}")
        self.kin = RobotKinematics(config)
        model = self.kin.model
        self.dt, self.tol_m, self.damping, self.solver = dt, tol_m, damping, solver
        self.max_iterations, self.max_step_rad = max_iterations, max_step_rad
        self.min_improvement_m = min_improvement_m
        self.far_m = far_m
        self.configuration = mink.Configuration(model, self.kin.qpos(np.zeros(N_DOF)))
        self.tip_tasks = [mink.FrameTask(s, "site", position_cost=1.0, orientation_cost=0.0)
                          for s in FINGERTIP_SITES]
        cost = np.zeros(model.nv)
        cost[self.kin.q13_dof_adr] = posture_cost  # PIP joints follow the coupling
        self.posture_cost_near = cost
        self.posture_cost_far = cost.copy()
        self.posture_cost_far[self.kin.q13_dof_adr[7:]] = far_hand_posture_cost
        self.posture = mink.PostureTask(model, cost=cost)
        self.tasks = [*self.tip_tasks, self.posture]
        self.coupling = [mink.EqualityConstraintTask(model, cost=1.0)]
        self.limits = [mink.ConfigurationLimit(model)]
        self._weights = None  # position costs currently set on tip_tasks (None: all 1)
        self.hand_task = None  # optional orientation prior on the hand base (set_hand_orientation)
        self.period_limit = None
        if dt is not None:
            self.period_limit = _ControlPeriodLimit(model.nv, self.kin.q13_dof_adr, Q13_VELOCITY_LIMIT, dt)
            self.limits.append(self.period_limit)

    def set_hand_orientation(self, R_base_hand, cost: float) -> None:
        """Pull the hand base's orientation towards ``R_base_hand`` (3, 3) with ``cost`` (per rad,
        against 1 per m of fingertip error) in every later solve; ``None`` or 0 removes the prior.
        Five fingertip positions leave the hand's pitch loosely determined when they are not a
        constellation the hand can make; this settles it (e.g. fingers down for a press)."""
        if self.hand_task is not None:
            self.tasks.remove(self.hand_task)
            self.hand_task = None
        if R_base_hand is None or not cost > 0:
            return
        R = np.asarray(R_base_hand, dtype=float)
        if R.shape != (3, 3) or not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ValueError(f"R_base_hand must be a rotation matrix, got {R.tolist()}")
        self.hand_task = mink.FrameTask("hand_base", "site", position_cost=0.0, orientation_cost=float(cost))
        self.hand_task.set_target(mink.SE3.from_rotation(mink.SO3.from_matrix(R)))
        self.tasks.append(self.hand_task)

    def _tips(self) -> np.ndarray:
        return self.configuration.data.site_xpos[self.kin.site_ids]

    def _set_weights(self, w: np.ndarray | None) -> None:
        key = None if w is None else tuple(w.tolist())
        if key == self._weights:
            return
        for task, wi in zip(self.tip_tasks, np.ones(5) if w is None else w):
            task.set_position_cost(float(wi))
        self._weights = key

    def solve(self, F_target, q_current, posture_q13=None, weights=None) -> IKResult:
        """q13 whose fingertips best match ``F_target`` (5, 3) m, starting from ``q_current``
        (13,) rad, which is first clipped into the limits (measured joints may sit slightly past
        a soft limit).  ``posture_q13`` (default ``q_current``) resolves the redundancy.

        ``weights`` (5,) >= 0, thumb..pinky, not all 0: fingertip i's position cost is
        ``weights[i]`` (per m, against the posture's cost; default None: all 1, the unweighted
        fit).  The stopping rules and the far-posture switch then use the weighted distances
        ``weights[i] / max(weights) * d_i`` (a zero-weight fingertip is ignored); ``residual_m``
        stays the plain distances and ``converged`` means every weighted distance is below
        ``tol_m``."""
        t0 = time.perf_counter()
        F = check_targets(F_target)
        scale = None
        if weights is not None:
            w = np.asarray(weights, dtype=float)
            if w.shape != (5,) or not np.all(np.isfinite(w)) or np.any(w < 0) or not w.max() > 0:
                raise ValueError(f"weights must be 5 finite values >= 0, not all 0, got {w.tolist()}")
            scale = w / w.max()
            weights = w
        self._set_weights(weights)
        q0 = clip_q13(check_q13(q_current, "q_current"))
        posture = q0 if posture_q13 is None else clip_q13(check_q13(posture_q13, "posture_q13"))
        for task, p in zip(self.tip_tasks, F):
            task.set_target(mink.SE3.from_translation(p))
        self.posture.set_target(self.kin.qpos(posture))
        if self.period_limit is not None:
            self.period_limit.q_start = q0
        cfg = self.configuration
        cfg.update(self.kin.qpos(q0))
        iterations, best, stalled, step = 0, np.inf, 0, 0.0
        while iterations < self.max_iterations:
            dist = np.linalg.norm(self._tips() - F, axis=1)
            if scale is not None:
                dist = dist * scale
            error = float(np.sqrt(dist @ dist))
            if dist.max() <= self.tol_m:
                break
            if error < best - self.min_improvement_m:
                best, stalled = error, 0
            elif step < self.max_step_rad:  # far-off paths (trust-limited steps) may climb a while
                stalled += 1
                if stalled == 2:  # single steps may raise the error (posture, limits)
                    break
            self.posture.set_cost(self.posture_cost_far if dist.max() > self.far_m else self.posture_cost_near)
            # dt = 1: the QP's unknown is the displacement (the limits here do not scale with dt)
            problem = mink.build_ik(cfg, self.tasks, 1.0, self.damping, self.limits, self.coupling)
            result = qpsolvers.solve_problem(problem, solver=self.solver)
            iterations += 1
            if not result.found:
                break
            # scaling keeps the step feasible: the limits' set is convex and contains dq = 0
            step = np.max(np.abs(result.x))
            cfg.integrate_inplace(result.x * min(1.0, self.max_step_rad / max(step, 1e-12)), 1.0)
        q = clip_q13(self.kin.q13(cfg.data.qpos))
        if self.period_limit is not None:
            q = np.clip(q, q0 - self.period_limit.max_step, q0 + self.period_limit.max_step)
        _assert_in_limits(q)
        tips = self.kin.fingertips(q)
        res = np.linalg.norm(tips - F, axis=1)
        done = (res if scale is None else res * scale).max() <= self.tol_m
        return IKResult(q, tips, res, iterations, bool(done), time.perf_counter() - t0)


_DEFAULT: FingertipIK | None = None


def solve_ik(F_target, q_current, weights=None) -> IKResult:
    """:meth:`FingertipIK.solve` on one shared default solver (dt = 0.1 s, default
    RobotConfig; not thread-safe: give each thread its own :class:`FingertipIK`); ``weights``
    (5,) per-fingertip position costs (None: all 1)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = FingertipIK()
    return _DEFAULT.solve(F_target, q_current, weights=weights)


def solve_ik_dls(F_target, q_current, *, kinematics: RobotKinematics | None = None,
                 damping: float = 5e-3, tol_m: float = 1e-5, max_iterations: int = 200,
                 max_step_rad: float = 0.3) -> IKResult:
    """Damped least squares over q13: dq = (J^T J + damping^2 I)^-1 J^T e (damping in m/rad),
    joints at a limit held, scaled down to at most ``max_step_rad`` per joint and clipped into
    the limits each step (oracle: no velocity limits, no posture)."""
    t0 = time.perf_counter()
    F = check_targets(F_target)
    kin = RobotKinematics() if kinematics is None else kinematics
    q = clip_q13(check_q13(q_current, "q_current"))
    A_damp = damping ** 2 * np.eye(N_DOF)
    iterations = 0
    while iterations < max_iterations:
        tips, J = kin.fingertip_jacobian(q)
        e = (F - tips).ravel()
        if np.max(np.linalg.norm(e.reshape(5, 3), axis=1)) <= tol_m:
            break
        dq = np.linalg.solve(J.T @ J + A_damp, J.T @ e)
        # joints at a limit that the step pushes further out are dropped, and the rest re-solved
        held = ((q <= Q13_LOWER) & (dq < 0)) | ((q >= Q13_UPPER) & (dq > 0))
        if held.any():
            Jf = J * ~held
            dq = np.linalg.solve(Jf.T @ Jf + A_damp, Jf.T @ e)
        dq *= min(1.0, max_step_rad / max(np.max(np.abs(dq)), 1e-12))
        q_new = clip_q13(q + dq)
        iterations += 1
        if np.max(np.abs(q_new - q)) < 1e-9:
            break
        q = q_new
    _assert_in_limits(q)
    tips = kin.fingertips(q)
    res = np.linalg.norm(tips - F, axis=1)
    return IKResult(q, tips, res, iterations, bool(res.max() <= tol_m), time.perf_counter() - t0)
