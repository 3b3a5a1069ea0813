"""The DVC pipeline as its users drive it: params, metrics, plots and experiments; outputs whose bytes are a
function of the configuration and the code, so that a fresh clone's ``dvc repro`` leaves git clean.

The slow tests run the smoke pipeline in a scratch copy of the repository (its git files, a new git repo) with
tiny sizes set in its params.yaml, the way ``dvc exp run -S`` sets them."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from ctrl_exp import pipeline, report
from ctrl_exp.report import exports

from .helpers import ROOT, TINY, cli, store_digest, synthetic_store

ITEMS = ("paper", "paper_euler", "smoke")
# the scratch pipeline's sizes: seconds per set-up (E_t is censored at these sizes; J_avg is not)
SCRATCH = {"episodes": 200, "steps": 100, "metrics": {"n_minus": 50}, "robustness": {"setups": 5}}
DVC = shutil.which("dvc", path=str(Path(sys.executable).parent)) or shutil.which("dvc")
needs_dvc = pytest.mark.skipif(DVC is None, reason="dvc is not installed (it is in the test extra)")


def _leaves(d, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _leaves(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


# ---- params.yaml -> Hydra overrides -----------------------------------------------------------------------
def test_params_become_hydra_overrides_in_order_nulls_dropped():
    params = {"sessions": 2, "episodes": None, "learner": "sarsa", "robustness": {"setups": 5, "seed": None},
              "env": {"integrator": "euler", "m": 1.25}, "tutor": {"model": {"l": 1.3}, "k": [5.83, 1.83]},
              "force": True, "title": "two words", "odd": "null", "learning": {"gamma": 1e-05}}
    assert pipeline.overrides(params) == [
        "sessions=2", "learner=sarsa", "robustness.setups=5", "env.integrator=euler", "env.m=1.25",
        "++tutor.model.l=1.3", "++tutor.k=[5.83,1.83]", "force=true", "title='two words'", "odd='null'",
        "learning.gamma=1e-05"]  # a key -S +... added below a section: ++ (the preset's option may lack it)
    assert pipeline.overrides({}) == [] and pipeline.overrides(None) == []


def test_committed_params_override_nothing_and_name_real_keys():
    """The committed pipeline runs the presets as they are; every key of params.yaml exists in conf/."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from ctrl_exp.config import CONF_DIR
    assert pipeline.read(ROOT / "params.yaml") == []
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["experiment=smoke"])
    for key, value in _leaves(params):
        assert value is None, key
        assert OmegaConf.select(cfg, key, default="<absent>") != "<absent>", f"params.yaml: {key} is not in conf/"
    assert [k for k, _ in _leaves(params)] == list(pipeline.COMMITTED)  # the keys passed as plain overrides


def test_pipeline_command_appends_the_overrides(tmp_path):
    (tmp_path / "params.yaml").write_text("sessions: 2\nrobustness:\n  setups: null\n")
    cmd = pipeline.command(["-m", "experiment=smoke"], tmp_path / "params.yaml")
    assert cmd == [sys.executable, "-m", "ctrl_exp", "-m", "experiment=smoke", "sessions=2"]
    assert pipeline.command(["x=1"], tmp_path / "absent.yaml")[3:] == ["x=1"]


def test_a_key_added_with_a_plus_reaches_the_grid_cells_that_read_it(tmp_path):
    """dvc exp run -S +agent.state_threshold=0.1 report@smoke: the smoke preset's option (pCTQL) lacks the key, its
    CTQL cell has it: the pipeline's ++ passes the command's check (a plain override failed in Hydra)."""
    from ctrl_exp.preflight import preflight
    (tmp_path / "params.yaml").write_text("agent:\n  state_threshold: 0.1\nreward:\n  torque_weight: 0.01\n")
    extra = pipeline.read(tmp_path / "params.yaml")
    assert extra == ["++agent.state_threshold=0.1", "++reward.torque_weight=0.01"]
    preflight(["-m", "experiment=smoke", *TINY, f"results_dir={tmp_path}/s", f"hydra.sweep.dir={tmp_path}/m", *extra],
              "config")
    with pytest.raises(SystemExit):  # plain, as before: Hydra's composition of the preset fails
        preflight(["-m", "experiment=smoke", *TINY, f"results_dir={tmp_path}/s2", "agent.state_threshold=0.1"],
                  "config")


