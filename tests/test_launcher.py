"""hydra/launcher=cores (hydra_plugins/ctrl_exp_launcher): Hydra's own job configs, and the joblib launcher's
bits, with one pool of sessions for every job."""

import pytest
from hydra import initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.types import RunMode
from omegaconf import OmegaConf

from ctrl_exp.config import CONF_DIR, sweep_configs

from .helpers import TINY, cli, store_digest

SWEEPS = {
    "a preset's cells": (["experiment=paper"], [[f"cell={i}"] for i in range(13)]),
    "groups and values": ([], [[f"agent={a}", f"omega={w}"] for a in ("ctql", "pctql") for w in (0.001, 0.01)]),
    "values beside fixed additions": (["+learning.extra=1", "~learning.q_init", "hydra.job.name=x"],
                                      [[f"seed={s}", "reward=gym", f"sessions={n}"] for s in (0, 1) for n in (2, 3)]),
    "keys that differ between jobs": ([], [["seed=1"], ["sessions=2"], ["seed=1", "sessions=2"], ["seed=2"]]),
    "a cart-pole sweep": (["env=cartpole"], [[f"agent={a}", "discretization.actions=[-10,0,10]"]
                                             for a in ("ql", "ctql")]),
}


@pytest.mark.parametrize("name", SWEEPS)
def test_sweep_configs_are_hydras(name):
    """Every job's config as config.sweep_configs composes it (once per set of group choices) is the one Hydra's
    load_sweep_config composes for that job alone: values, hydra.overrides.task, override_dirname, all of it."""
    common, jobs = SWEEPS[name]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        loader = GlobalHydra.instance().hydra.config_loader
        master = loader.load_configuration("config", common, run_mode=RunMode.MULTIRUN)
        overrides = [common + job for job in jobs]
        got = sweep_configs(loader, master, overrides)
        for o, g in zip(overrides, got, strict=True):
            want = loader.load_sweep_config(master, o)
            with_runtime = OmegaConf.to_container(g, resolve=False), OmegaConf.to_container(want, resolve=False)
            assert with_runtime[0] == with_runtime[1], o
            assert list(g.hydra.overrides.task) == [x for x in o if not x.startswith("hydra.")]
            assert OmegaConf.is_struct(g) == OmegaConf.is_struct(want)


def test_cores_gives_the_joblib_launchers_store(tmp_path):
    """The same multirun through Hydra's joblib launcher (each job whole in a worker) and through cores (all the
    jobs' sessions in one pool): the same store, bit for bit; one line per set-up, in the jobs' order."""
    runs = {}
    for launcher in ("joblib", "cores"):
        res = cli(["-m", "experiment=smoke", *TINY, f"hydra/launcher={launcher}", f"results_dir={tmp_path}/{launcher}",
                   f"hydra.sweep.dir={tmp_path}/sweep-{launcher}"], cwd=tmp_path)
        assert res.returncode == 0, res.stderr[-3000:]
        runs[launcher] = res
    assert store_digest(tmp_path / "joblib") == store_digest(tmp_path / "cores")
    lines = [line.split("[")[0].split()[1] for line in runs["cores"].stdout.splitlines() if line.startswith("computed")]
    assert lines == ["QL", "CTQL", "pCTQL", "QL", "pCTQL"]
    # each job has Hydra's output folder: its config, its overrides, its log
    for num in range(5):
        job = tmp_path / "sweep-cores" / str(num)
        assert OmegaConf.load(job / ".hydra" / "overrides.yaml")[0] == f"cell={num}"
        assert "[INFO] - wrote " in (job / "__main__.log").read_text()


@pytest.mark.parametrize("args,message", [
    (["jobs=2"], "error: jobs=2 is not allowed: expected null in a multirun through hydra/launcher=cores"),
    (["hydra.launcher.n_jobs=0"], "error: hydra.launcher.n_jobs=0 is not allowed: expected -1 (every core)"),
])
def test_cores_refuses_before_any_job_runs(args, message, tmp_path):
    res = cli(["-m", "agent=ql,ctql", *TINY, *args, f"results_dir={tmp_path}/s", f"hydra.sweep.dir={tmp_path}/sw"],
              cwd=tmp_path, timeout=60)
    assert res.returncode == 2 and res.stderr.strip() == res.stderr.strip().splitlines()[0], res.stderr
    assert res.stderr.startswith(message), res.stderr
    assert not [p for p in (tmp_path / "s").iterdir() if not p.name.startswith(".")]
    assert not list((tmp_path / "sw").glob("*/.hydra"))  # no job ran


def test_a_session_that_fails_in_the_pool_raises_its_own_error(tmp_path):
    """A session whose numbers are not finite (a plant no validated config gives), computed in a pool worker:
    taking it raises the runner's NonFiniteError with its one-line message, as computing it inline does."""
    import numpy as np

    from ctrl_exp.agents import Setup
    from ctrl_exp.plants.pendulum import Pendulum
    from ctrl_exp.pool import SessionPool
    from ctrl_exp.runner import NonFiniteError

    plant = Pendulum()
    object.__setattr__(plant, "g", float("nan"))
    bad, good = Setup(agent="ql", episodes=5, steps=20, n_minus=10), Setup(agent="ql", episodes=5, steps=20, n_minus=10)
    object.__setattr__(bad, "plant", plant)
    pool = SessionPool(2)
    pool.submit(tmp_path, "good", good, 0, 2, np.empty((0, 4)))
    (future,), _ = pool.take(tmp_path, "bad", bad, 0, 1, np.empty((0, 4)))
    with pytest.raises(NonFiniteError, match=r"QL \(distance\), session 0: episode 1 has J = nan"):
        future.result()
    futures, alone = pool.take(tmp_path, "good", good, 0, 2, np.empty((0, 4)))
    assert [f.result().session for f in futures] == [0, 1] and alone is None  # QL has no tutor to evaluate
    pool.close()
