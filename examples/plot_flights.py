"""Example flights drawn over the airspace: the UAV's path, the targets' tracks near it, and where it swerved.

A swerve is a step flown more than ``--off-goal-deg`` (20 deg) off the goal line while a target is in perception
range: the UAV gave up heading for the goal to avoid someone. One panel per seed.

    python examples/plot_flights.py POLICY --seeds 0 1 2 3 --out docs/img/flights.png
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sb3_uam.envs.uam_env import UAMEnv  # noqa: E402
from sb3_uam.evaluation import make_policy  # noqa: E402


def record_flight(policy, env: UAMEnv, seed: int, off_goal_deg: float = 20.0) -> dict:
    """Fly one seeded flight, keeping every position and the swerve steps."""
    obs, _ = env.reset(seed=seed)
    targets, swerves, done, info = [env.swarm.position.copy()], [], False, {}
    while not done:
        action = int(np.asarray(policy.predict(obs, deterministic=True)[0]).reshape(-1)[0])
        obs, _, terminated, truncated, info = env.step(action)
        off_goal = abs(float(obs["goal"][0])) * 180.0 > off_goal_deg
        if off_goal and env._last["nearest_m"] < env.config.perception_radius:
            swerves.append(env.uav.position.copy())
        targets.append(env.swarm.position.copy())
        done = terminated or truncated
    return {
        "path": np.asarray(env.trajectory),
        "targets": np.asarray(targets),
        "swerves": np.asarray(swerves).reshape(-1, 2),
        "goal": env.goal.copy(),
        "outcome": info["outcome"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policy")
    parser.add_argument("--seeds", nargs="*", type=int, default=[0, 1, 2, 3])
    parser.add_argument("--out", default="docs/img/flights.png")
    parser.add_argument("--off-goal-deg", type=float, default=20.0)
    args = parser.parse_args()
    env = UAMEnv()
    policy = make_policy(args.policy, env)
    figure, axes = plt.subplots(1, len(args.seeds), figsize=(4 * len(args.seeds), 4.2), layout="constrained")
    for ax, seed in zip(np.atleast_1d(axes), args.seeds, strict=True):
        flight = record_flight(policy, env, seed, args.off_goal_deg)
        path, targets = flight["path"], flight["targets"]
        near = np.linalg.norm(targets - path[:, None, :], axis=-1) < env.config.tracking_radius
        for j in range(targets.shape[1]):
            if near[:, j].any():  # draw the tracks of targets that came near the UAV
                ax.plot(targets[near[:, j], j, 0], targets[near[:, j], j, 1], ".", ms=1.5, color="tab:orange", alpha=0.5)
        ax.plot(path[:, 0], path[:, 1], color="tab:blue", lw=1.5, label="UAV path")
        ax.scatter(*flight["swerves"].T, s=8, color="tab:red", zorder=3, label="swerve (off the goal line, target in range)")
        ax.scatter(*path[0], marker="o", color="black", label="start")
        ax.scatter(*flight["goal"], marker="*", s=150, color="tab:green", label="goal")
        ax.set_xlim(0, env.config.airspace_size_m)
        ax.set_ylim(0, env.config.airspace_size_m)
        ax.set_aspect("equal")
        ax.set_title(f"seed {seed}: {flight['outcome']}", fontsize=10)
    handles, labels = np.atleast_1d(axes)[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="outside lower center", ncols=4, fontsize=8)
    figure.suptitle(f"{args.policy}: example flights (orange: target tracks within 150 m of the UAV)", fontsize=10)
    figure.savefig(args.out, dpi=100)
    print(args.out)


if __name__ == "__main__":
    main()
