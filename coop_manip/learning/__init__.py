"""The learning libraries' interfaces over `coop_manip.runner.env`: Gymnasium (`gym_env`, the
leader) and PettingZoo (`parallel_env`, the team). Gymnasium and PettingZoo are optional
(`pip install coop-manip[gym]`): importing `coop_manip` or this package loads neither."""
