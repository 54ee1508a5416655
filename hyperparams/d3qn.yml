# D3QN (double + dueling DQN, sb3_uam.D3QN) hyperparameters, rl-zoo3 format.
# `python -m sb3_uam.train --algo d3qn --env ENV` reads this file unless -conf/--conf-file names another.
# Strings under policy_kwargs / monitor_kwargs are Python expressions, evaluated by rl-zoo3;
# a features_extractor_class given as a dotted string is imported by sb3_uam.zoo.

# The method (sb3_uam.agents.AGENTS["glppm-fused"]): FSFCM agent on the fused sector state (current sectors |
# GLPPM forecast sectors), D3QN 256x256. Values the paper does not give are ours. The reward's forecast terms use
# the env's constant-velocity forecaster (the frozen predictor runs once per transition, inside the state).
# --env-kwargs REPLACES env_kwargs as a whole (rl-zoo3's rule): restate them, e.g.
# --env-kwargs density:120 "forecaster:'cv'" reward_scale:0.01
UAM-v0:
  n_timesteps: !!float 6e5
  policy: 'MultiInputPolicy'
  policy_kwargs: "dict(features_extractor_class='sb3_uam.features.FusedSectorExtractor', features_extractor_kwargs=dict(forecaster='glppm', state='fused'), net_arch=[256, 256])"
  learning_rate: !!float 1e-4
  buffer_size: 200000
  learning_starts: 10000
  batch_size: 128
  gamma: 0.99
  target_update_interval: 2000
  train_freq: 4
  gradient_steps: 1
  exploration_fraction: 0.2
  exploration_final_eps: 0.05
  # writes is_success into the monitor files (logs/d3qn/UAM-v0_N/*.monitor.csv)
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  env_kwargs:
    forecaster: cv
    reward_scale: 0.01  # learning scale of the paper-unit reward (info keeps paper units)
  # runs the frozen forecaster once per step and stores its sectors in the observation (so in the replay buffer):
  # training batches reuse them. Its forecaster must be the extractor's.
  vec_env_wrapper:
    - sb3_uam.features.ForecastSectorsVecEnv:
        forecaster: glppm

# Drop-in use on Gymnasium's classic tasks: rl-zoo3's tuned DQN values, with the D3QN update.
CartPole-v1:
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  learning_rate: !!float 2.3e-3
  batch_size: 64
  buffer_size: 100000
  learning_starts: 1000
  gamma: 0.99
  target_update_interval: 10
  train_freq: 256
  gradient_steps: 128
  exploration_fraction: 0.16
  exploration_final_eps: 0.04
  policy_kwargs: "dict(net_arch=[256, 256])"

LunarLander-v3:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  learning_rate: !!float 6.3e-4
  batch_size: 128
  buffer_size: 50000
  learning_starts: 0
  gamma: 0.99
  target_update_interval: 250
  train_freq: 4
  gradient_steps: -1
  exploration_fraction: 0.12
  exploration_final_eps: 0.1
  policy_kwargs: "dict(net_arch=[256, 256])"
