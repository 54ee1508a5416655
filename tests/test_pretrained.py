"""Shipped agents: load by name, fly, and refuse unknown names."""

from __future__ import annotations

import numpy as np
import pytest

import sb3_uam
from sb3_uam.envs.uam_env import UAMEnv
from sb3_uam.evaluation import fly, make_policy
from sb3_uam.pretrained import available, card, load_pretrained


def test_every_shipped_agent_loads_small_flies_and_has_a_card():
    names = available()
    assert "d3qn-baseline" in names
    for name in names:
        info = card(name)
        assert info["name"] == name and info["timesteps"] > 0 and info["validation"]["seeds_from"] >= 500_000
        model = sb3_uam.load_pretrained(name)
        assert model.replay_buffer is None or model.replay_buffer.buffer_size <= 1  # flying needs no buffer
        env = UAMEnv(time_limit_steps=30)
        record = fly(model, env, seed=0)
        assert record.steps >= 1
        obs, _ = env.reset(seed=1)
        first = model.predict(obs, deterministic=True)[0]
        again = load_pretrained(name).predict(obs, deterministic=True)[0]
        np.testing.assert_array_equal(first, again)


def test_pretrained_spec_resolves_and_unknown_names_are_refused():
    env = UAMEnv()
    assert make_policy("pretrained:d3qn-baseline", env) is not None
    with pytest.raises(ValueError, match="no pretrained agent 'nope'; shipped: "):
        load_pretrained("nope")
