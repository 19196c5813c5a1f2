# PPO defaults for train.py / orv-train and the RL Zoo (--conf-file), in the Zoo's layout; see sac.yml.
# normalize is spelled out (observations only): a bare `true` means obs and reward to the Zoo.
#
# These are the defaults of the learned-control results (README, "Learned control"; agents/train_learned.sh):
# the learned k_th schedule ("threshold" action mode: every 5 ms the policy sets the baseline's priming
# threshold), 500 000 steps on 8 envs, trained with `--vec-env batched` (all 8 arms in one compiled call).
# reward_energy 3e-3 (the env's default is 1e-3) weights the supply energy so that the policy keeps the
# baseline's efficiency: with 1e-3 a trial run primed more and lost 0.04 of efficiency
# (docs/model.md, section 13). The residual and direct policies of the results take the same file with
# --env-kwargs action_mode=residual / action_mode=direct.
#
# orv_gym/ORVArm-v1 adds the per-task normalized tracking reward (vec_env_wrapper, the Zoo's key;
# orv_gym/training/reward_scale.py): each episode's tracking weight is scaled by how well the baseline can do
# on its task, so that needless priming on an easy rise is not lost in the return. It took the ORV's worst
# test condition from 4.48x to 1.02x of the matched baseline (seed 0); on the MVS it did not help (seed 3:
# 3.92x -> 12.4x, where the weight is near 1), so the MVS keeps the absolute reward (docs/learned-control.md).

default: &default
  n_timesteps: 500000
  n_envs: 8
  env_kwargs: {action_mode: threshold, agent_dt: 0.005, reward_energy: 0.003}
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: 0.0003
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [128, 128], log_std_init: -1.0}

orv_gym/ORVArm-v1:
  <<: *default
  vec_env_wrapper: orv_gym.training.reward_scale.BaselineNormalizedTracking
