# The atlas's cells: one `adrl sweep` per cell, each into atlas/sweeps/<name>/.
# `make atlas` runs (or resumes) every cell of `cells` in this order, one at a time; a cell
# whose race.json holds its finished answer is skipped without starting Ray.
# `make atlas-page` writes docs/atlas.md from what the cells' directories hold.
# Keys: name (its directory), env, delay (Δ), noise (p), algo, spec (a path or a shipped
# spec's name), profile. The race's settings and confirm_seeds come from the spec; the
# budget from its profile.
cells:
  - {name: toy-tradeoff-d5-p0, env: toy-tradeoff, delay: 5, noise: 0.0, algo: ad-ql, spec: atlas/toy.yaml, profile: quick}
  - {name: toy-stochastic-d4-p0, env: toy-stochastic, delay: 4, noise: 0.0, algo: ad-ql, spec: atlas/toy.yaml, profile: quick}
  - {name: toy-tradeoff-d3-p0, env: toy-tradeoff, delay: 3, noise: 0.0, algo: ad-ql, spec: atlas/toy.yaml, profile: quick}
  - {name: toy-stochastic-d2-p0, env: toy-stochastic, delay: 2, noise: 0.0, algo: ad-ql, spec: atlas/toy.yaml, profile: quick}
  - {name: toy-tradeoff-d4-p0, env: toy-tradeoff, delay: 4, noise: 0.0, algo: ad-ql, spec: atlas/toy.yaml, profile: quick}
  - {name: toy-tradeoff-d5-p0.1, env: toy-tradeoff, delay: 5, noise: 0.1, algo: ad-ql, spec: atlas/toy.yaml, profile: quick}
  - {name: toy-tradeoff-d6-p0, env: toy-tradeoff, delay: 6, noise: 0.0, algo: ad-ql, spec: atlas/toy.yaml, profile: quick}
  - {name: toy-tradeoff-d4-p0.1, env: toy-tradeoff, delay: 4, noise: 0.1, algo: ad-ql, spec: atlas/toy.yaml, profile: quick}
  - {name: toy-tradeoff-d3-p0.1, env: toy-tradeoff, delay: 3, noise: 0.1, algo: ad-ql, spec: atlas/toy.yaml, profile: quick}
  - {name: toy-stochastic-d4-p0.1, env: toy-stochastic, delay: 4, noise: 0.1, algo: ad-ql, spec: atlas/toy.yaml, profile: quick}
  - {name: toy-stochastic-d2-p0.1, env: toy-stochastic, delay: 2, noise: 0.1, algo: ad-ql, spec: atlas/toy.yaml, profile: quick}
  - {name: toy-tradeoff-d6-p0.1, env: toy-tradeoff, delay: 6, noise: 0.1, algo: ad-ql, spec: atlas/toy.yaml, profile: quick}
  - {name: cartpole-d4-p0.1, env: CartPole-v1, delay: 4, noise: 0.1, algo: ad-dqn, spec: atlas/dqn.yaml, profile: quick}
  - {name: cartpole-d8-p0.1, env: CartPole-v1, delay: 8, noise: 0.1, algo: ad-dqn, spec: atlas/dqn.yaml, profile: quick}
  - {name: acrobot-d10-p0.1, env: Acrobot-v1, delay: 10, noise: 0.1, algo: ad-dqn, spec: atlas/acrobot.yaml, profile: quick}
  - {name: acrobot-d5-p0.1, env: Acrobot-v1, delay: 5, noise: 0.1, algo: ad-dqn, spec: atlas/acrobot.yaml, profile: quick}
  - {name: acrobot-d20-p0.1, env: Acrobot-v1, delay: 20, noise: 0.1, algo: ad-dqn, spec: atlas/acrobot.yaml, profile: quick}
  - {name: pendulum-d5-p0.1, env: Pendulum-v1, delay: 5, noise: 0.1, algo: ad-sac, spec: atlas/sac.yaml, profile: quick}
  - {name: acrobot-d10-p0, env: Acrobot-v1, delay: 10, noise: 0.0, algo: ad-dqn, spec: atlas/acrobot.yaml, profile: quick}
  - {name: invertedpendulum-d5-p0.1, env: InvertedPendulum-v4, delay: 5, noise: 0.1, algo: ad-sac, spec: atlas/sac.yaml, profile: quick}
  - {name: acrobot-d5-p0, env: Acrobot-v1, delay: 5, noise: 0.0, algo: ad-dqn, spec: atlas/acrobot.yaml, profile: quick}
  - {name: acrobot-d20-p0, env: Acrobot-v1, delay: 20, noise: 0.0, algo: ad-dqn, spec: atlas/acrobot.yaml, profile: quick}
  - {name: cartpole-d8-p0.1-300k, env: CartPole-v1, delay: 8, noise: 0.1, algo: ad-dqn, spec: atlas/dqn.yaml, profile: paper}
  - {name: invertedpendulum-d5-p0.1-50k, env: InvertedPendulum-v4, delay: 5, noise: 0.1, algo: ad-sac, spec: atlas/sac.yaml, profile: paper}
# Tasks planned but not yet given a spec and budget ({env, delays, noises, algo} each);
# docs/atlas.md lists them, and the cells above that are not finished, as still to run.
planned: []
