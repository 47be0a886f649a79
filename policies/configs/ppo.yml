# PPO hyperparameters of the lift policies, in rl-baselines3-zoo's format (keyed by env id).
# Used by `semgrasp-env train` (policies.train) and, unchanged, by
#   python -m rl_zoo3.train --algo ppo --gym-packages semgrasp_env \
#       --env SemGrasp/ShadowLift-v0 -conf policies/configs/ppo.yml
# Episodes are 150 steps (3 s at 50 Hz); actions are residuals on the scripted targets.
# Values: see the README's "Training policies" section for the pilots behind them.

SemGrasp/MANOLift-v0: &lift-defaults
  normalize: true
  n_envs: 4
  n_timesteps: !!float 5e6
  policy: 'MlpPolicy'
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[256, 256], vf=[256, 256]))"

SemGrasp/ShadowLift-v0:
  <<: *lift-defaults
