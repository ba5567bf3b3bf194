"""adrl: find the best auxiliary delay for reinforcement learning under observation delay.

Public entry points:
    adrl.envs.make_env        delayed-MDP environment stack
    adrl.config.TrialConfig   validated, frozen trial configuration
    adrl.trial.run_trial      run one trial, streaming evaluation records
"""

__version__ = "0.1.0"
