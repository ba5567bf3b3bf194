"""Tabular ground truth: the toy MDPs, tabular A-QL / AD-QL, and an exact solver.

    toys      DeterministicToy, StochasticToy, TradeoffToy (gymnasium envs + exact models);
              importing this package registers them with gymnasium as adrl/<toy id>-v0
    solver    DP over augmented states: Q*_Δ, the AD fixed point for each Δτ, policy values
    a_ql      ``--algo a-ql``  tabular Q-learning on x_t
    ad_ql     ``--algo ad-ql`` tabular AD-QL: Q^τ on x^τ_t, Q on x_t bootstrapped on Q^τ
    qtable    their shared pieces (Q table keyed by view bytes, ε-greedy, step tracker)
"""

from adrl.tabular.toys import register_toys

# Here rather than in adrl/__init__: `import adrl` stays free of gymnasium, and every path to a
# toy (make_env's LOCAL_ENVS, a learner, the solver) passes through this package anyway.
register_toys()