# ---- the store: run-to-run facts apart --------------------------------------------------------------------
def test_two_runs_give_byte_identical_setup_folders_provenance_apart(tmp_path):
    """meta.json included: timings, host, workers and the git commit are in <store>/.provenance/<key>.json."""
    for jobs in (1, 2):
        res = cli(["agent=ctql", *TINY, "baseline=false", f"jobs={jobs}", f"results_dir={tmp_path}/j{jobs}",
                   f"hydra.run.dir={tmp_path}/h{jobs}"], cwd=tmp_path)
        assert res.returncode == 0, res.stderr[-2000:]
    one, two = store_digest(tmp_path / "j1"), store_digest(tmp_path / "j2")
    assert one == two and len(one) == 1
    (key,) = one
    assert "meta.json" in one[key]
    meta = json.loads((tmp_path / "j1" / key / "meta.json").read_text())
    assert not {"git_commit", "host", "started_utc", "wall_seconds", "session_seconds", "workers"} & set(meta)
    assert meta["versions"]["numpy"] and meta["label"] == "CTQL"
    files = [json.loads((tmp_path / j / ".provenance" / f"{key}.json").read_text()) for j in ("j1", "j2")]
    assert all(f["key"] == key and len(f["writes"]) == 1 for f in files)
    prov = [f["writes"][0] for f in files]
    assert [p["workers"] for p in prov] == [1, 2] and all(p["sessions"] == [0, 1] for p in prov)
    assert all({"git_commit", "host", "started_utc", "wall_seconds", "session_seconds"} <= set(p) for p in prov)
    assert len(prov[0]["session_seconds"]) == 2
    ignored = (ROOT / ".dvcignore").read_text().split()
    assert "/outputs/store/*/.provenance/" in ignored and "/outputs/store/*/.locks/" in ignored


# ---- the report's exports ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    """QL and pCTQL with the distance reward (E_t = 40 in two sessions, the third censored), QL with gym."""
    tmp = tmp_path_factory.mktemp("learned")
    e = 1200
    rng = np.random.default_rng(3)
    j = 100 + rng.standard_normal((3, e)).cumsum(axis=1) * 0.1
    goal = np.zeros((3, e), bool)
    goal[:2, 9:] = True
    specs = [("ql", "distance", 0.01, j, goal), ("pctql", "distance", 0.01, j + 2, goal),
             ("ql", "gym", 0.01, -j, goal)]
    return synthetic_store(tmp / "store", specs, episodes=e)


