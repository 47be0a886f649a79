# PPO hyperparameters of the lift policies, in rl-baselines3-zoo's format (keyed by env id).
# Used by `semgrasp-env train` (policies.train) and, unchanged, by
#   python -m rl_zoo3.train --algo ppo --gym-packages semgrasp_env \
#       --env SemGrasp/ShadowLift-v1 -conf policies/configs/ppo.yml
# Episodes are 150 steps (3 s at 50 Hz); actions are residuals on the scripted targets.
# Values: see the README's "Training policies" section for the pilots behind them: 4 envs
# in a DummyVecEnv measured fastest on 2 cores; lr 3e-4 with 5 epochs of 512-sample
# minibatches learned fastest of the three settings piloted (approx_kl ~0.27; 10 epochs
# of 256 gave approx_kl 1-50 on the 51-D MANO action, lr 1e-4 learned slowest);
# log_std_init -2 (std 0.14 of the [-1, 1] residual): with -1 (std 0.37) exploration noise
# broke grasps (training-rollout success ~10 % against 44-50 % deterministic); -2 gave 30 %.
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
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[256, 256], vf=[256, 256]))"

SemGrasp/ShadowLift-v1:
  <<: *lift-defaults
