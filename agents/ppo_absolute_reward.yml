# ppo.yml's default entry for every env (no per-task reward normalization): the recipe of the shipped
# bundles of three and of orv_threshold_absolute (agents/train_learned.sh).
default:
  n_timesteps: 500000
  n_envs: 8
  env_kwargs:
    action_mode: threshold
    agent_dt: 0.005
    reward_energy: 0.003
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
