# goalGAIL (Ding et al., NeurIPS 2019) on sb3-contrib's TQC = sb3_goalgan.goalgail.GoalGAILTQC, rl-zoo3 schema.
#
#   python -m sb3_goalgan.zoo train --algo goalgail_tqc --env FetchPickAndPlace-v4 -conf zoo_configs/goalgail_tqc.yml
#   python -m sb3_goalgan.zoo train --algo goalgail_tqc --env FetchPickAndPlace-v4 -conf zoo_configs/goalgail_tqc.yml -params mode:"'her'"   # TQC + HER
#
# rl-zoo3's own FetchPickAndPlace entry is TQC + HER with net_arch [512, 512, 512], 2 critics, batch 2048, gamma
# 0.95, learning rate 1e-3, tau 0.05 and one gradient step per env step. Scaled to what fits a 2-core CPU: the
# networks and batch of goalgail.yml's DDPG entry (3 x 256, 256 agent + 96 demo rows) and its 0.4 gradient steps
# per env step, observations normalised the same way; TQC's gamma, learning rate, tau and critics are kept.
# No TimeFeatureWrapper (rl-zoo3 adds one): the demonstrations and the discriminator see the env's own observation.
# Demonstrations: as in goalgail.yml (a missing .npz is recorded on demand).

FetchPickAndPlace-v4: &fetch_tqc
  n_timesteps: !!float 1e6
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  normalize: "{'norm_obs': True, 'norm_reward': False, 'clip_obs': 5.0}"
  replay_buffer_class: DemoHerReplayBuffer
  replay_buffer_kwargs:
    demonstrations: logs/demos/FetchPickAndPlace-v4.npz
    n_sampled_goal: 4
    goal_selection_strategy: future
  mode: goalgail
  demo_batch_size: 96
  buffer_size: 1000000
  batch_size: 256
  learning_rate: !!float 1e-3
  learning_starts: 100
  gamma: 0.95
  tau: 0.05
  train_freq: [100, 'step']
  gradient_steps: 40
  gail_weight: 1.0
  gail_weight_decay: 0.9
  anneal_every: 1000
  policy_kwargs: "dict(net_arch=[256, 256, 256], n_critics=2)"

FetchPush-v4:
  <<: *fetch_tqc
  replay_buffer_kwargs:
    demonstrations: logs/demos/FetchPush-v4.npz
    n_sampled_goal: 4
    goal_selection_strategy: future
