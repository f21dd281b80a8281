# Goal GAN with SAC + HER (off-policy learner), rl-zoo3 schema; see goalgan_trpo.yml for how the curriculum
# (env_wrapper + callback) and its baselines (--goal-method) work.
#
#   python -m sb3_goalgan.zoo train --algo sac --env PointMaze_UMaze-v3 -conf zoo_configs/goalgan_sac.yml
#
# Settings: the Goal GAN of these entries is the off-policy preset's (success-model labels, stall guard, old-goal
# replay: the umaze_sac_neg suite's measured best); the multi-path maze's suite adds 200 goals, the frontier guard and
# reflected goals (benchmarks/suites.py, a -params override in its JSON's zoo command).
# reward_type negative_sparse (-1 / 0): why HER needs it with episodes that end on success is in
# GoalCurriculumWrapper's docstring; the 0 / 1 reward's results are in benchmarks/results/goalgan/README.md.

sb3_goalgan/PointMass2D-v0: &pointmass
  n_timesteps: !!float 1e5
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  env_wrapper:
    - sb3_goalgan.goalgan.GoalCurriculumWrapper:
        reward_type: negative_sparse
        adapter_kwargs: &pointmass_adapter {}
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(n_sampled_goal=4, goal_selection_strategy='future')"
  learning_starts: 1000
  batch_size: 256
  policy_kwargs: "dict(net_arch=[256, 256])"
  callback:
    - sb3_goalgan.zoo.callbacks.GoalGANCallback:
        # The off-policy preset (sb3_goalgan/goalgan/presets.py) gives the rest: success-model labels, the stall
        # guard and old-goal replay, GAN c = 1, 100 / 300 GAN steps, 5 initial episodes.
        method: goalgan
        n_goals: 20
        steps_per_iteration: 10000
        adapter_kwargs: *pointmass_adapter
    - sb3_goalgan.zoo.callbacks.CoverageEvalCallback:
        eval_freq: 10000
        n_rollouts: 1
        adapter_kwargs: *pointmass_adapter

sb3_goalgan/PointMass3D-v0: *pointmass
sb3_goalgan/PointMass4D-v0: *pointmass
sb3_goalgan/PointMass5D-v0: *pointmass
sb3_goalgan/PointMass6D-v0: *pointmass

PointMaze_UMaze-v3: &maze
  n_timesteps: !!float 8e4
  policy: 'MultiInputPolicy'
  env_kwargs:
    continuing_task: False
    max_episode_steps: 300
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  env_wrapper:
    - sb3_goalgan.goalgan.GoalCurriculumWrapper:
        reward_type: negative_sparse
        adapter_kwargs: &maze_adapter
          start_cell: first_free
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(n_sampled_goal=4, goal_selection_strategy='future')"
  learning_starts: 1000
  batch_size: 256
  policy_kwargs: "dict(net_arch=[256, 256])"
  callback:
    - sb3_goalgan.zoo.callbacks.GoalGANCallback:
        # Goal noise 0.15 of the half-width (a quarter of a maze cell); the rest from the off-policy preset.
        method: {name: goalgan, goal_noise_std: 0.15}
        n_goals: 20
        steps_per_iteration: 10000
        adapter_kwargs: *maze_adapter
    - sb3_goalgan.zoo.callbacks.CoverageEvalCallback:
        eval_freq: 10000
        n_rollouts: 1
        adapter_kwargs: *maze_adapter

# The larger mazes and the Ant keep the env's own horizon (Gymnasium-Robotics' registered max_episode_steps; the
# scripted maze expert needs up to ~200 steps to the far end of the medium maze and ~320 in the large one).
PointMaze_Medium-v3:
  <<: *maze
  n_timesteps: !!float 3e5
  env_kwargs: {continuing_task: False, max_episode_steps: 600}

# The large maze and the Ant train every 4th env step (one gradient step each, a quarter per env step) on half a
# million steps: at one gradient step per env step SAC + HER runs ~14-27 env steps/s on this project's 2-core
# machines, so 1M steps would take 10-20 h, and a job must finish inside one ~3 h session (its checkpoints do not
# outlive the machine). Every method of a suite shares these settings.
PointMaze_Large-v3:
  <<: *maze
  n_timesteps: !!float 5e5
  train_freq: 4
  env_kwargs: {continuing_task: False, max_episode_steps: 800}

AntMaze_UMaze-v5: &antmaze
  <<: *maze
  n_timesteps: !!float 5e5
  train_freq: 4
  env_kwargs: {continuing_task: False, max_episode_steps: 700}

AntMaze_Open-v5: *antmaze