def test_exports_are_the_report_s_numbers_and_the_same_bytes_twice(learned, tmp_path):
    page = report.build(learned, tmp_path / "a", name="r", figures=[])  # the exports do not depend on them
    report.build(learned, tmp_path / "b", name="r", figures=[])
    files = exports.paths(tmp_path / "a", "r")
    assert [f.name for f in files] == ["r.metrics.json", "r.curves.csv", "r.setups.csv"]
    for f in files:
        assert f.read_bytes() == (tmp_path / "b" / f.name).read_bytes(), f.name
    summary = pd.read_csv(page.parent / "r" / "summary.csv")
    metrics = json.loads(files[0].read_text())
    assert list(metrics) == ["ql-distance", "pctql-distance-w0.01", "ql-gym"]
    for name, entry in metrics.items():
        key = next(k for k in summary.key.unique() if k.rsplit("-", 1)[0] == name)
        rows = summary[summary.key == key].set_index("metric")
        assert entry == pytest.approx({"E_t": rows.loc["E_t", "mean"], "J_avg": rows.loc["J_avg", "mean"],
                                       "J_avg_t": rows.loc["J_avg_t", "mean"], "censored": 1, "sessions": 3})
    assert metrics["ql-distance"]["E_t"] == 40.0
    curves = pd.read_csv(files[1])
    assert list(curves.columns) == ["reward", "setup", "label", "episode", "J"]
    labels = {sd.key.rsplit("-", 1)[0]: sd.label for sd in report.load(learned)[0]}
    assert all(curves.label == curves.setup.map(labels))  # the page's name of each set-up
    ql = curves[curves.setup == "ql-distance"]
    assert len(ql) <= exports.CURVE_POINTS + 2 and ql.episode.iloc[0] == 1 and ql.episode.iloc[-1] == 1200
    setups, _ = report.load(learned)
    sd = next(s for s in setups if s.key.startswith("ql-distance"))
    expected = sd.episodes.groupby("episode").J.mean().rolling(100, min_periods=1).mean()
    assert np.allclose(ql.J, expected.loc[ql.episode].to_numpy(), rtol=1e-5)  # as the figure's curve
    table = pd.read_csv(files[2])
    assert list(table.columns) == ["reward", "setup", "key", "label", "metric", "mean", "ci_low", "ci_high",
                                   "n_value", "n"]
    assert all(table.label == table.setup.map(labels))
    # the whole folder name joins the export with summary.csv, row for row
    joined = table.merge(summary, on=["key", "metric"], suffixes=("", "_summary"), validate="one_to_one")
    assert len(joined) == len(table) and np.allclose(joined["mean"], joined["mean_summary"], equal_nan=True)
    assert len(table) == 9 and set(table.metric) == {"E_t", "J_avg", "J_avg_t"}
    assert table[(table.setup == "ql-gym") & (table.metric == "E_t")].n_value.item() == 2


def test_exports_keep_whole_folder_names_when_two_set_ups_share_one(tmp_path):
    e = 40
    j = 100 + np.zeros((2, e))
    store = synthetic_store(tmp_path / "s", [("ql", "distance", 0.01, j, j > 0)], episodes=e)
    synthetic_store(store, [("ql", "distance", 0.01, j[:, :30], j[:, :30] > 0)], episodes=30)
    setups, _ = report.load(store)
    names = exports.names(setups)
    assert sorted(names.values()) == sorted(sd.key for sd in setups)  # ql-distance twice: the whole names


def test_dvc_yaml_declares_the_exports_and_git_keeps_them():
    """The report stage's metrics and plots are the exports' paths, committed (not ignored) for each item."""
    dvc = yaml.safe_load((ROOT / "dvc.yaml").read_text())
    assert list(dvc["stages"]["sweep"]["foreach"]) == list(ITEMS) == list(dvc["stages"]["report"]["foreach"])
    do = dvc["stages"]["report"]["do"]
    declared = [next(iter(m)) for m in do["metrics"]] + [next(iter(p)) for p in do["plots"]]
    assert declared == [str(p).replace("NAME", "${item}") for p in exports.paths(Path("reports"), "NAME")]
    for entry in do["metrics"] + do["plots"]:
        assert next(iter(entry.values()))["cache"] is False
    for entry in do["plots"]:
        props = next(iter(entry.values()))
        template = ROOT / ".dvc" / "plots" / f"{props['template']}.json"
        assert template.is_file() and "<DVC_METRIC_DATA>" in template.read_text()
    paths = [str(p) for item in ITEMS for p in exports.paths(Path("reports"), item)]
    res = subprocess.run(["git", "check-ignore", "--no-index", *paths, "reports/smoke.html", "reports/smoke/x.csv",
                          "reports/results.metrics.json"], cwd=ROOT, capture_output=True, text=True)
    assert res.stdout.split() == ["reports/smoke.html", "reports/smoke/x.csv", "reports/results.metrics.json"]


