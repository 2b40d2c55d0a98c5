"""Fidelity of MuJoCo's soft line constraint against the exam's hard one, (23) and (24).

Seeded random torques that push P off the line: the law (25) along the exam's plan plus
a random push normal to the line (10-40 N, with a random sinusoid) and random joint
torques, ramped in over 0.1 s. The connect equality's force normal to the line (the
production probe of exercise 3) must match the lambda of (24) at the simulated state
and torque within 2 %, and D qacc the vdot of (23).

A soft constraint cannot meet a step in the force demand at once: that transient is
measured separately (switched on at t = 0, it must settle within 20 ms).
"""

from __future__ import annotations

import numpy as np
import pytest

from sim.analytic.pr_segment import PathCubic, PRSegment
from sim.exercises.ex3.exercise import LineViolation, NormalForce
from sim.loop import Simulation
from sim.model import build

RTOL = 0.02  # issue 5
FLOOR = 1.0  # [N] below this |lambda|, the 2 % are of 1 N
DURATION = 0.4  # [s]


class RandomPush:
    """tau = (25) on the plan + ramp(t) (J^T n f(t) + tau_r): P is pushed off the line."""

    def __init__(self, robot, seed, *, ramp):
        rng = np.random.default_rng(seed)
        self.robot = robot
        self.plan = PathCubic(robot, 2.0)
        self.f0 = rng.uniform(10, 40) * rng.choice([-1, 1])  # [N] normal push
        self.f1 = rng.uniform(0, 0.5) * self.f0  # [N] its oscillation
        self.w, self.phase = rng.uniform(2, 12), rng.uniform(0, 2 * np.pi)
        self.tau_r = rng.uniform(-5, 5, 2)  # [N, N m] along and across the line
        self.ramp = ramp  # [s]

    def reset(self, m, d):
        pass

    def __call__(self, m, d):
        t, q, qdot = d.time, d.qpos[:2].copy(), d.qvel[:2].copy()
        r = min(t / self.ramp, 1.0) if self.ramp > 0 else 1.0
        r = r * r * (3 - 2 * r)
        push = self.robot.jacobian(q).T @ self.robot.normal \
            * (self.f0 + self.f1 * np.sin(self.w * t + self.phase))
        d.ctrl[:] = self.robot.tau(q, qdot, self.plan.vdot_d(t)) + r * (push + self.tau_r)
        return d.ctrl


def simulate(seed, *, timestep=2e-4, ramp=0.1, params=None):
    robot = build("pr_segment", params, timestep=timestep)
    m = robot.model
    an = PRSegment.from_params(robot.params)
    sim = Simulation(m)
    q0 = an.ik(np.array(an.A))
    sim.reset([q0[0], q0[1], 0.0])
    traj = sim.run(RandomPush(an, seed, ramp=ramp), int(round(DURATION / timestep)),
                   probes=[NormalForce(m, an), LineViolation(m, an)])
    n = traj.n_steps
    q, qdot, tau = traj.q[:n, :2], traj.qdot[:n, :2], traj.ctrl
    lam = np.array([an.normal_force(an.multiplier(q[k], qdot[k], tau[k])) for k in range(n)])
    vdot = np.array([an.reduced_vdot(q[k], qdot[k], tau[k]) for k in range(n)])
    return {
        "force": traj.signals["normal_force"][:, 0],
        "lambda": lam,
        "vdot_sim": an.dy * traj.qacc[:, 1],
        "vdot_23": vdot,
        "violation": np.abs(traj.signals["line_violation"]).max(),
        "t": traj.t[:n],
    }


def relative_force_error(r):
    return np.abs(r["force"] - r["lambda"]) / np.maximum(np.abs(r["lambda"]), FLOOR)


@pytest.mark.parametrize("seed", range(6))
def test_normal_force_matches_multiplier_24_within_2_percent(seed):
    r = simulate(seed)
    assert np.abs(r["lambda"]).max() > 8.0  # it does push P off the line
    err = relative_force_error(r)
    assert err.max() <= RTOL, f"max relative error {err.max():.4f} at t = {r['t'][err.argmax()]}"
    assert r["violation"] < 1e-4  # [m] P stays on the line meanwhile


@pytest.mark.parametrize("seed", range(6))
def test_vdot_matches_reduced_dynamics_23(seed):
    r = simulate(seed)
    scale = np.abs(r["vdot_23"]).max()
    err = np.abs(r["vdot_sim"] - r["vdot_23"])
    assert err.max() <= RTOL * scale, f"max error {err.max():.3g} of {scale:.3g}"


def test_fidelity_holds_for_other_data():
    params = {"L": 1.3, "d2": 0.5, "m1": 10.0, "m2": 5.0, "I2": 0.6,
              "A": [0.9, 1.6], "B": [0.2, 0.7]}
    r = simulate(11, params=params)
    assert relative_force_error(r).max() <= RTOL
    assert np.abs(r["vdot_sim"] - r["vdot_23"]).max() <= RTOL * np.abs(r["vdot_23"]).max()


def test_fidelity_at_a_coarser_timestep():
    """0.5 ms, the largest timestep that keeps the model's 1 ms time constant (2 steps)."""
    r = simulate(1, timestep=5e-4)
    assert relative_force_error(r).max() <= RTOL


def test_step_in_force_demand_settles_within_20_ms():
    """Torques switched on at t = 0: the first steps fall short, 20 ms later it holds."""
    r = simulate(0, ramp=0.0)
    err = relative_force_error(r)
    settled = r["t"] >= 0.02
    assert err[0] > RTOL  # the transient is real (this is why the ramp above)
    assert err[settled].max() <= RTOL
