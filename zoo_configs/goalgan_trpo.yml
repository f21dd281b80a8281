# Goal GAN (Florensa et al., ICML 2018) with sb3-contrib TRPO (the paper's learner), rl-zoo3 schema.
#
#   python -m sb3_goalgan.zoo train --algo trpo --env sb3_goalgan/PointMass2D-v0 -conf zoo_configs/goalgan_trpo.yml
#
# Goal GAN is not an algorithm of its own: the curriculum is the env_wrapper (GoalCurriculumWrapper, which resets
# episodes to the pushed goals) plus the callback (GoalGANCallback, which labels goals, trains the GAN and pushes
# the next goal set). Its baselines are the same callback with another `method`:
#   --goal-method uniform | uniform_feasible | uniform_l2 | fit_all | oracle   (launcher flag; it becomes a
#   -params callback:[...] override, so the run's config.yml records the method)
#
# CoverageEvalCallback writes <run folder>/coverage.csv (method,env,seed,env_steps,coverage; env_steps = learner
# steps + the curriculum's labelling rollouts) and logs eval/coverage. rl-zoo3's own EvalCallback (--eval-freq)
# still writes evaluations.npz (the env's own goal distribution) for rl_zoo3.plots.all_plots.
#
# Settings: these entries are the benchmarks' (benchmarks/suites.py reads them; GAN c = 1, see
# benchmarks/results/goalgan/README.md). Mazes: continuing_task False and a 300-step horizon, start in the
# first free cell (the U-maze's end), in the wrapper, the callback's label env and the coverage env alike (YAML
# anchors keep the three adapter_kwargs equal).

sb3_goalgan/PointMass2D-v0: &pointmass
  n_timesteps: !!float 1e6
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  env_wrapper:
    - sb3_goalgan.goalgan.GoalCurriculumWrapper:
        adapter_kwargs: &pointmass_adapter {}
  n_steps: 10000
  batch_size: 1000
  gamma: 0.99
  policy_kwargs: "dict(net_arch=[64, 64])"
  callback:
    - sb3_goalgan.zoo.callbacks.GoalGANCallback:
        # The on-policy preset (sb3_goalgan/goalgan/presets.py) gives the rest: labels from the episodes and one
        # rollout per goal, GAN c = 1, goal noise 0.1 of the goal box's half-width, 200 / 500 GAN steps, 20 initial
        # episodes.
        method: goalgan
        n_goals: 200
        steps_per_iteration: 20000
        adapter_kwargs: *pointmass_adapter
    - sb3_goalgan.zoo.callbacks.CoverageEvalCallback:
        eval_freq: 100000
        n_rollouts: 1
        adapter_kwargs: *pointmass_adapter

sb3_goalgan/PointMass3D-v0: *pointmass
sb3_goalgan/PointMass4D-v0: *pointmass
sb3_goalgan/PointMass5D-v0: *pointmass
sb3_goalgan/PointMass6D-v0: *pointmass

PointMaze_UMaze-v3: &maze
  n_timesteps: !!float 1e6
  policy: 'MultiInputPolicy'
  env_kwargs: &maze_env
    continuing_task: False
    max_episode_steps: 300
  # Mazes report info["success"]; the launcher adds is_success under the Monitor (SuccessInfoWrapper).
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  env_wrapper:
    - sb3_goalgan.goalgan.GoalCurriculumWrapper:
        adapter_kwargs: &maze_adapter
          start_cell: first_free
  n_steps: 20000
  batch_size: 1000
  gamma: 0.99
  policy_kwargs: "dict(net_arch=[64, 64])"
  callback:
    - sb3_goalgan.zoo.callbacks.GoalGANCallback:
        # Goal noise 0.15 of the half-width: a quarter of a maze cell, as the original maze runs; labels from the
        # training episodes alone (what the maze suites measured); the rest from the on-policy preset.
        method: {name: goalgan, init_episodes: 10, goal_noise_std: 0.15}
        labeler: episodes
        n_goals: 50
        steps_per_iteration: 40000
        adapter_kwargs: *maze_adapter
    - sb3_goalgan.zoo.callbacks.CoverageEvalCallback:
        eval_freq: 100000
        n_rollouts: 1
        adapter_kwargs: *maze_adapter

# The medium maze (the paper's multi-path maze) and the Ant keep the env's own horizon, 600 and 700 steps (the
# scripted maze expert needs up to ~200 steps to the medium maze's far end).
PointMaze_Medium-v3:
  <<: *maze
  n_timesteps: !!float 2e6
  env_kwargs:
    <<: *maze_env
    max_episode_steps: 600

AntMaze_UMaze-v5:
  <<: *maze
  n_timesteps: !!float 5e6
  env_kwargs:
    <<: *maze_env
    max_episode_steps: 700
  n_steps: 50000
  batch_size: 5000
  policy_kwargs: "dict(net_arch=[128, 128])"
