"""The Hydra runner and the results store, end to end in subprocesses (as users run them)."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pyarrow.parquet as pq
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from ctrl_exp.agents import Reward, Setup, train
from ctrl_exp.config import CONF_DIR, build_setup, options, setup_configs

from .helpers import TINY, cli, in_process, part_table, store_digest


@pytest.mark.parametrize("experiment", sorted(p.stem for p in (CONF_DIR / "experiment").glob("*.yaml")))
def test_every_experiment_preset_composes_and_validates(experiment):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[f"experiment={experiment}"])
        configs = setup_configs(cfg, [f"experiment={experiment}"])
    options(configs[0])
    setups = [build_setup(c) for c in configs]
    assert setups
    if experiment == "paper_euler":
        assert len(setups) == 13 and all(s.plant.integrator == "euler" for s in setups)
    if experiment == "paper":
        assert all(s.plant.integrator == "semi_implicit" for s in setups)
        assert len(setups) == 13 and all((s.episodes, s.steps) == (10000, 400) for s in setups)
        assert [s.agent for s in setups].count("pctql") == 10 and cfg.sessions == 10
        assert cfg.robustness.setups == 1000


def test_defaults_are_the_paper():
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config")
        poles = compose(config_name="config", overrides=["tutor=poles"])
    (c,) = setup_configs(cfg)
    s = build_setup(c)
    assert (s.agent, s.omega, s.reward.name, s.episodes, s.steps) == ("pctql", 0.01, "distance", 10000, 400)
    assert cfg.sessions == 10 and s.k == (5.83, 1.83) and s.plant.integrator == "semi_implicit"
    assert np.allclose(build_setup(setup_configs(poles)[0]).k, [5.8333, 1.8333], atol=1e-4)


COMPOSED = [[], ["agent=ql"], ["experiment=paper", "cell=3", "sessions=2"],
            ["experiment=paper", "agent=ql", "omega=0.5", "reward=gym"], ["+learning.extra=1"], ["~learning.q_init"],
            ["tutor=energy", "tutor.switch_angle=0.3"],
            ["env.m=2.0", "agent=ctql", "agent.eps_rl=0.1"], ["experiment=smoke", "sessions=5", "robustness.setups=3"],
            ["reward=gym", "reward.velocity_weight=0.3"], ["discretization.angles=[-3.14,0,3.14]"],
            ["omega=0.2", "omega=0.3"], ["hydra.job.name=x", "seed=4"]]
REFUSED = [["reward=gym", "reward.prize=3"], ["learning.gama=1"], ["agent=nope"], ["sessions=1,2"], ["~learning.nope"],
           ["+omega=1"]]


def test_cached_compose_is_hydras_compose():
    """config.cached_compose (a sweep's jobs share their config groups' composition) gives compose's config, and
    compose's error, for every kind of override; twice in a row (the second from the cache) too."""
    from hydra.errors import HydraException

    from ctrl_exp.config import cached_compose

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        for overrides in COMPOSED:
            want = compose(config_name="config", overrides=overrides)
            for _ in range(2):
                got = cached_compose("config", overrides)
                assert got == want and OmegaConf.to_yaml(got) == OmegaConf.to_yaml(want), overrides
                assert OmegaConf.is_struct(got)
        for overrides in REFUSED:
            with pytest.raises(HydraException) as want:
                compose(config_name="config", overrides=overrides)
            for _ in range(2):
                with pytest.raises(type(want.value)) as got:
                    cached_compose("config", overrides)
                assert str(got.value) == str(want.value), overrides


