# TD3 defaults for train.py / orv-train and the RL Zoo (--conf-file), in the Zoo's layout; see sac.yml.

default:
  n_timesteps: 150000
  env_kwargs: {action_mode: residual, agent_dt: 0.005}
  policy: MlpPolicy
  learning_rate: 0.0003
  buffer_size: 200000
  learning_starts: 2000
  batch_size: 256
  gamma: 0.98
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: {net_arch: [128, 128]}
