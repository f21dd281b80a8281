# Goal GAN with sb3-contrib's TQC + HER (what rl-zoo3 trains on Fetch), rl-zoo3 schema; see goalgan_trpo.yml for how
# the curriculum (env_wrapper + callback) and its baselines (--goal-method) work.
#
#   python -m sb3_goalgan.zoo train --algo tqc --env FetchPickAndPlace-v4 -conf zoo_configs/goalgan_tqc.yml
#   python -m sb3_goalgan.zoo train --algo tqc --env FetchPickAndPlace-v4 -conf zoo_configs/goalgan_tqc.yml --goal-method env_goals
#
# PickAndPlace with goals in the air: the goal space is the box the env's own goals are drawn from (FetchAdapter),
# coverage is measured on its 5 x 5 x 5 grid of 125 goals; the env's own goals (half on the table) are the
# env_goals baseline. Learner: rl-zoo3's FetchPickAndPlace TQC + HER scaled to a 2-core CPU as goalgail_tqc.yml's
# (3 x 256 networks, batch 256, 0.4 gradient steps per env step), TQC's gamma, learning rate, tau and critics kept;
# no VecNormalize and no TimeFeatureWrapper, so that the curriculum's rollouts and the goal adapter see the env's
# own observations. Fetch's own reward is already -1 / 0 (reward_type env keeps it, and HER relabels with the env's
# compute_reward); episodes keep Fetch's 50 steps (terminate_on_success False, as every Fetch learner is trained):
# the env's own success is the object at the goal at the last step, while the curriculum's labels and coverage count
# a goal reached at any step (the paper's success).
# Goal GAN: the off-policy preset (success-model labels, stall guard, old-goal replay, GAN c = 1) with the GOID goal
# buffer's de-duplication distance at Fetch's distance_threshold (0.05 m) instead of 0.3, a tenth of the point-mass
# box's half-width but the whole width of this one (the replay guard keeps the preset's 0.3: its own coll_eps).

FetchPickAndPlace-v4:
  n_timesteps: !!float 3e5
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  env_wrapper:
    - sb3_goalgan.goalgan.GoalCurriculumWrapper:
        reward_type: env
        terminate_on_success: False
        adapter_kwargs: &fetch_adapter {}
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(n_sampled_goal=4, goal_selection_strategy='future')"
  buffer_size: 1000000
  batch_size: 256
  learning_rate: !!float 1e-3
  learning_starts: 1000
  gamma: 0.95
  tau: 0.05
  train_freq: [100, 'step']
  gradient_steps: 40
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
