# Diagnosis: the residual on the table with the normalized tracking reward, its factor clipped to 0.5..4.
default:
  n_timesteps: 300000
  n_envs: 8
  env_kwargs:
    action_mode: residual
    kth: table
    agent_dt: 0.005
    reward_energy: 0.001
  policy: MlpPolicy
  normalize:
    norm_obs: true
    norm_reward: false
  learning_rate: 0.0003
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch:
    - 128
    - 128
    log_std_init: -1.0
  vec_env_wrapper:
  - orv_gym.training.reward_scale.BaselineNormalizedTracking:
      clip: [0.5, 4.0]
