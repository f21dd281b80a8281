# goalGAIL on sb3-contrib's TQC (goalgail_tqc.yml's learner, 20 demonstrations) with the Goal GAN curriculum around
# it, rl-zoo3 schema: the two methods of this package together.
#
#   python -m sb3_goalgan.zoo train --algo goalgail_tqc --env FetchPickAndPlace-v4 -conf zoo_configs/goalgan_goalgail_tqc.yml
#   python -m sb3_goalgan.zoo train --algo goalgail_tqc --env FetchPickAndPlace-v4 -conf zoo_configs/goalgan_goalgail_tqc.yml --goal-method env_goals   # goalGAIL alone
#
# The learner is goalgail_tqc.yml's FetchPickAndPlace entry as it is (VecNormalize included: the curriculum's
# rollouts and coverage normalise the policy's observations with the training statistics); the wrapper, the
# curriculum and coverage are goalgan_tqc.yml's (Fetch's -1 / 0 reward, 50-step episodes, the GOID goal buffer
# de-duplicated at 0.05 m). Demonstrations: as in goalgail.yml (a missing .npz is recorded on demand, --demo-episodes).
# The curriculum can start from the demonstrations' final achieved goals (goal buffer and the GAN's first fit):
# -params with method {name: goalgan, coll_eps: 0.05, seed_goals: demos}; off here until it is measured.

FetchPickAndPlace-v4:
  n_timesteps: !!float 3e5
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  normalize: "{'norm_obs': True, 'norm_reward': False, 'clip_obs': 5.0}"
  env_wrapper:
    - sb3_goalgan.goalgan.GoalCurriculumWrapper:
        reward_type: env
        terminate_on_success: False
        adapter_kwargs: &fetch_adapter {}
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
  callback:
    - sb3_goalgan.zoo.callbacks.GoalGANCallback:
        method: {name: goalgan, coll_eps: 0.05}
        n_goals: 20
        steps_per_iteration: 10000
        adapter_kwargs: *fetch_adapter
    - sb3_goalgan.zoo.callbacks.CoverageEvalCallback:
        eval_freq: 20000
        n_rollouts: 1
        adapter_kwargs: *fetch_adapter
