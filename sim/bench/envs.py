"""The gymnasium environments: env.step's overhead beside a peer's, and the native vector envs.

gymnasium is imported by each figure, not here: ``testbed bench`` without it skips them
(sim.bench.suite.OPTIONAL_PEERS).
"""

from __future__ import annotations

import statistics
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from sim.bench.timing import Figure, interleaved_rounds, paired_median

PEER = "InvertedPendulum-v5"  # Gymnasium's MuJoCo environment the step overhead is set against


def _exam_actions(env: Any, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The exam's law along the scenario, as actions of ``env``'s space and their ctrl.

    The law (torques, or the velocity command of an environment whose own low-level loop
    realizes it) runs through a physical-action copy of the environment; its commands
    are then mapped into ``env``'s action space, and one run of ``env`` on them records
    the ctrl MuJoCo applied in each step.

    Returns:
        actions (n, na) and ctrl (n, nu).
    """
    import gymnasium

    raw: Any = env.unwrapped
    physical: Any = gymnasium.make(raw.spec.id, action_space="physical").unwrapped
    physical.reset(seed=0)
    m, d = physical.model, physical.data
    exp = physical.experiment
    # A low-level loop under the action (a velocity loop, say): the action is the law's
    # command, not the torques it leads to.
    velocity = getattr(exp, "law", None) is not None and raw.action_target is not raw.command
    law = exp.law if velocity else exp.controller
    law.reset(m, d)
    commands = []
    for _ in range(n_steps):
        if velocity:
            u = np.array(law(m, d), dtype=np.float64)
        else:
            law(m, d)
            u = d.ctrl.copy()
        commands.append(u)
        physical.step(u)
    u = np.array(commands)
    mid = (raw.command_low + raw.command_high) / 2
    half = (raw.command_high - raw.command_low) / 2
    actions = ((u - mid) / half).astype(raw.action_space.dtype) if raw.action_mode == "normalized" else u
    env.reset(seed=0)
    ctrl = np.empty((n_steps, raw.model.nu))
    for k in range(n_steps):
        env.step(actions[k])
        ctrl[k] = raw.data.ctrl
    return actions, ctrl


def _peer_actions(peer: Any, n_steps: int) -> list[np.ndarray]:
    """The actions of a PD balance of the peer's pole, from its reset(seed=0).

    a = 0.5 x + 10 theta + xdot + thetadot (within the peer's +/- 3) keeps the pole up
    over the n steps, so that the peer is timed in an episode, as the testbed's
    environments are under the exam's law (with a zero action the pole falls within a
    second, the episode terminates, and the steps after it press the pole on its joint
    limit). Replayed from the same reset, the actions give the same states.
    """
    obs, _ = peer.reset(seed=0)
    space = peer.unwrapped.action_space
    actions = []
    for _ in range(n_steps):
        x, theta, xdot, thetadot = obs.tolist()
        u = min(max(0.5 * x + 10.0 * theta + xdot + thetadot, -3.0), 3.0)
        a = np.array([u], dtype=space.dtype)
        obs, _, terminated, _, _ = peer.step(a)
        if terminated:
            raise RuntimeError(f"the bench's PD balance let {PEER}'s pole fall")
        actions.append(a)
    return actions


def gym_overheads(*, n_steps: int, rounds: int) -> list[Figure]:
    """env.step minus the environment's own MuJoCo steps [us], peer and testbed side by side.

    For each environment, in the same interleaved rounds: n steps of ``env.step`` (through
    gymnasium.make's wrappers) and the same n steps of bare physics, each a copy of the
    ctrl that env.step applied followed by the environment's mj_step calls (the peer's
    ``mj_step(nstep=frame_skip)``; mj_step2 and mj_step1 for the testbed's loop). The
    testbed's environments run the exam's law as normalized actions; the peer a PD
    balance of its pole (_peer_actions), so that both are timed within an episode. The
    peer's TimeLimit wrapper is removed, so that both have the same wrappers
    (OrderEnforcing, PassiveEnvChecker). What an env.step computes beyond its steps is
    overhead on both sides: the peer's mj_rnePostConstraint, a normal force an
    environment reads, a velocity loop under its action. Targets: the peer's overhead,
    twice it for an environment with a low-level loop under its action.
    """
    import gymnasium
    from gymnasium.wrappers import TimeLimit

    from sim.envs import environments  # gymnasium (importing it registers the environments)

    fns: dict[str, Callable[[], object]] = {}
    counts: dict[str, int] = {}

    peer = gymnasium.make(PEER)
    if isinstance(peer, TimeLimit):
        peer = peer.env
    p_raw: Any = peer.unwrapped
    p_m, p_d = p_raw.model, p_raw.data
    p_actions = _peer_actions(peer, n_steps)
    p_rows = [a.astype(np.float64).data for a in p_actions]
    skip = p_raw.frame_skip

    def peer_bare() -> None:
        peer.reset(seed=0)
        ctrl = p_d.ctrl.data
        for row in p_rows:
            ctrl[:] = row
            mujoco.mj_step(p_m, p_d, nstep=skip)

    def peer_env() -> None:
        peer.reset(seed=0)
        for a in p_actions:
            peer.step(a)

    fns[f"{PEER} bare"], fns[f"{PEER} env"] = peer_bare, peer_env
    counts[PEER] = n_steps

    loops: dict[str, bool] = {}  # env id -> whether a low-level loop runs under its action
    overheads_loop: dict[str, bool] = {}

    def timers(env_id: str) -> tuple[Callable[[], None], Callable[[], None], int]:
        env = gymnasium.make(env_id)
        raw: Any = env.unwrapped
        loops[env_id] = raw.action_target is not raw.command
        n = min(n_steps, raw.scenario.n_steps // raw.sim.steps_per_control)
        actions, ctrl_rows = _exam_actions(env, n)
        m, d = raw.model, raw.data
        step1, step2 = mujoco.mj_step1, mujoco.mj_step2
        spc = raw.sim.steps_per_control
        rows = [r.data for r in ctrl_rows]
        acts = list(actions)

        def bare() -> None:
            env.reset(seed=0)
            ctrl = d.ctrl.data
            for row in rows:
                ctrl[:] = row
                for _ in range(spc):
                    step2(m, d)
                    step1(m, d)

        def stepped() -> None:
            env.reset(seed=0)
            for a in acts:
                env.step(a)

        return bare, stepped, n

    ids = list(environments())
    for env_id in ids:
        bare, stepped, n = timers(env_id)
        name = env_id.split("/")[-1]
        fns[f"{name} bare"], fns[f"{name} env"] = bare, stepped
        counts[name] = n
        overheads_loop[name] = loops[env_id]

    times = interleaved_rounds(fns, rounds)
    t = {k: statistics.median(v) for k, v in times.items()}

    def per_step(name: str) -> tuple[float, float, float]:
        """Overhead (median over rounds of env - bare), env.step and its steps [us]."""
        n = counts[name]
        over = paired_median(times, lambda env, bare: (env - bare) / n * 1e6,
                             f"{name} env", f"{name} bare")
        return over, t[f"{name} env"] / n * 1e6, t[f"{name} bare"] / n * 1e6

    peer_over, peer_env_us, peer_bare_us = per_step(PEER)
    figures = [Figure(f"gym_overhead_us_{PEER}", peer_over, None, "us",
                      detail=f"peer: env.step {peer_env_us:.2f} us, its {skip} mj_steps "
                             f"{peer_bare_us:.2f} us")]
    for env_id in ids:
        name = env_id.split("/")[-1]
        over, env_us, bare_us = per_step(name)
        # An environment with a low-level loop under the action runs it in env.step.
        factor = 2.0 if overheads_loop[name] else 1.0
        figures.append(Figure(f"gym_overhead_us_{name}", over, factor * peer_over, "us",
                              detail=f"env.step {env_us:.2f} us, its mj_steps {bare_us:.2f} us; "
                                     f"target {factor:g} x the peer's {peer_over:.2f} us"))
    return figures


def vector_rate(env_id: str, *, num_envs: int, n_steps: int, rounds: int,
                target: float = 5.0, floor_target: float = 0.9) -> list[Figure]:
    """Steps per second of the native vector env over SyncVectorEnv, and over its floor.

    Both step N episodes of ``env_id`` with the same zero actions (normalized), from
    the same seeded reset, interleaved over rounds, on one thread each (the batch's
    ``nthread=1``; SyncVectorEnv steps its envs one after the other); the figure is the
    median over rounds of the ratio (paired_median). The detail also gives the physics
    floor: the native env's own batch.step calls alone, and SyncVectorEnv's time over
    it, the ceiling of the speedup. The second figure, ``vector_env_over_floor_<id>``, is
    the native env's steps per second over its floor's (median over rounds of the
    ratio): what its action map, observation, reward and checks leave of the physics.
    """
    import gymnasium

    import sim.envs  # noqa: F401 (gymnasium; registers the environments)

    native: Any = gymnasium.make_vec(env_id, num_envs=num_envs,
                                     vectorization_mode="vector_entry_point", nthread=1)
    sync = gymnasium.make_vec(env_id, num_envs=num_envs, vectorization_mode="sync")
    actions = np.zeros(native.action_space.shape, dtype=native.action_space.dtype)
    b, stage, spc = native.batch, native.stage, native.spc

    def run(env: Any) -> Callable[[], None]:
        def go() -> None:
            env.reset(seed=0)
            for _ in range(n_steps):
                env.step(actions)
        return go

    def floor() -> None:
        native.reset(seed=0)
        for _ in range(n_steps):
            b.step(nstep=spc, stage=stage)

    times = interleaved_rounds({"native": run(native), "sync": run(sync), "floor": floor}, rounds)
    rate = {k: num_envs * n_steps / statistics.median(v) for k, v in times.items()}
    speedup = paired_median(times, lambda native_t, sync_t: sync_t / native_t, "native", "sync")
    ceiling = paired_median(times, lambda floor_t, sync_t: sync_t / floor_t, "floor", "sync")
    of_floor = paired_median(times, lambda floor_t, native_t: floor_t / native_t,
                             "floor", "native")
    name = env_id.split("/")[-1]
    return [
        Figure(f"vector_env_speedup_{name}", speedup, target, "x", better="higher",
               floor=ceiling,
               detail=f"N = {num_envs}: native {rate['native']:.0f} steps/s, SyncVectorEnv "
                      f"{rate['sync']:.0f} steps/s; physics floor: batch.step alone "
                      f"{rate['floor']:.0f} steps/s, {ceiling:.2f} x SyncVectorEnv "
                      f"(no native env can beat it)"),
        Figure(f"vector_env_over_floor_{name}", of_floor, floor_target, "x", better="higher",
               floor=1.0,
               detail=f"N = {num_envs}: native {rate['native']:.0f} steps/s over batch.step "
                      f"alone {rate['floor']:.0f} steps/s (its physics floor)"),
    ]
