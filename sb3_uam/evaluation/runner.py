"""Seeded flight tests: one episode per seed from ``reset(seed=s)``, deterministic actions.

"N flight tests" use seeds ``s0 .. s0 + N - 1``; results are reproducible to the bit on one machine, and
the same with any number of worker processes (each flight depends only on its seed).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import sys
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from sb3_uam.envs.uam_env import UAMEnv
from sb3_uam.evaluation.policies import check_policy_matches_env, make_policy

EVALUATION_SEED = 0  # reported evaluations start here
VALIDATION_SEED = 500_000  # agent selection and tuning use seeds from here


@dataclass
class FlightRecord:
    """What one flight test ended with."""

    seed: int
    outcome: str
    steps: int
    time_s: float
    path_length_m: float
    straight_line_m: float
    min_separation_m: float
    near_misses: int
    episode_return: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def fly(policy: Any, env: UAMEnv, seed: int) -> FlightRecord:
    """One flight test of ``policy`` in ``env`` from ``reset(seed=seed)``."""
    obs, _ = env.reset(seed=seed)
    total, done, info = 0.0, False, {}
    while not done:
        action, _ = policy.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(int(np.asarray(action).reshape(-1)[0]))
        total += reward
        done = terminated or truncated
    return FlightRecord(
        seed=seed,
        outcome=info["outcome"],
        steps=env.steps,
        time_s=info["time_s"],
        path_length_m=info["path_length_m"],
        straight_line_m=info["straight_line_m"],
        min_separation_m=info["min_separation"],
        near_misses=info["near_misses"],
        episode_return=total,
    )


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run torch on ``n`` intra-op threads inside the block (restored after).

    Flight tests run the networks on batches of one observation, where extra threads only spin: on a busy
    2-core machine two threads made a GLPPM planner step 70x slower than one.
    """
    torch = sys.modules.get("torch")
    if torch is None:
        yield
        return
    previous = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def _fly_chunk(policy_spec: str, seeds: list[int], env_kwargs: dict[str, Any], algo: str) -> list[FlightRecord]:
    import torch

    torch.set_num_threads(1)  # one core per worker
    env = UAMEnv(**env_kwargs)
    policy = make_policy(policy_spec, env, algo=algo)
    return [fly(policy, env, s) for s in seeds]


def run_flights(
    policy: str | Any,
    n: int,
    seed: int = EVALUATION_SEED,
    env_kwargs: dict[str, Any] | None = None,
    workers: int = 1,
    algo: str = "d3qn",
    progress: bool = True,
) -> list[FlightRecord]:
    """Fly ``n`` flight tests on seeds ``seed .. seed + n - 1``.

    :param policy: a policy name (``straight``, ``cv-planner``, ``oracle``, ``planner:NAME``, ``pretrained:NAME``, a
        model path) or an object with ``predict()`` (then ``workers`` must be 1)
    :param workers: processes to fly on; the records are the same for any number
    """
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    env_kwargs = dict(env_kwargs or {})
    seeds = list(range(seed, seed + n))
    bar = tqdm(total=n, desc=f"flights {policy if isinstance(policy, str) else type(policy).__name__}", disable=not progress)
    records: list[FlightRecord] = []
    if workers == 1:
        import torch  # noqa: F401  (so that torch_threads can pin it)

        with torch_threads(1):
            env = UAMEnv(**env_kwargs)
            flier = make_policy(policy, env, algo=algo) if isinstance(policy, str) else policy
            check_policy_matches_env(flier, env)
            for s in seeds:
                records.append(fly(flier, env, s))
                bar.update()
    elif not isinstance(policy, str):
        raise ValueError("workers > 1 needs a policy name (it is rebuilt in each process), not an object")
    else:
        chunks = [list(c) for c in np.array_split(seeds, min(n, workers * 4)) if len(c)]
        context = multiprocessing.get_context("spawn")  # safe beside torch's threads
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            futures = [pool.submit(_fly_chunk, policy, [int(s) for s in c], env_kwargs, algo) for c in chunks]
            for future in futures:
                chunk = future.result()
                records.extend(chunk)
                bar.update(len(chunk))
    bar.close()
    return sorted(records, key=lambda r: r.seed)
