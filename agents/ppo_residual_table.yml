# The residual-on-the-table recipe (docs/learned-control.md, "Residual on the table"): PPO adds a
# valve-command residual to the baseline whose k_th is the shipped per-task table's pick for the episode's
# task (kth: table), so a zero action is the table. Trained on the benchmark's objective (reward_energy
# 1e-3, the yardsticks' weights), with the tracking reward's per-task factor clipped to 1..30 (the easy
# rises, where the table is already close to perfect, weigh up to 30x more; the hard ones keep the env's
# weight) and the learning rate decayed linearly to 0 (at a constant rate the policy drifts after a few
# 100 000 steps). The choice: docs/results/learned/diagnosis/ (agents/diagnose_learned.sh).
default:
  n_timesteps: 500000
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
  learning_rate: lin_0.0003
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
      clip: [1.0, 30.0]
