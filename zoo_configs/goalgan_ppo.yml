# Goal GAN with SB3's PPO (on-policy learner, several env copies), rl-zoo3 schema; see goalgan_trpo.yml for how the
# curriculum (env_wrapper + callback) and its baselines (--goal-method) work.
#
#   python -m sb3_goalgan.zoo train --algo ppo --env sb3_goalgan/PointMass4D-v0 -conf zoo_configs/goalgan_ppo.yml
#
# Settings: 8 env copies of 1250 steps (10k env steps per update, as TRPO's 10k), minibatches of 1000, a [64, 64]
# net; the curriculum is the on-policy preset, as for TRPO (labels from the training episodes topped up with one
# rollout per goal, GAN c = 1, goal noise 0.1 of the box's half-width). The pointmass_ppo suite of benchmarks/suites.py reads these
# entries; its results are in benchmarks/results/goalgan/README.md.

sb3_goalgan/PointMass2D-v0: &pointmass
  n_timesteps: !!float 5e5
  policy: 'MultiInputPolicy'
  n_envs: 8
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  env_wrapper:
    - sb3_goalgan.goalgan.GoalCurriculumWrapper:
        adapter_kwargs: &pointmass_adapter {}
  n_steps: 1250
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
        eval_freq: 50000
        n_rollouts: 1
        adapter_kwargs: *pointmass_adapter

sb3_goalgan/PointMass3D-v0: *pointmass
sb3_goalgan/PointMass4D-v0: *pointmass
sb3_goalgan/PointMass5D-v0: *pointmass
sb3_goalgan/PointMass6D-v0: *pointmass

PointMaze_UMaze-v3:
  n_timesteps: !!float 1e6
  policy: 'MultiInputPolicy'
  n_envs: 8
  env_kwargs:
    continuing_task: False
    max_episode_steps: 300
  # Mazes report info["success"]; the launcher adds is_success under the Monitor (SuccessInfoWrapper).
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  env_wrapper:
    - sb3_goalgan.goalgan.GoalCurriculumWrapper:
        adapter_kwargs: &maze_adapter
          start_cell: first_free
  n_steps: 2500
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
