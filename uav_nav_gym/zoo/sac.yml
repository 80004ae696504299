# rl-zoo3 hyperparameters for SAC on UAVForest-v0 (the compact view + CompactLidarExtractor).
# python -m rl_zoo3.train --algo sac --env UAVForest-v0 --gym-packages uav_nav_gym \
#     -conf "$(python -m uav_nav_gym.zoo sac)" --num-threads 1
# SB3's SAC defaults but two:
# - Update-to-data ratio 1/32: 32 envs stepped in one compiled call (vec_env_wrapper
#   BatchedSteps), one gradient step (batch 256) per step of all 32. A gradient step costs
#   about 100 ms on a 2-core CPU; SB3's one per env step caps SAC at about 10 env steps/s.
# - The replay buffer: 200,000 compact transitions take 2.3 GB (11.7 KB each: obs + next
#   obs of 5,820 bytes, action, reward, flags); SB3's default of 1,000,000 would take
#   11.7 GB with the compact view and 46 GB with the raw observation.
UAVForest-v0:
  env_wrapper: uav_nav_gym.wrappers.CompactObservation
  vec_env_wrapper: uav_nav_gym.zoo.batched.BatchedSteps
  n_envs: 32
  n_timesteps: !!float 1e6
  policy: MultiInputPolicy
  buffer_size: 200000
  learning_starts: 2048
  batch_size: 256
  learning_rate: !!float 3e-4
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs: "dict(features_extractor_class=__import__('uav_nav_gym.extractors', fromlist=['CompactLidarExtractor']).CompactLidarExtractor, net_arch=[256, 256])"
