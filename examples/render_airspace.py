"""Draw one frame of ``UAM-v0`` (the README's picture): the cv-planner mid-flight at the default density.

    python examples/render_airspace.py --out docs/img/airspace.png
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from sb3_uam.controllers import make_controller  # noqa: E402
from sb3_uam.envs.uam_env import UAMEnv  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/img/airspace.png")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--policy", default="cv-planner")
    args = parser.parse_args()
    env = UAMEnv(render_mode="rgb_array")
    policy = make_controller(args.policy, env)
    obs, _ = env.reset(seed=args.seed)
    for _ in range(args.steps):
        obs, _, terminated, truncated, _ = env.step(int(policy.predict(obs)[0]))
        if terminated or truncated:
            break
    plt.imsave(args.out, env.render())
    print(args.out)


if __name__ == "__main__":
    main()
