# PPO defaults for train.py / orv-train and the RL Zoo (--conf-file), in the Zoo's layout; see sac.yml.
# normalize is spelled out (observations only): a bare `true` means obs and reward to the Zoo.

default:
  n_timesteps: 300000
  n_envs: 2
  env_kwargs: {action_mode: residual, agent_dt: 0.005}
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: 0.0003
  n_steps: 1024
  batch_size: 128
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [128, 128], log_std_init: -1.0}
