"""Train PPO on testbed/StopToRest-v0 and set it beside the exam's law on the same starts.

    pip install -e ".[rl]"      # stable-baselines3 (and torch); `make test-rl` does it
    .venv/bin/python examples/train_sb3.py --steps 200000

The environment: the packaged ex2_planar3r.yaml at a 1 ms timestep with a 2 ms control
period (1250 steps per 2.5 s episode), torques within +/- (80, 40, 10) N m as normalized actions,
observation_scale="unit", and a random start per episode (|q0_i| <= 2 rad, |qdot0_i| <=
2 rad/s). After training, the PPO policy (deterministic) and the exam's law (15), read
from the same environment, run from the same 50 seeded starts; the script prints their
success rates (|qdot| < ``REST_TOL`` at the end), final rest error and torque peaks, and
writes a figure of both (logs/train_sb3.png by default).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import sim  # noqa: F401 (registers the testbed/... environments)

ENV_ID = "testbed/StopToRest-v0"
# Motor limits about 1.5 x the law's peaks over such starts (56, 22, 4.9 N m): the light
# third link would reach the 50 rad/s speed bound in a few ms at 100 N m.
ENV_KWARGS: dict[str, Any] = {"timestep": 1e-3, "control_period": 2e-3,
                              "params": {"tau_max": [80.0, 40.0, 10.0]},
                              "observation_scale": "unit"}
Q_MAX = 2.0  # [rad] |q0_i| bound: the law's q_f = q0 + T qdot0 / 3 then stays inside +/- pi
QDOT_MAX = 2.0  # [rad/s] |qdot0_i| bound, the sweep's
REST_TOL = 0.05  # [rad/s] max |qdot_i| at the end of the episode that counts as at rest
N_EVAL = 50


class RandomStarts(gym.Wrapper):
    """Every reset draws q0 in +/- Q_MAX and qdot0 in +/- QDOT_MAX with the env's np_random."""

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset at a random initial state."""
        if seed is not None:
            self.env.reset(seed=seed)  # seeds np_random
        rng, n = self.env.unwrapped.np_random, self.env.unwrapped.model.nv
        start = {"q": rng.uniform(-Q_MAX, Q_MAX, n), "qdot": rng.uniform(-QDOT_MAX, QDOT_MAX, n)}
        return self.env.reset(options={**start, **(options or {})})


def make_env() -> gym.Env:
    """The training environment: StopToRest with random starts."""
    return RandomStarts(gym.make(ENV_ID, **ENV_KWARGS))


def train(total_timesteps: int, *, seed: int = 0, verbose: int = 0) -> Any:
    """A PPO policy trained for ``total_timesteps`` environment steps."""
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", make_env(), seed=seed, verbose=verbose, n_steps=1024,
                batch_size=256, gamma=0.99, learning_rate=3e-4)
    model.learn(total_timesteps=total_timesteps)
    return model


def rollout(env: gym.Env, seed: int, policy: Any) -> dict[str, np.ndarray]:
    """One episode from the start of ``seed``; policy(obs, raw_env) -> action."""
    obs, _ = env.reset(seed=seed)
    raw = env.unwrapped
    t, qdot, tau = [raw.data.time], [raw.data.qvel.copy()], []
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs, raw))
        tau.append(raw.data.ctrl.copy())
        t.append(raw.data.time)
        qdot.append(raw.data.qvel.copy())
        done = terminated or truncated
    return {"t": np.array(t), "qdot": np.array(qdot), "tau": np.array(tau),
            "failure": info.get("failure", "")}


def exam_law_policy() -> Any:
    """The exam's law (15) as a normalized action: the torque it writes, mapped to [-1, 1]."""

    def policy(obs: np.ndarray, raw: Any) -> np.ndarray:
        law = raw.experiment.controller
        if raw.data.time == 0.0:
            law.reset(raw.model, raw.data)  # qdot0 of this episode's start
        law(raw.model, raw.data)
        mid = (raw.command_low + raw.command_high) / 2
        half = (raw.command_high - raw.command_low) / 2
        return ((raw.data.ctrl - mid) / half).astype(np.float32)

    return policy


def evaluate(policy: Any, seeds: range) -> dict[str, Any]:
    """Success rate, final rest error and torque peak of ``policy`` over the starts."""
    env = make_env()
    runs = [rollout(env, s, policy) for s in seeds]
    # [rad/s]; an episode ended by a speed limit (info["failure"]) is not at rest.
    final = np.array([np.inf if r["failure"] else np.abs(r["qdot"][-1]).max() for r in runs])
    peak = np.array([np.abs(r["tau"]).max() for r in runs])  # [N m]
    return {"runs": runs, "final": final, "peak": peak, "success": float((final < REST_TOL).mean())}


def report(name: str, ev: dict[str, Any]) -> str:
    """One line of the comparison."""
    f, p = ev["final"], ev["peak"]
    return (f"{name:10s} success {100 * ev['success']:5.1f} %  final |qdot| median {np.median(f):.3g} "
            f"max {f.max():.3g} rad/s  torque peak median {np.median(p):.3g} max {p.max():.3g} N m")


def figure(law: dict[str, Any], ppo: dict[str, Any], path: Path) -> None:
    """|qdot|(t) of both on the first starts, and the final errors of all 50."""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for i in range(min(5, len(law["runs"]))):
        for ev, color, name in ((law, "C0", "exam's law"), (ppo, "C1", "PPO")):
            r = ev["runs"][i]
            a.plot(r["t"], np.abs(r["qdot"]).max(axis=1), color=color, lw=1,
                   label=name if i == 0 else None)
    a.set(xlabel="t [s]", ylabel="max |qdot_i| [rad/s]", yscale="log", title="first 5 starts")
    a.legend()
    b.scatter(law["final"], ppo["final"], s=10)
    b.axhline(REST_TOL, color="k", lw=0.5)
    b.set(xlabel="exam's law: final max |qdot_i| [rad/s]", ylabel="PPO [rad/s]", xscale="log",
          yscale="log", title=f"{N_EVAL} seeded starts")
    b.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # the log ticks overlap
    b.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main(argv: list[str] | None = None) -> None:
    """Train, evaluate both on the same starts, print and plot."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200_000, help="training steps")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--figure", type=Path, default=Path("logs/train_sb3.png"))
    parser.add_argument("--verbose", type=int, default=0, help="stable-baselines3's (1: progress)")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    model = train(args.steps, seed=args.seed, verbose=args.verbose)
    minutes = (time.perf_counter() - start) / 60
    print(f"PPO: {args.steps} steps in {minutes:.1f} min")
    seeds = range(1000, 1000 + N_EVAL)
    ppo = evaluate(lambda obs, raw: model.predict(obs, deterministic=True)[0], seeds)
    law = evaluate(exam_law_policy(), seeds)
    print(report("exam law", law))
    print(report("PPO", ppo))
    figure(law, ppo, args.figure)
    print(f"figure: {args.figure}")


if __name__ == "__main__":
    main()