@pytest.fixture(scope="module")
def smoke_store(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("smoke")
    res = cli(["-m", "experiment=smoke", *TINY, f"results_dir={tmp}/store", f"hydra.sweep.dir={tmp}/sweep"],
              cwd=tmp)
    assert res.returncode == 0, res.stderr[-3000:]
    return tmp / "store", res


def test_without_the_hydra_compat_a_multirun_gives_the_same_store(smoke_store, tmp_path):
    """CTRL_EXP_HYDRA_SHORTCUTS=0: Hydra's public path composes every config (as on a Hydra whose internals
    differ), and the smoke multirun's store is the same bytes."""
    import os
    import subprocess
    import sys

    from ctrl_exp import hydra_compat

    store, _ = smoke_store
    res = subprocess.run([sys.executable, "-m", "ctrl_exp", "-m", "experiment=smoke", *TINY,
                          f"results_dir={tmp_path}/store", f"hydra.sweep.dir={tmp_path}/sweep"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=240,
                         env=dict(os.environ, **{hydra_compat.SWITCH: "0"}))
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.count("computed") == 5 and store_digest(tmp_path / "store") == store_digest(store)


def test_the_hydra_compat_switch_off_and_refuse_an_internal_of_another_signature(monkeypatch):
    from ctrl_exp import hydra_compat

    assert hydra_compat.apply_overrides() is not None  # hydra-core 1.3: the internal is there
    hydra_compat._internal.cache_clear()
    monkeypatch.setenv(hydra_compat.SWITCH, "0")
    assert hydra_compat.apply_overrides() is None and hydra_compat.overrides_dirname() is None
    assert hydra_compat.is_group(object(), "agent") is None
    monkeypatch.delenv(hydra_compat.SWITCH)
    hydra_compat._internal.cache_clear()
    assert hydra_compat._internal("hydra._internal.config_loader_impl", "ConfigLoaderImpl.load_configuration",
                                     ("self", "config_name")) is None  # a signature other than the one written for
    assert hydra_compat._internal("hydra._internal", "no_such_thing") is None
    hydra_compat._internal.cache_clear()


def test_smoke_multirun_through_cores(smoke_store):
    store, res = smoke_store
    assert "ctrl-exp cores launcher: 5 jobs" in res.stderr  # the default launcher ran the jobs
    # stdout holds the result lines alone; Hydra's own lines (the launcher's, each job's "#3 : ...") are on stderr
    assert [line.split()[0] for line in res.stdout.splitlines()] == ["computed"] * 5, res.stdout
    assert "[HYDRA] \t#4 : cell=4 experiment=smoke" in res.stderr
    dirs = sorted(d for d in store.iterdir() if not d.name.startswith("."))
    assert len(dirs) == 5 and res.stdout.count("computed") == 5
    d = next(d for d in dirs if d.name.startswith("pctql-distance"))
    ep = part_table(d, "episodes")
    assert list(ep.columns) == ["agent", "reward", "omega", "beta", "session", "episode", "J",
                                "tutor_fraction", "goal", "settling_step"]
    assert len(ep) == 2 * 30 and ep.episode.min() == 1 and ep.episode.max() == 30
    assert (ep.omega == 0.01).all() and np.allclose(ep.beta, 1 - 0.01 / 0.97)
    # the stored numbers are the engine's numbers for that set-up and session
    setup = Setup(agent="pctql", omega=0.01, reward=Reward("distance"), episodes=30, steps=50, n_minus=30)
    again = train(setup, seed=0, session=1)
    assert np.array_equal(ep[ep.session == 1].J.to_numpy(), again.j)
    q = np.load(d / "sessions" / "00001" / "q.npy")
    assert q.shape == (38, 37, 25) and np.array_equal(q, again.q)
    ctl = part_table(d, "control")
    assert len(ctl) == 2 * 6 and (ctl.setup == "nominal").sum() == 2
    assert list(ctl.columns) == ["session", "setup", "m", "l", "theta0", "theta_dot0", "k_g", "e_g_over_xmax",
                                 "goal"]
    assert ctl.loc[~ctl.goal, "k_g"].isna().all()
    tr = part_table(d, "trajectories")
    assert len(tr) == 2 * 51 and tr.theta.iloc[0] == -np.pi and np.isnan(tr.u.iloc[50])
    meta = json.loads((d / "meta.json").read_text())
    assert meta["versions"]["numba"] and not {"git_commit", "wall_seconds", "host", "started_utc"} & set(meta)
    provenance = json.loads((store / ".provenance" / f"{d.name}.json").read_text())  # run to run: not hashed
    (write,) = provenance["writes"]  # one write: sessions 0 and 1
    assert {"git_commit", "host", "started_utc", "wall_seconds", "session_seconds", "workers"} <= set(write)
    assert write["sessions"] == [0, 1] and set(write["session_seconds"]) == {"0", "1"}
    ql = next(d for d in dirs if d.name.startswith("ql-distance"))
    assert part_table(ql, "episodes").omega.isna().all()


def test_job_logs_have_the_notices_and_stdout_the_results(smoke_store):
    store, res = smoke_store
    # stdout: the result lines (and Hydra's own launcher lines); what each job did is in its log file
    results = [line for line in res.stdout.splitlines() if not line.startswith("[")]
    assert len(results) == 5 and all(line.startswith("computed ") for line in results), res.stdout
    assert "computing" not in res.stdout + res.stderr and "INFO" not in res.stderr
    logs = sorted((store.parent / "sweep").glob("*/*.log"))
    assert len(logs) == 5
    for path in logs:
        text = path.read_text()
        assert "[INFO] - computing " in text and " 2 session(s) x 30 episodes x 50 steps" in text, text
        assert "[INFO] - wrote " in text and "[INFO] - computed " in text, text
        (line,) = [x for x in text.splitlines() if "[INFO] - computed " in x]
        assert line.split("[INFO] - ", 1)[1] in results


def test_rerun_skips_and_force_recomputes(smoke_store, tmp_path):
    store, _ = smoke_store
    before = store_digest(store)
    res = cli(["experiment=smoke", *TINY, f"results_dir={store}"], cwd=tmp_path)
    assert res.returncode == 0 and res.stdout.count("stored") == 5 and "computed" not in res.stdout
    res = cli(["experiment=smoke", "cell=0", *TINY, f"results_dir={store}", "force=true"], cwd=tmp_path)
    assert res.returncode == 0 and res.stdout.count("computed") == 1
    assert store_digest(store) == before


def test_omega_does_not_split_ctql(tmp_path):
    res = cli(["-m", "agent=ctql,pctql", "omega=0.001,0.01", *TINY, f"results_dir={tmp_path}/s",
               f"hydra.sweep.dir={tmp_path}/sweep"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    names = sorted(p.name for p in (tmp_path / "s").iterdir() if not p.name.startswith("."))
    assert [n.rsplit("-", 1)[0] for n in names] == ["ctql-distance", "pctql-distance-w0.001", "pctql-distance-w0.01",
                                                    "ql-distance"]  # and their baseline, once
    ctql_lines = [line for line in res.stdout.splitlines() if "CTQL" in line and "pCTQL" not in line]
    assert len(ctql_lines) == 2 and sum(line.startswith("computed") for line in ctql_lines) == 1


def test_one_job_and_two_jobs_give_identical_stores(tmp_path):
    for jobs in (1, 2):
        res = cli(["experiment=smoke", *TINY, f"jobs={jobs}", f"results_dir={tmp_path}/j{jobs}"], cwd=tmp_path)
        assert res.returncode == 0, res.stderr[-2000:]
    assert store_digest(tmp_path / "j1") == store_digest(tmp_path / "j2")


@pytest.mark.slow
def test_sigkill_midway_then_rerun_equals_uninterrupted(tmp_path):
    args = ["experiment=smoke", "sessions=2", "episodes=20000", "steps=100", "metrics.n_minus=60",
            "robustness.setups=5", "progress=false", "jobs=1"]
    killed = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "ctrl_exp", *args, f"results_dir={killed}"], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if killed.is_dir() and any(not p.name.startswith(".") for p in killed.iterdir()):
            break
        time.sleep(0.01)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    visible = [p for p in killed.iterdir() if not p.name.startswith(".")]
    assert 1 <= len(visible) < 5
    for d in visible:  # what looks complete is complete
        assert {f.name for f in d.iterdir()} == {"config.yaml", "meta.json", "manifest.json", "sessions"}
        for part in (d / "sessions").iterdir():
            assert {f.name for f in part.iterdir()} == {"episodes.parquet", "control.parquet", "trajectories.parquet",
                                                        "q.npy", "manifest.json"}
    res = cli([*args, f"results_dir={killed}"], cwd=tmp_path)
    assert res.returncode == 0 and res.stdout.count("computed") == 5 - len(visible)
    assert not list(killed.glob(".tmp-*"))  # the killed run's temporary folder was cleaned up
    res = cli([*[a for a in args if a != "jobs=1"], "jobs=2", f"results_dir={tmp_path}/whole"], cwd=tmp_path)
    assert res.returncode == 0
    assert store_digest(killed) == store_digest(tmp_path / "whole")


@pytest.mark.slow
def test_submitit_local_gives_the_joblib_store(smoke_store, tmp_path):
    store, _ = smoke_store
    res = cli(["-m", "experiment=smoke", "hydra/launcher=local", *TINY, f"results_dir={tmp_path}/store",
               f"hydra.sweep.dir={tmp_path}/sweep"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "Submitit" in res.stderr + res.stdout or (tmp_path / "sweep" / ".submitit").is_dir()
    assert store_digest(tmp_path / "store") == store_digest(store)


@pytest.mark.parametrize("args,message", [
    (["agent=sarsa"], "error: agent=sarsa is not allowed: expected one of ['ctql', 'pctql', 'ql']"),
    (["reward=sparse"], "error: reward=sparse is not allowed"),
    (["-m", "omega=0.01,0.99"], "error: omega=0.99 is not allowed: expected a number in [0, 1 - eps_c]"),
    (["sessions=0"], "error: sessions=0 is not allowed: expected an integer in [1, 10000]"),
    (["episodes=-5"], "error: episodes=-5 is not allowed"),
    (["steps=0"], "error: steps=0 is not allowed"),
    (["results_dir=/proc/ctrl-exp"], "error: results_dir=/proc/ctrl-exp is not allowed: expected a writable"),
    (["experiment=nope"], "error: experiment=nope is not allowed"),
    (["tutor.eps_c=1.5"], "error: tutor.eps_c=1.5 is not allowed"),
    (["jobs=0"], "error: jobs=0 is not allowed: expected null, -1 or an integer >= 1"),
    (["-m", "hydra/launcher=nope"], "error: hydra/launcher=nope is not allowed: expected one of ['basic', 'cores'"),
    (["robustness.perturbation=1.2"], "error: robustness.perturbation=1.2 is not allowed: expected a number in [0, 1)"),
    (["discretization.actions=[0,-1]"], "error: discretization.actions=[0,-1] is not allowed"),  # as written
    (["discretization.angles=[-1,0,1]"], "error: discretization.angles=[-1,0,1] is not allowed: expected a grid "
                                         "from -pi to pi"),
    # an action beyond the plant's bound would be clipped to it: the same torque under another store key
    (["discretization.actions=[-5,0,5]"], "error: discretization.actions=[-5,0,5] is not allowed: expected actions "
                                          "within the pendulum's bound [-2, 2] (the plant clips a larger one to it; "
                                          "env.max_torque sets the bound)"),
    (["env=cartpole", "discretization.actions=[-50,0,50]"], "error: discretization.actions=[-50,0,50] is not "
                                                            "allowed: expected actions within the cartpole's bound "
                                                            "[-10, 10]"),
])
def test_bad_input_one_line_nonzero_exit(args, message, tmp_path, monkeypatch):
    from ctrl_exp.__main__ import cli as entry

    res = in_process(entry, [*args, f"hydra.sweep.dir={tmp_path}/sweep", *(["results_dir=" + str(tmp_path / "s")]
                     if not any(a.startswith("results_dir") for a in args) else [])], tmp_path, monkeypatch)
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [res.stderr.strip()] and res.stderr.startswith(message), res.stderr
    assert "Traceback" not in res.stderr + res.stdout
    assert not (tmp_path / "s").exists() or not any(p for p in (tmp_path / "s").iterdir() if p.name[0] != ".")


def test_bad_input_in_its_own_process_is_one_line_and_exit_2(tmp_path):
    """The refusals above, called in the test's process, end as the command does: here the command itself."""
    res = cli(["-m", "omega=0.01,0.99", f"hydra.sweep.dir={tmp_path}/sweep", f"results_dir={tmp_path}/s"],
              cwd=tmp_path, timeout=60)
    expected = "error: omega=0.99 is not allowed: expected a number in [0, 1 - eps_c] = [0, 0.97]\n"
    assert res.returncode == 2 and res.stderr == expected, res.stderr
    assert res.stdout == "" and not (tmp_path / "s").exists()


def test_corrupt_parquet_is_one_line_and_store_untouched(smoke_store, tmp_path):
    import shutil
    store = tmp_path / "store"
    shutil.copytree(smoke_store[0], store)
    victim = next(d for d in store.iterdir() if d.name.startswith("ql-distance")) / "sessions/00000/episodes.parquet"
    victim.write_bytes(b"PAR1 this is not parquet")
    before = store_digest(store)
    res = cli(["experiment=smoke", *TINY, f"results_dir={store}"], cwd=tmp_path)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    line = res.stderr.strip()
    assert line.startswith("error: results store: ") and "episodes.parquet" in line and "\n" not in line
    assert store_digest(store) == before


@pytest.mark.parametrize("launcher,target,n_jobs", [
    (None, "hydra_plugins.ctrl_exp_launcher.cores_launcher.CoresLauncher", "null"),
    ("joblib", "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher", -1),
    ("slurm", "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher", None),
    ("local", "hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher", None),
])
def test_launcher_configs_compose(launcher, target, n_jobs):
    overrides = [] if launcher is None else [f"hydra/launcher={launcher}"]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=overrides, return_hydra_config=True)
    assert cfg.hydra.launcher._target_ == target
    if n_jobs is not None:  # cores: as many workers as the work pays for; joblib: every core
        assert cfg.hydra.launcher.n_jobs == (None if n_jobs == "null" else n_jobs)
    if launcher == "slurm":
        assert cfg.hydra.launcher.timeout_min == 120 and cfg.hydra.launcher.mem_gb == 4


def test_stale_folders_of_dead_processes_are_tidied(smoke_store, tmp_path):
    """A run killed inside write_setup: its unfinished folder goes, a set-up moved aside comes back."""
    import shutil
    import socket

    from ctrl_exp import store as st
    store = tmp_path / "store"
    shutil.copytree(smoke_store[0], store)
    before = {p.name for p in store.iterdir() if not p.name.startswith(".")}
    victim = sorted(before)[0]
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True).stdout.strip()
    host = socket.gethostname().replace("-", "_")
    os.rename(store / victim, store / f".old-{victim}-{host}-{dead}-abcdef12")  # killed between the renames
    (store / f".tmp-{victim}-{host}-{dead}-12345678").mkdir()
    alive = store / f".tmp-{victim}-{host}-{os.getpid()}-87654321"  # a live process's folder stays
    alive.mkdir()
    st.prepare(store)
    assert {p.name for p in store.iterdir() if not p.name.startswith(".")} == before
    assert sorted(p.name for p in store.glob(".tmp-*")) == [alive.name] and not list(store.glob(".old-*"))


def test_store_columns_are_pyarrows_own_and_read_back(tmp_path):
    """The store builds its columns from their buffers (no pandas): the arrays pyarrow's own pa.array gives,
    nulls, booleans and strings included, and read_columns returns the numpy arrays written."""
    import pyarrow as pa

    from ctrl_exp import store

    rng = np.random.default_rng(3)
    ints = rng.integers(-5, 5, 37).astype(np.int32)
    floats = np.append(rng.standard_normal(36), np.nan)
    flags = rng.random(37) < 0.4
    strided = rng.standard_normal((37, 3))[:, 1]  # a column of a design: not contiguous
    missing = ints < 0
    cases = [(store.column(ints), pa.array(ints)), (store.column(floats), pa.array(floats)),
             (store.column(flags), pa.array(flags)), (store.column(strided), pa.array(np.array(strided))),
             (store.column(ints, missing=missing), pa.array(ints, mask=missing, type=pa.int32())),
             (store.column(floats, missing=missing), pa.array(floats, mask=missing, type=pa.float64())),
             (store.strings(["ql", "pctql", "", "ω=0.1"]), pa.array(["ql", "pctql", "", "ω=0.1"], pa.string()))]

    def same(a, b):  # Arrow's equals says NaN != NaN
        a.validate(full=True)
        values = [x.drop_null().to_numpy(zero_copy_only=False) for x in (a, b)]
        return (a.type == b.type and a.is_null().to_pylist() == b.is_null().to_pylist()
                and np.array_equal(*values, equal_nan=values[0].dtype.kind == "f"))

    for ours, theirs in cases:
        assert same(ours, theirs), (ours, theirs)
    table = store.table({"i": ints, "f": floats, "b": flags, "s": ["x"] * 37, "n": store.column(ints, missing)})
    ref = pa.table({"i": ints, "f": floats, "b": flags, "s": pa.array(["x"] * 37, pa.string()),
                    "n": pa.array(ints, mask=missing, type=pa.int32())})
    assert table.schema == ref.schema and all(same(table[c].chunk(0), ref[c].chunk(0)) for c in table.column_names)
    for name, t in (("ours", table), ("ref", ref)):
        pq.write_table(t, tmp_path / f"{name}.parquet", compression="zstd")
    assert (tmp_path / "ours.parquet").read_bytes() == (tmp_path / "ref.parquet").read_bytes()
    back = store.read_columns(tmp_path, "ours", {"i": pa.int32(), "f": pa.float64(), "b": pa.bool_()})
    assert back["i"].dtype == np.int32 and np.array_equal(back["i"], ints)
    assert np.array_equal(back["f"], floats, equal_nan=True) and np.array_equal(back["b"], flags)
    with pytest.raises(store.StoreError, match=f"column n is int32 with {int(missing.sum())} null"):
        store.read_columns(tmp_path, "ours", {"n": pa.int32()})
    with pytest.raises(store.StoreError, match="column i is int32 with 0 null.*where the store writes double"):
        store.read_columns(tmp_path, "ours", {"i": pa.float64()})
    with pytest.raises(store.StoreError, match=r"lacks the columns \['x'\]"):
        store.read_columns(tmp_path, "ours", {"i": pa.int32(), "x": pa.int32()})


def _rewrite(path, fn):
    pq.write_table(fn(pq.read_table(path)), path)


def _set(table, name, values):
    import pyarrow as pa
    return table.set_column(table.schema.get_field_index(name), name, pa.array(values))


@pytest.mark.parametrize("damage,needle", [
    (lambda t: t.drop(["goal"]), r"lacks the columns \['goal'\]"),
    (lambda t: t.slice(0, 0), "the episodes of sessions 0-1 are not 30 rows each"),
    (lambda t: t.slice(0, 20), "the episodes of sessions 0-1 are not 30 rows each"),
    (lambda t: _set(t, "session", np.ones(30, dtype=np.int32)), "the episodes of sessions 0-1 are not 30 rows each"),
    (lambda t: _set(t, "session", t.column("session").to_numpy().astype(float)), "column session is double"),
    (lambda t: _set(t, "goal", t.column("goal").to_numpy().astype(np.int64)), "column goal is int64"),
    (lambda t: _set(t, "J", np.where(np.arange(30) == 7, np.nan, t.column("J").to_numpy())), "J holds NaN or inf"),
    (lambda t: _set(t, "J", np.full(30, np.inf)), "J holds NaN or inf"),
])
def test_a_damaged_stored_set_up_is_never_summarised(smoke_store, tmp_path, damage, needle):
    """The result line of a stored set-up reads its episodes back: damage there is named, never summed."""
    from ctrl_exp import store
    from ctrl_exp.runner import summary_line

    src = next(d for d in smoke_store[0].iterdir() if d.name.startswith("ctql-"))  # TINY: 2 x 30
    victim = tmp_path / src.name
    shutil.copytree(src, victim)
    assert "CTQL" in summary_line(victim, 2)  # whole, it is summarised
    _rewrite(victim / "sessions" / "00000" / "episodes.parquet", damage)
    with pytest.raises(store.StoreError, match=f"results store: {victim}.*: .*{needle}"):
        summary_line(victim, 2)
    with pytest.raises(store.StoreError, match="sessions/00000/episodes.parquet: .*manifest"):
        store.check_stored(victim, [0, 1], hashes=True)  # and its manifest says so before anything reads it



def test_a_run_and_a_stored_rerun_never_import_pandas(tmp_path):
    """pandas costs a small command ~0.4 s: writing a set-up and printing its summary must not need it."""
    probe = ("import atexit, runpy, sys\n"
             "atexit.register(lambda: print('pandas imported:', 'pandas' in sys.modules, file=sys.stderr))\n"
             "sys.argv = ['ctrl_exp', *sys.argv[1:]]\n"
             "runpy.run_module('ctrl_exp', run_name='__main__')\n")
    args = ["agent=ctql", "sessions=1", "episodes=10", "steps=10", "metrics.n_minus=5", "robustness.setups=2",
            "progress=false", f"results_dir={tmp_path}/r", f"hydra.run.dir={tmp_path}/h"]
    for expected in ("computed", "stored"):
        res = subprocess.run([sys.executable, "-c", probe, *args], cwd=tmp_path, capture_output=True, text=True,
                             timeout=240)
        assert res.returncode == 0, res.stderr[-2000:]
        assert res.stdout.startswith(expected) and "pandas imported: False" in res.stderr, res.stderr[-2000:]


@pytest.mark.parametrize("value, n", [("pctql", 100_000), ("", 5), ("ω é", 3), ("ql", 0)])
def test_repeated_strings_are_the_listed_strings_buffers(value, n):
    """The store's constant string columns: the same Arrow buffers (so the same Parquet bytes) as the list."""
    from ctrl_exp import store

    fast, listed = store.repeated(value, n), store.strings([value] * n)
    assert fast.equals(listed) and fast.to_pylist() == [value] * n
    assert [b and b.to_pybytes() for b in fast.buffers()] == [b and b.to_pybytes() for b in listed.buffers()]