# ---- the pipeline, end to end in a scratch repository -----------------------------------------------------
def _run(cmd, cwd, timeout=400):
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
               GIT_AUTHOR_NAME="t", GIT_AUTHOR_EMAIL="t@t", GIT_COMMITTER_NAME="t", GIT_COMMITTER_EMAIL="t@t")
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False)


def _ok(cmd, cwd, timeout=400):
    res = _run(cmd, cwd, timeout)
    assert res.returncode == 0, f"{' '.join(cmd)}:\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return res


def _scratch_params(path: Path) -> None:
    params = yaml.safe_load(path.read_text())
    for key, value in _leaves(SCRATCH):
        section = params
        *parents, leaf = key.split(".")
        for p in parents:
            section = section[p]
        section[leaf] = value
    path.write_text(yaml.safe_dump(params, sort_keys=False))


def _warm_kernel_cache() -> None:
    """Compile (or load) the kernel's functions the smoke pipeline calls, in this process: numba caches them
    beside ctrl_exp/kernel.py, whence _copy_kernel_cache takes them."""
    from ctrl_exp.agents import Reward, Setup
    from ctrl_exp.evaluation import robustness_design
    from ctrl_exp.session import run_session, tutor_alone

    setup = Setup(agent="pctql", reward=Reward("distance"), omega=0.01, episodes=2, steps=5, n_minus=1)
    design = robustness_design(2, 2022, setup.plant)
    run_session(setup, 0, 0, design)
    tutor_alone(setup, design)


def _copy_kernel_cache(source: Path, repo: Path) -> None:
    """numba's cached kernel into a scratch copy, to save its compile time (a minute here) in every process of
    its pipeline: the cache is outside what DVC hashes (.dvcignore), and numba takes it when kernel.py has the
    modification time and size it was compiled from."""
    cache = source / "ctrl_exp" / "__pycache__"
    (repo / "ctrl_exp" / "__pycache__").mkdir(exist_ok=True)
    for f in [*cache.glob("kernel.*.nbi"), *cache.glob("kernel.*.nbc")]:
        shutil.copy2(f, repo / "ctrl_exp" / "__pycache__" / f.name)
    st = (source / "ctrl_exp" / "kernel.py").stat()
    os.utime(repo / "ctrl_exp" / "kernel.py", ns=(st.st_atime_ns, st.st_mtime_ns))


@pytest.fixture(scope="module")
def pipeline_repo(tmp_path_factory):
    """A copy of the repository's files in a new git repo, tiny sizes in params.yaml, no figures in its reports
    (conf/report.yaml), numba's compiled kernel copied in, `dvc repro report@smoke` run once and its dvc.lock,
    metrics and plots committed, as a maintainer commits them."""
    repo = tmp_path_factory.mktemp("dvc") / "repo"
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True,
                           text=True, check=True).stdout.split()
    for f in files:
        if (ROOT / f).is_file():
            (repo / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, repo / f)
    _scratch_params(repo / "params.yaml")
    report_conf = repo / "conf" / "report.yaml"  # its reports without figures: DVC's part is what is tested here
    assert "\nfigures: null " in report_conf.read_text()
    report_conf.write_text(report_conf.read_text().replace("\nfigures: null ", "\nfigures: [] "))
    for cmd in (["git", "init", "-q"], ["git", "add", "-A"], ["git", "commit", "-qm", "copy"]):
        _ok(cmd, repo)
    _warm_kernel_cache()
    _copy_kernel_cache(ROOT, repo)
    assert (repo / ".dvc" / "config").is_file()  # committed, so dvc works in a fresh clone
    first = _ok(["dvc", "repro", "report@smoke"], repo)
    assert "episodes=200 steps=100 metrics.n_minus=50 robustness.setups=5  (from params.yaml)" in first.stderr
    for cmd in (["git", "add", "-A"], ["git", "commit", "-qm", "dvc repro report@smoke"]):
        _ok(cmd, repo)
    return repo


