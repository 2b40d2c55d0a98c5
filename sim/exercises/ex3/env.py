"""testbed/PRSegment-v0: joint torques for the PR held on segment AB, exercise 3's task."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from sim.environment import TestbedEnv
from sim.exercises.ex3.exercise import LambdaWeights, NormalForce, lambda_weights
from sim.scenario import Scenario


class PRSegmentEnv(TestbedEnv):
    """Drive P from A to B along the segment, without pushing on it.

    Action: joint force/torque tau (2,) [N, N m] within +/- params.tau_max or
    ``torque_limit`` (by default as Box(-1, 1, float32), see TestbedEnv).
    Observation (6,): q (2,) [m, rad], qdot (2,) [m/s, rad/s], s the distance of P
    from A along AB [m], lambda the force the line exerted on P along its normal in the
    last step [N]. Units of observation_scale="unit": the reach (L + the larger |y| of
    A, B) [m], pi, 1 m/s, 1 rad/s, |AB|, ``force_unit``.
    Reward per control period: the progress of s towards B minus
    ``force_penalty * |lambda| * dt``.
    Terminated: P at B at rest (|s - |AB|| < goal_tol and |qdot| < goal_tol), or an
    observation out of its bounds (info["failure"]). Truncated at the scenario's duration.

    lambda is read from qfrc_constraint after the step (lambda_weights) where the
    equality is the only constraint on the dofs q1 and s, as in the exam's model; else
    from the equality's rows of efc_force after each mj_step2 (sim.exercises.ex3.exercise's
    NormalForce), which mj_step1 rebuilds.

    Args:
        scenario: default scenarios/ex3.yaml (any pr_segment scenario).
        torque_limit: action bound [N, N m] when the model sets none.
        force_penalty: weight of |lambda| in the reward [1/(N s)].
        goal_tol: distance [m] and speed [m/s, rad/s] at which P counts as at rest at B.
        qdot_max, force_max: observation bounds; beyond them the episode ends.
        force_unit: typical |lambda| [N], the unit of observation_scale="unit".
        **kwargs: TestbedEnv's (action_space, observation_scale, render_mode, overrides).
    """

    default_scenario = "ex3.yaml"

    def __init__(self, scenario: str | Path | Scenario | None = None, *, torque_limit: float = 2000.0,
                 force_penalty: float = 1e-3, goal_tol: float = 1e-3, qdot_max: float = 50.0,
                 force_max: float = 1e5, force_unit: float = 1000.0, **kwargs: Any):
        super().__init__(scenario, **kwargs)
        if not (hasattr(self.robot.params, "A") and hasattr(self.robot.params, "B")):
            raise ValueError("PRSegment needs a scenario whose robot has a segment AB (params A, B)")
        m = self.model
        p = self.robot.params
        self.length = float(np.hypot(p.B[0] - p.A[0], p.B[1] - p.A[1]))  # |AB| [m]
        self._u = ((p.B[0] - p.A[0]) / self.length, (p.B[1] - p.A[1]) / self.length)
        self._normal = NormalForce(m, self.experiment.model)
        self._lam_buf = np.zeros(1)  # (1,) lambda of the last physics step [N] (efc path)
        self._lam_mv = self._lam_buf.data  # read as a float without numpy's scalar
        self._lam = 0.0  # lambda of the last physics step [N]
        nx, ny = self.experiment.model.normal
        self._n = (float(nx), float(ny))  # unit normal of AB (x, y)
        self._rows_first = False  # set at reset: the equality's rows are efc rows 0-2
        self._site = m.site("ee").id
        q_adr = [int(m.joint(j).qposadr[0]) for j in self.robot.joints]
        v_adr = [int(m.joint(j).dofadr[0]) for j in self.robot.joints]
        if q_adr != [0, 1] or v_adr != [0, 1]:
            raise ValueError("PRSegment expects the robot's joints q1, q2 first in qpos and qvel")
        # lambda from qfrc_constraint, or None and why not (then from efc rows).
        self.lambda_weights: LambdaWeights | None = None
        self.lambda_weights_refused = ""
        try:
            self.lambda_weights = lambda_weights(m, self._site, self._n, 0)
        except ValueError as exc:
            self.lambda_weights_refused = str(exc)
        self._qfrc = self.data.qfrc_constraint.data  # live (nv,) view
        self._w: LambdaWeights | None = None  # set at reset: lambda_weights if the equality is on
        self._robot_q = self._robot_v = slice(0, 2)
        self.force_penalty = float(force_penalty)
        self.goal_tol = float(goal_tol)
        limit = np.array(p.tau_max or (torque_limit, torque_limit), dtype=np.float64)
        arm = p.L + max(abs(p.A[1]), abs(p.B[1]))  # [m] largest |q1| on the segment
        reach = arm + 10.0
        self._set_spaces(
            command_low=-limit, command_high=limit,
            obs_low=[-reach, -np.pi, -qdot_max, -qdot_max, -reach, -force_max],
            obs_high=[reach, np.pi, qdot_max, qdot_max, reach, force_max],
            obs_unit=[arm, np.pi, 1.0, 1.0, self.length, force_unit],
            obs_names=["q1", "q2", "qdot1", "qdot2", "s", "lambda"])
        self._ee = self.data.site_xpos[self._site].data  # live (3,) view of P
        self._a = (float(p.A[0]), float(p.A[1]))
        self._s_prev = self._s_now = 0.0  # s before and after the last step [m]
        self._v: list[float] = [0.0, 0.0]

    def _after_step2(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        if self._rows_first:
            # The model's one equality is active: its 3 rows lead efc (equalities come
            # first), the world-frame force on P; lambda is its normal component.
            f = data.efc_force
            self._lam_mv[0] = self._n[0] * f.item(0) + self._n[1] * f.item(2)
        else:
            self._normal(model, data, self._lam_buf)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start at A at rest (the inverse kinematics of exercise 3)."""
        self._lam = 0.0
        out = super().reset(seed=seed, options=options)
        m, d = self.model, self.data
        self._rows_first = bool(m.neq == 1 and d.eq_active[0] and d.nefc >= 3
                                and d.efc_type[0] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        self._w = self.lambda_weights if self._rows_first else None
        return out

    def _advance(self) -> None:
        self._s_prev = self._s_now
        w = self._w
        if w is not None:
            # qfrc_constraint = J^T efc_force of the last mj_step2; mj_step1 keeps it.
            self.sim.step(self.command)
            f = self._qfrc
            self._lam = w.w_q1 * f[w.q1] + w.w_s * f[w.s]
        else:
            self.sim.step(self.command, self._after_step2)
            self._lam = self._lam_mv[0]

    def _observe(self, t: float) -> list[float]:
        x, _, z = self._ee.tolist()
        a, u = self._a, self._u
        self._s_now = s = (x - a[0]) * u[0] + (z - a[1]) * u[1]  # (P - A) . u [m]
        q = self._qpos.tolist()
        self._v = v = self._qvel.tolist()
        return [q[0], q[1], v[0], v[1], s, self._lam]

    def _outcome(self, t: float) -> tuple[float, bool, dict[str, Any]]:
        s = self._s_now
        reward = (s - self._s_prev) - self.force_penalty * abs(self._lam) * self.dt
        if abs(s - self.length) >= self.goal_tol:
            return reward, False, {"time": t}
        v = self._v
        return reward, max(abs(v[0]), abs(v[1])) < self.goal_tol, {"time": t}
