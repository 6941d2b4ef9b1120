"""Forward kinematics: classic DH of the Gen3 arm (a test oracle) and MuJoCo FK of the fingertips.

Frames: everything is in the robot base frame (``base_link``), metres and radians.  A ``q13``
is the actuated joint vector in ``model.ACTUATED_JOINTS`` order; the model's full joint vector
(17 hinges) adds the four PIP joints, which follow their MCP joints through the coupling.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from aina_pipe.robot.model import (ACTUATED_JOINTS, FINGERTIP_SITES, MCP_JOINTS, N_DOF, PIP_FROM_MCP,
                                   PIP_JOINTS, RobotConfig, check_q13, pip_from_mcp, robot_mjcf)

# classic DH of the Gen3 (user guide): frame 0 from the base, then one row per joint
DH_ALPHA = (math.pi,) + (math.pi / 2,) * 6 + (math.pi,)
DH_D = (0.0, -0.2848, -0.0118, -0.4208, -0.0128, -0.3143, 0.0, -0.1674)
DH_THETA_OFFSET = (0.0, 0.0) + (math.pi,) * 6


def dh_T_base_flange(q7) -> np.ndarray:
    """Flange pose T_base_flange (4x4) of the 7 arm angles (rad) by classic DH
    (T_i = Rz(theta_i) Tz(d_i) Rx(alpha_i), a = 0)."""
    q = np.asarray(q7, dtype=float)
    if q.shape != (7,):
        raise ValueError(f"q7 must have shape (7,), got {q.shape}")
    T = np.eye(4)
    for i, (alpha, d, off) in enumerate(zip(DH_ALPHA, DH_D, DH_THETA_OFFSET)):
        theta = off + (q[i - 1] if i > 0 else 0.0)
        ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
        T = T @ np.array([[ct, -st * ca, st * sa, 0.0],
                          [st, ct * ca, -ct * sa, 0.0],
                          [0.0, sa, ca, d],
                          [0.0, 0.0, 0.0, 1.0]])
    return T


class RobotKinematics:
    """MuJoCo forward kinematics of one robot model (base at the origin, no floor).

    Holds its own ``MjData``: use one instance per thread.
    """

    def __init__(self, config: RobotConfig = RobotConfig()):
        self.config = config
        self.model = mujoco.MjModel.from_xml_string(robot_mjcf(config=config, floor=False))
        self.data = mujoco.MjData(self.model)
        m = self.model
        jid = [m.joint(n).id for n in ACTUATED_JOINTS]
        pid = [m.joint(n).id for n in PIP_JOINTS]
        self.q13_qpos_adr = m.jnt_qposadr[jid].copy()
        self.q13_dof_adr = m.jnt_dofadr[jid].copy()
        self.pip_qpos_adr = m.jnt_qposadr[pid].copy()
        self.pip_dof_adr = m.jnt_dofadr[pid].copy()
        self.mcp_in_q13 = np.array([ACTUATED_JOINTS.index(n) for n in MCP_JOINTS])
        self.site_ids = np.array([m.site(n).id for n in FINGERTIP_SITES])
        self.flange_site = m.site("flange").id
        self.hand_site = m.site("hand_base").id
        # d qvel / d q13-dot (nv, 13): identity on actuated dofs, the coupling slope on PIP dofs
        E = np.zeros((m.nv, N_DOF))
        E[self.q13_dof_adr, np.arange(N_DOF)] = 1.0
        E[self.pip_dof_adr, self.mcp_in_q13] = PIP_FROM_MCP[0]
        self.velocity_map = E
        self._jacp = np.zeros((3, m.nv))

    def qpos(self, q13) -> np.ndarray:
        """Full joint vector (nq,) of a q13, PIP joints on the coupling."""
        q = np.asarray(q13, dtype=float)
        qpos = np.zeros(self.model.nq)
        qpos[self.q13_qpos_adr] = q
        qpos[self.pip_qpos_adr] = pip_from_mcp(q[self.mcp_in_q13])
        return qpos

    def q13(self, qpos) -> np.ndarray:
        """The actuated joints (13,) of a full joint vector."""
        return np.asarray(qpos, dtype=float)[self.q13_qpos_adr].copy()

    def _set(self, q13, *, jacobians: bool = False) -> None:
        self.data.qpos[:] = self.qpos(check_q13(q13))
        mujoco.mj_kinematics(self.model, self.data)
        if jacobians:
            mujoco.mj_comPos(self.model, self.data)

    def fingertips(self, q13) -> np.ndarray:
        """Fingertip positions (5, 3) in the base frame, thumb..pinky (m)."""
        self._set(q13)
        return self.data.site_xpos[self.site_ids].copy()

    def _site_pose(self, site: int) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.data.site_xmat[site].reshape(3, 3)
        T[:3, 3] = self.data.site_xpos[site]
        return T

    def T_base_flange(self, q13) -> np.ndarray:
        """Flange pose (4x4, flange -> base)."""
        self._set(q13)
        return self._site_pose(self.flange_site)

    def T_base_hand(self, q13) -> np.ndarray:
        """Hand base pose (4x4, hand_base -> base): fingers along +z, palm facing +y."""
        self._set(q13)
        return self._site_pose(self.hand_site)

    def fingertip_jacobian(self, q13) -> tuple[np.ndarray, np.ndarray]:
        """Fingertips (5, 3) and d fingertips / d q13 (15, 13) in the base frame, the coupling
        applied by the chain rule (d pip / d mcp = PIP_FROM_MCP[0])."""
        self._set(q13, jacobians=True)
        J = np.empty((15, N_DOF))
        for k, s in enumerate(self.site_ids):
            mujoco.mj_jacSite(self.model, self.data, self._jacp, None, int(s))
            J[3 * k:3 * k + 3] = self._jacp @ self.velocity_map
        return self.data.site_xpos[self.site_ids].copy(), J
