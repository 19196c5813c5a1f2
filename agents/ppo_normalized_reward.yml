# ppo.yml's default entry with the ORV's per-task normalized tracking reward for every env: the recipe of
# mvs_threshold_normalized (agents/train_learned.sh), the MVS trial of the ORV's recipe.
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
  vec_env_wrapper: orv_gym.training.reward_scale.BaselineNormalizedTracking
