"""``hydra/sweeper=optuna``: ctrl-exp's Optuna search (ctrl_exp/search.py, docs/search.md) as a Hydra sweeper.

Hydra's own Optuna sweeper (hydra-optuna-sweeper) needs optuna < 3 and asks the task function for the objective of
each trial; ctrl-exp's search reads its objectives from the store and re-measures its winner. This sweeper spells
that search as Hydra users expect: the multirun's swept keys are the search space, ``hydra.sweeper.n_trials`` the
trials. It translates the command line into one job (``search.sweeper_job``, the translation the preflight checks)
and launches it; the job runs the search, its trials' sessions on the launcher's workers.
"""

from __future__ import annotations

from collections.abc import Sequence

from hydra.core.plugins import Plugins
from hydra.plugins.sweeper import Sweeper
from hydra.types import HydraContext, TaskFunction
from omegaconf import DictConfig, OmegaConf


class SearchSweeper(Sweeper):
    def __init__(self, n_trials=None, objectives=None, sampler=None, seed=None, confirm=None, params=None):
        self.settings = {"n_trials": n_trials, "objectives": objectives, "sampler": sampler, "seed": seed,
                         "confirm": confirm, "params": params}
        self.config: DictConfig | None = None
        self.launcher = None
        self.hydra_context: HydraContext | None = None

    def setup(self, *, hydra_context: HydraContext, task_function: TaskFunction, config: DictConfig) -> None:
        self.config, self.hydra_context = config, hydra_context
        self.launcher = Plugins.instance().instantiate_launcher(hydra_context=hydra_context,
                                                                task_function=task_function, config=config)

    def sweep(self, arguments: list[str]) -> Sequence:
        from ctrl_exp.search import sweeper_job

        settings = {k: OmegaConf.to_container(v) if OmegaConf.is_config(v) else v for k, v in self.settings.items()}
        job = sweeper_job(list(arguments), settings)
        return self.launcher.launch([job], initial_job_idx=0)
