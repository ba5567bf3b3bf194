"""Canary: the private Optuna / Ray attributes adrl.sweep reaches for still exist.

No public API offers them (adrl/sweep/run/optuna_pruning.py's docstring says why each is
needed). When a new Optuna or Ray version moves one, this test names it, instead of a sweep
failing deep inside Tune.
"""

from __future__ import annotations

import optuna
from optuna.distributions import CategoricalDistribution
from ray.tune.search.optuna import OptunaSearch

optuna.logging.set_verbosity(optuna.logging.WARNING)


def _missing(obj: object, names: list[str]) -> list[str]:
    return [f"{type(obj).__name__}.{n}" for n in names if not hasattr(obj, n)]


def test_optuna_and_ray_private_attributes_used_by_the_sweep_exist():
    study = optuna.create_study(direction="maximize")
    trial = study.ask()
    grid = optuna.samplers.GridSampler({"aux_delay": [0, 1]})
    search = OptunaSearch(space={"aux_delay": CategoricalDistribution([0, 1])},
                          metric="score", mode="max")
    missing = (_missing(study, ["_storage"]) + _missing(trial, ["_trial_id"])
               + _missing(grid, ["_all_grids", "_param_names"])
               + _missing(search, ["_ot_trials", "_ot_study", "_completed_trials"]))
    assert not missing, (f"moved in this Optuna/Ray version: {missing} "
                         "(see adrl/sweep/run/optuna_pruning.py)")
    storage = study._storage
    for method in ("get_trial", "set_trial_intermediate_value", "set_trial_user_attr"):
        assert callable(getattr(storage, method, None)), f"BaseStorage.{method} moved"
    # the shapes adrl relies on
    assert storage.get_trial(trial._trial_id).number == trial.number
    assert isinstance(grid._all_grids, list) and grid._param_names == ["aux_delay"]
    assert isinstance(search._ot_trials, dict)
