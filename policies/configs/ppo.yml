# PPO hyperparameters of the lift policies, in rl-baselines3-zoo's format (keyed by env id).
# Used by `semgrasp-env train` (policies.train) and, unchanged, by
#   python -m rl_zoo3.train --algo ppo --gym-packages semgrasp_env \
#       --env SemGrasp/ShadowLift-v2 -conf policies/configs/ppo.yml
# Episodes are 150 steps (3 s at 50 Hz); actions are residuals on the scripted targets.
# Values: see docs/policies.md ("Training policies", "PPO on the data set") for the runs
# behind them: 4 envs in a DummyVecEnv measured fastest on 2 cores; 5 epochs of 512-sample
# minibatches. lr 1e-4 with target_kl 0.03: in -v1 the former lr 3e-4 made updates too
# large for the 51-D MANO action (DexYCB training labels + the bundled train set, with
# randomisation: approx_kl 1-25, clip fraction 0.7-0.8; validation success fell from 58.6
# to 17.2 % by 300k steps); with these, approx_kl stays 0.04-0.05 on the 1,352 references
# of `semgrasp-env dataset` (early stop after one or two epochs).
# log_std_init -3 (std 0.05 of the [-1, 1] residual): with -2 (std 0.14) exploration
# noise broke grasps (training-rollout success ~0.41 against ~0.61 with -3; validation
# 76.6 against 78.6 % at 700k steps); with -1 (std 0.37) ~10 %.
# env_wrapper: actions are residuals on the scripted baseline (ScriptedGrasp: the env's
# approach, close, press and lift), so training starts from the baseline's success
# instead of from a hand that only touches the object; policies.load adds it back.

SemGrasp/MANOLift-v1: &lift-defaults
  normalize: true
  n_envs: 4
  n_timesteps: !!float 5e6
  policy: 'MlpPolicy'
  env_wrapper: semgrasp_env.controllers.ScriptedResidual
  n_steps: 512
  batch_size: 512
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 1e-4
  target_kl: 0.03
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-3.0, net_arch=dict(pi=[256, 256], vf=[256, 256]))"

SemGrasp/ShadowLift-v2:
  <<: *lift-defaults
