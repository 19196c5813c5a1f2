# Defaults for training (train.py, orv-train), by env id (or "default") and algorithm. Each entry may
# set env_kwargs, n_timesteps, n_envs, policy, normalize and any argument of the
# algorithm's constructor (an unknown one is refused by name).
#
# The shipped defaults train a residual policy on top of the study's controller
# ("residual" action mode, a zero action is the baseline) at a 5 ms agent
# period: off-policy learners run at about 100 updates per second on the
# 2-core reference machine, so 5 ms (100 agent steps per 0.5 s episode) is what
# makes them trainable in minutes. The physics and the baseline still run
# every 1 ms underneath.

default:
  sac:
    n_timesteps: 150000
    env_kwargs: {action_mode: residual, agent_dt: 0.005}
    policy: MlpPolicy
    learning_rate: 0.0003
    buffer_size: 200000
    learning_starts: 2000
    batch_size: 256
    gamma: 0.98
    tau: 0.01
    train_freq: 1
    gradient_steps: 1
    ent_coef: auto
    policy_kwargs: {net_arch: [128, 128]}
  td3:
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
  ppo:
    n_timesteps: 300000
    n_envs: 2
    env_kwargs: {action_mode: residual, agent_dt: 0.005}
    policy: MlpPolicy
    normalize: true
    learning_rate: 0.0003
    n_steps: 1024
    batch_size: 128
    n_epochs: 10
    gamma: 0.98
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    policy_kwargs: {net_arch: [128, 128], log_std_init: -1.0}
  tqc:
    n_timesteps: 150000
    env_kwargs: {action_mode: residual, agent_dt: 0.005}
    policy: MlpPolicy
    learning_rate: 0.0003
    buffer_size: 200000
    learning_starts: 2000
    batch_size: 256
    gamma: 0.98
    tau: 0.01
    policy_kwargs: {net_arch: [128, 128]}

# The MVS's best baseline primes early (k_th = 0.6 gives the lowest grid IAE,
# docs/reproduction.md), so its residual policy learns on top of that one.
orv_gym/MVSArm-v0:
  sac:
    n_timesteps: 150000
    env_kwargs: {action_mode: residual, agent_dt: 0.005, kth: 0.6}
    policy: MlpPolicy
    learning_rate: 0.0003
    buffer_size: 200000
    learning_starts: 2000
    batch_size: 256
    gamma: 0.98
    tau: 0.01
    train_freq: 1
    gradient_steps: 1
    ent_coef: auto
    policy_kwargs: {net_arch: [128, 128]}
