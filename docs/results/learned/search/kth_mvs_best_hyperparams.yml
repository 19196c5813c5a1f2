# best of 32 trials (baseline on orv_gym/MVSArm-v1): objective 0.000477862, params {'kth': 0.7304747181819352}
# use: python train.py --env orv_gym/MVSArm-v1 --algo ppo --hyperparams /work/main/runs/search_v1/search_baseline_mvs/best_hyperparams.yml
orv_gym/MVSArm-v1:
  n_timesteps: 500000
  n_envs: 8
  env_kwargs:
    action_mode: threshold
    agent_dt: 0.005
    reward_energy: 0.003
    kth: 0.7304747181819352
  policy: MlpPolicy
  normalize:
    norm_obs: true
    norm_reward: false
    gamma: 0.98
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