@pytest.mark.slow
@needs_dvc
def test_dvc_repro_small_variant_twice_and_dvc_reads_what_it_built(pipeline_repo):
    repo = pipeline_repo
    page = repo / "reports" / "smoke.html"
    assert page.is_file() and (repo / "reports" / "index.html").is_file()
    store = repo / "outputs" / "store" / "smoke"
    setups = [p for p in store.iterdir() if not p.name.startswith(".")]
    assert len(setups) == 5 and len(list((store / ".provenance").glob("*.json"))) == 5
    # DVC honours .dvcignore inside an output: the store's hash covers the set-up folders only
    lock = yaml.safe_load((repo / "dvc.lock").read_text())
    (out,) = [o for o in lock["stages"]["sweep@smoke"]["outs"] if o["path"] == "outputs/store/smoke"]
    assert out["nfiles"] == sum(1 for d in setups for f in d.rglob("*") if f.is_file())  # every part's files
    committed = _ok(["git", "ls-files", "reports"], repo).stdout.split()
    # what git holds of reports/: DVC's metrics and plots files of the pipeline's grids, nothing else
    allowed = {f"reports/{item}{s}" for item in ("paper", "paper_euler", "smoke") for s in exports.SUFFIXES}
    assert {f"reports/smoke{s}" for s in exports.SUFFIXES} <= set(committed)
    assert set(committed) <= allowed | {"reports/.gitkeep"}
    stamp = page.stat().st_mtime_ns
    second = _ok(["dvc", "repro", "report@smoke"], repo)
    assert "Running stage" not in second.stdout and "didn't change, skipping" in second.stdout
    assert page.stat().st_mtime_ns == stamp
    assert _ok(["git", "status", "--porcelain"], repo).stdout == ""
    status = _ok(["dvc", "status", "report@smoke"], repo)
    assert "up to date" in status.stdout.lower() or status.stdout.strip() == "", status.stdout
    assert _ok(["dvc", "params", "diff"], repo).stdout.strip() == ""
    shown = json.loads(_ok(["dvc", "metrics", "show", "--json"], repo).stdout)
    (smoke,) = [r["data"]["reports/smoke.metrics.json"]["data"] for r in shown.values()
                if "reports/smoke.metrics.json" in r.get("data", {})]
    assert len(smoke) == 5 and all(m["sessions"] == 3 and {"J_avg", "censored"} <= set(m) for m in smoke.values())
    plots = json.loads(_run(["dvc", "plots", "show", "--json"], repo).stdout)["data"]
    for name, x in (("curves", "episode"), ("setups", "mean")):
        (plot,) = plots[f"reports/smoke.{name}.csv"]
        assert plot["type"] == "vega" and plot["revisions"] == ["workspace"] and plot["content"]["data"]["values"]
        assert plot["content"]["spec"]["encoding"]["x" if name == "curves" else "y"]["field"] == \
            ("episode" if name == "curves" else "setup")
        assert x in plot["content"]["data"]["values"][0]


@pytest.mark.slow
@needs_dvc
def test_a_fresh_clone_s_repro_leaves_git_clean(pipeline_repo, tmp_path):
    """Same code, same package versions: the clone recomputes the store and the report to the same bytes, so
    dvc.lock, the metrics and the plots it rewrites are the committed ones."""
    clone = tmp_path / "clone"
    _ok(["git", "clone", "-q", str(pipeline_repo), str(clone)], tmp_path)
    _copy_kernel_cache(pipeline_repo, clone)
    res = _ok(["dvc", "repro", "report@smoke"], clone)
    assert "Running stage 'sweep@smoke'" in res.stdout and "Running stage 'report@smoke'" in res.stdout
    assert _ok(["git", "status", "--porcelain"], clone).stdout == ""
    assert store_digest(clone / "outputs" / "store" / "smoke") == \
        store_digest(pipeline_repo / "outputs" / "store" / "smoke")


