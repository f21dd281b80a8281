# goalGAIL (Ding et al., NeurIPS 2019) = sb3_goalgan.goalgail.GoalGAIL (a DDPG subclass), rl-zoo3 schema.
#
#   python -m sb3_goalgan.zoo train --algo goalgail --env FetchPickAndPlace-v4 -conf zoo_configs/goalgail.yml
#
# Baselines of the paper are modes of the same algorithm, chosen on the command line:
#   -params mode:"'her'"      (DDPG + HER, no demonstrations)
#   -params mode:"'gail'"     (GAIL with expert relabelling, no agent HER relabelling)
#   -params mode:"'her_bc'"   (HER + behaviour cloning with Q-filter)
#
# Demonstrations: replay_buffer_kwargs.demonstrations is a .npz path (relative to the working directory).
# Record one with
#   python -m sb3_goalgan.demos.record --env FetchPickAndPlace-v4 -n 20 --out logs/demos/FetchPickAndPlace-v4.npz
# or let the launcher do it: a missing path is recorded on demand (--demo-episodes N, default 20, clean expert).
# For a sub-optimal expert add e.g. --noise-std 0.35 (about half the PnP episodes succeed).
#
# monitor_kwargs: rl-zoo3 only logs is_success by itself for gym.envs.robotics / panda_gym entry points, not for
# gymnasium_robotics ones, so it is set here (monitor.csv gets an is_success column).

FetchReach-v4: &fetch
  n_timesteps: !!float 2e4
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  replay_buffer_class: DemoHerReplayBuffer
  replay_buffer_kwargs:
    demonstrations: logs/demos/FetchReach-v4.npz
    n_sampled_goal: 4
    goal_selection_strategy: future
  mode: goalgail
  demo_batch_size: 96
  buffer_size: 1000000
  batch_size: 256
  learning_rate: !!float 1e-3
  learning_starts: 1000
  gamma: 0.98
  tau: 0.05
  noise_type: 'normal'
  noise_std: 0.2
  gail_weight: 1.0
  gail_weight_decay: 0.9
  anneal_every: 1000
  policy_kwargs: "dict(net_arch=[256, 256, 256])"

FetchPush-v4: &fetch_long
  <<: *fetch
  n_timesteps: !!float 1e6
  # The settings of the benchmarks (benchmarks/results/goalgail/): observations normalised as the original's
  # normaliser does (clip 5, rewards left sparse), and the original's 0.4 gradient steps per env step (per
  # epoch of 10 cycles: 2 episodes x 50 steps, then 40 gradient steps). With --n-envs N the runner divides
  # train_freq by N (a "step" of SB3's train_freq is one step of every env).
  normalize: "{'norm_obs': True, 'norm_reward': False, 'clip_obs': 5.0}"
  train_freq: [100, 'step']
  gradient_steps: 40
  learning_starts: 100
  replay_buffer_kwargs:
    demonstrations: logs/demos/FetchPush-v4.npz
    n_sampled_goal: 4
    goal_selection_strategy: future

FetchPickAndPlace-v4:
  <<: *fetch_long
  replay_buffer_kwargs:
    demonstrations: logs/demos/FetchPickAndPlace-v4.npz
    n_sampled_goal: 4
    goal_selection_strategy: future

# The maze terminates on success (continuing_task: False) with a 300-step horizon; relabelled transitions get
# done = success for their new goal (relabel_done: success, sparse maze reward 1 = success).
PointMaze_UMaze-v3:
  <<: *fetch
  n_timesteps: !!float 2e5
  env_kwargs:
    continuing_task: False
    max_episode_steps: 300
  # Mazes report info["success"]; the launcher puts SuccessInfoWrapper (is_success) under the Monitor, so
  # monitor.csv, rl-zoo3's EvalCallback and enjoy read is_success as for Fetch.
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  replay_buffer_kwargs:
    demonstrations: logs/demos/PointMaze_UMaze-v3.npz
    n_sampled_goal: 4
    goal_selection_strategy: future
    relabel_done: success
    success_reward: 1.0
  gamma: 0.99
