"""Experiment harness: resumable train / evaluate / checkpoint jobs that write the project's results format.

This package sits on top of the algorithms and the goal layer (nothing in ``sb3_goalgan.goalgan``,
``sb3_goalgan.goalgail``, ``sb3_goalgan.goals`` or ``sb3_goalgan.envs`` imports it). It is what the benchmark runner
(``benchmarks/run.py``) and ``make demo`` run:

- :mod:`~sb3_goalgan.experiments.config`: a job's hyperparameters, read from a ``zoo_configs/`` YAML entry (the
  single source of hyperparameters) plus the suite's overrides, and the zoo command that trains the same model;
- :mod:`~sb3_goalgan.experiments.build`: the one builder, entry -> the learner's, envs' and callbacks' kwargs, used
  by the rl-zoo3 launcher and by the harness alike;
- :mod:`~sb3_goalgan.experiments.evaluation`: the two evaluators, coverage (Goal GAN) and success rate (goal
  reaching);
- :mod:`~sb3_goalgan.experiments.loop`: the one resumable training loop;
- :mod:`~sb3_goalgan.experiments.curriculum` and :mod:`~sb3_goalgan.experiments.goalgail`: how a Goal GAN
  (curriculum) job and a goalGAIL job build their envs and learner.
"""
