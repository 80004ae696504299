# rl-zoo3 hyperparameters for PPO on UAVForest-v0 (the compact view + CompactLidarExtractor).
# python -m rl_zoo3.train --algo ppo --env UAVForest-v0 --gym-packages uav_nav_gym \
#     -conf "$(python -m uav_nav_gym.zoo ppo)" --num-threads 1
# As the shipped PPO pilot (train/hyperparameters.py), without its curriculum: 64 envs
# stepped in one compiled call (vec_env_wrapper BatchedSteps; with a render_mode, as in
# record_video, they step one by one) x 64 steps per rollout, 3 epochs of 1,024-sample
# minibatches.
UAVForest-v0:
  env_wrapper: uav_nav_gym.wrappers.CompactObservation
  vec_env_wrapper: uav_nav_gym.zoo.batched.BatchedSteps
  n_envs: 64
  n_timesteps: !!float 1e6
  policy: MultiInputPolicy
  n_steps: 64
  batch_size: 1024
  n_epochs: 3
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  # rl-zoo3 evaluates this string; __import__ because its namespace lacks the package.
  policy_kwargs: "dict(features_extractor_class=__import__('uav_nav_gym.extractors', fromlist=['CompactLidarExtractor']).CompactLidarExtractor, log_std_init=-1.0, net_arch=dict(pi=[128, 128], vf=[128, 128]))"
