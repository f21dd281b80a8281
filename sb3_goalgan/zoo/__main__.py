"""``python -m sb3_goalgan.zoo {train,enjoy,plots} [rl-zoo3 arguments]`` (console script: ``sb3-goalgan``)."""

from sb3_goalgan.zoo.launcher import main

if __name__ == "__main__":
    main()