@pytest.mark.slow
@needs_dvc
def test_exp_run_set_param_reaches_the_run_and_exp_show_lists_it(pipeline_repo):
    """Last of the module: the experiment is applied to the scratch work tree."""
    repo = pipeline_repo
    baseline = _ok(["git", "rev-parse", "HEAD"], repo).stdout.strip()
    res = _ok(["dvc", "exp", "run", "-S", "sessions=2", "report@smoke"], repo)
    assert " sessions=2 " in res.stderr  # the Hydra override the run was given
    shown = json.loads(_ok(["dvc", "exp", "show", "--json"], repo).stdout)
    (base,) = [r for r in shown if r["rev"] == baseline]
    (exp,) = [e["revs"][0] for e in base["experiments"]]

    def params_and_metrics(row):
        data = row["data"]
        return (data["params"]["params.yaml"]["data"],
                data["metrics"]["reports/smoke.metrics.json"]["data"])

    p0, m0 = params_and_metrics(base)
    p1, m1 = params_and_metrics(exp)
    assert p0["sessions"] is None and p1["sessions"] == 2 and p1["episodes"] == p0["episodes"] == 200
    assert base["data"]["params"]["conf/experiment/smoke.yaml"]["data"]["sessions"] == 3
    assert set(m0) == set(m1) and len(m0) == 5
    assert all(m["sessions"] == 3 for m in m0.values()) and all(m["sessions"] == 2 for m in m1.values())
    diff = json.loads(_ok(["dvc", "metrics", "diff", "--json"], repo).stdout)["reports/smoke.metrics.json"]
    assert diff["ql-distance.sessions"] == {"old": 3, "new": 2, "diff": -1}
    assert any(k.endswith(".J_avg") and v["diff"] != 0 for k, v in diff.items())
    params = json.loads(_ok(["dvc", "params", "diff", "--json"], repo).stdout)
    assert params["params.yaml"] == {"sessions": {"old": None, "new": 2}}
    store = repo / "outputs" / "store" / "smoke"
    assert len([p for p in store.iterdir() if not p.name.startswith(".")]) == 5  # the baseline's were replaced


@pytest.mark.slow
@needs_dvc
def test_exp_run_with_learner_dqn_runs_the_pipeline_on_dqn_and_reports_ct_dqn(pipeline_repo):
    """The same pipeline on the deep learner: `dvc exp run -S learner=dqn` trains the smoke grid's schemes as DQN,
    CT-DQN and pCT-DQN, stores network parameters, and DVC's metrics name the DQN set-ups (after the experiment
    above: the work tree holds the last experiment)."""
    pytest.importorskip("jax")
    repo = pipeline_repo
    res = _ok(["dvc", "exp", "run", "-S", "learner=dqn", "-S", "sessions=2", "-S", "episodes=10", "-S", "steps=50",
               "-S", "metrics.n_minus=20", "report@smoke"], repo)
    assert " learner=dqn " in res.stderr, res.stderr[-2000:]
    metrics = json.loads((repo / "reports" / "smoke.metrics.json").read_text())
    assert len(metrics) == 5 and all(m["sessions"] == 2 for m in metrics.values())
    store = repo / "outputs" / "store" / "smoke"
    folders = [p for p in store.iterdir() if not p.name.startswith(".")]
    assert len(folders) == 5
    hidden = (64, 64)  # learner=dqn's default network over the pendulum's 3 inputs and 25 actions
    parameters = 3 * hidden[0] + hidden[0] + hidden[0] * hidden[1] + hidden[1] + hidden[1] * 25 + 25
    for folder in folders:
        assert yaml.safe_load((folder / "config.yaml").read_text())["learner"] == "dqn"
        for session in (0, 1):
            assert np.load(folder / "sessions" / f"{session:05d}" / "q.npy").shape == (parameters,)
    page = (repo / "reports" / "smoke.html").read_text()
    assert "CT-DQN" in page and "pCT-DQN" in page
    shown = json.loads(_ok(["dvc", "exp", "show", "--json"], repo).stdout)
    exps = [e["revs"][0] for r in shown for e in (r.get("experiments") or [])]
    assert any(e["data"]["params"]["params.yaml"]["data"]["learner"] == "dqn" for e in exps)
