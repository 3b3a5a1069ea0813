"""The store keeps one part per session and serves only what matches its manifest."""

import json
import shutil

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from ctrl_exp import identity, store
from ctrl_exp.config import CONF_DIR, build_setup, options

from .helpers import TINY, cli, part_table, store_digest

SMALL = [a for a in TINY if not a.startswith("sessions=")] + ["baseline=false"]  # the set-up alone


def _run(tmp_path, *args):
    res = cli([*SMALL, f"hydra.run.dir={tmp_path}/h", *args], cwd=tmp_path)
    return res


@pytest.fixture(scope="module")
def two_then_four(tmp_path_factory):
    """A pCTQL set-up stored with 2 sessions, then asked for 4; beside it, 4 at once."""
    tmp = tmp_path_factory.mktemp("parts")
    first = _run(tmp, "sessions=2", f"results_dir={tmp}/grown")
    second = _run(tmp, "sessions=4", f"results_dir={tmp}/grown")
    whole = _run(tmp, "sessions=4", f"results_dir={tmp}/whole")
    for res in (first, second, whole):
        assert res.returncode == 0, res.stderr[-2000:]
    return tmp, first, second, whole


def test_more_sessions_compute_only_the_new_ones_and_give_the_bytes_of_all_at_once(two_then_four):
    tmp, first, second, whole = two_then_four
    assert first.stdout.startswith("computed") and whole.stdout.startswith("computed")
    assert second.stdout.startswith("added") and "(sessions 2-3 added to the stored ones)" in second.stdout
    assert store_digest(tmp / "grown") == store_digest(tmp / "whole")
    (d,) = [p for p in (tmp / "grown").iterdir() if not p.name.startswith(".")]
    assert store.stored_sessions(d) == [0, 1, 2, 3]
    provenance = json.loads((tmp / "grown" / ".provenance" / f"{d.name}.json").read_text())
    assert [w["sessions"] for w in provenance["writes"]] == [[0, 1], [2, 3]]  # the second run computed 2 only
    fewer = _run(tmp, "sessions=3", f"results_dir={tmp}/grown")  # fewer than stored: served, summarised over 3
    assert fewer.returncode == 0 and fewer.stdout.startswith("stored") and "(3/3 censored)" in fewer.stdout


def test_the_identity_has_no_session_count_and_one_form_per_number():
    def ident(*overrides):
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            c = OmegaConf.to_container(compose(config_name="config", overrides=list(overrides)), resolve=True)
        c.pop("hydra", None)
        o = options(c)
        return identity.of(build_setup(c), o.seed, o.robustness)

    base = ident()
    assert "sessions" not in json.dumps(base) and base == ident("sessions=3")
    assert ident("env.m=1") == ident("env.m=1.0") == ident("env.m=1e0") == base
    assert ident("reward.prize=5") == base and ident("learning.alpha_scale=1000") == base
    assert ident("robustness.perturbation=0") == ident("robustness.perturbation=0.0")
    assert ident("tutor.k=[6,2]") == ident("tutor.k=[6.0,2.0]") != base
    assert ident("omega=-0.0") == ident("omega=0")
    cart = ident("env=cartpole", "tutor=cartpole_lqr")
    assert ident("env=cartpole", "tutor=cartpole_lqr", "env.x0=0") == cart
    assert ident("env.m=2") != base  # and a value that differs is another set-up


def _damaged_copy(tmp_path, src, name):
    dst = tmp_path / name
    shutil.copytree(src, dst)
    (d,) = [p for p in dst.iterdir() if not p.name.startswith(".")]
    return dst, d


@pytest.mark.parametrize("damage,needle", [
    (lambda d: (d / "sessions/00001/q.npy").write_bytes(b"\x93NUMPY"), "q.npy: 6 bytes where its manifest says"),
    (lambda d: (d / "sessions/00000/control.parquet").unlink(), "control.parquet: missing (its manifest lists it)"),
    (lambda d: (d / "sessions/00002/manifest.json").unlink(), "00002/manifest.json: missing or unreadable"),
    (lambda d: (d / "sessions/00003/notes.txt").write_text("x"), "notes.txt: not in its folder's manifest"),
    (lambda d: (d / "tutor.parquet").write_bytes(b""), "tutor.parquet: 0 bytes where its manifest says"),
])
def test_a_damaged_part_is_named_in_one_line_and_force_recomputes_it(two_then_four, tmp_path, damage, needle):
    tmp = two_then_four[0]
    results, d = _damaged_copy(tmp_path, tmp / "whole", "s")
    damage(d)
    res = _run(tmp_path, "sessions=4", f"results_dir={results}")
    assert res.returncode == 2 and "Traceback" not in res.stderr and res.stdout == ""
    line = res.stderr.strip()
    assert "\n" not in line and line.startswith("error: results store: ") and needle in line, line
    assert "force=true" in line
    res = _run(tmp_path, "sessions=4", "force=true", f"results_dir={results}")
    assert res.returncode == 0 and res.stdout.startswith("computed"), res.stderr[-2000:]
    assert store_digest(results) == store_digest(tmp / "whole")


def test_a_changed_byte_is_caught_by_verify_and_by_the_report(two_then_four, tmp_path):
    """Sizes on every reuse; the sha256 with verify=true and whenever the report reads a part."""
    tmp = two_then_four[0]
    results, d = _damaged_copy(tmp_path, tmp / "whole", "s")
    q = d / "sessions/00002/q.npy"
    data = bytearray(q.read_bytes())
    data[-1] ^= 1  # the same size, another number
    q.write_bytes(bytes(data))
    res = _run(tmp_path, "sessions=4", "verify=true", f"results_dir={results}")
    assert res.returncode == 2 and "00002/q.npy: its sha256 differs from its manifest's" in res.stderr
    res = _run(tmp_path, "sessions=4", f"results_dir={results}")  # sizes only: it is served
    assert res.returncode == 0 and res.stdout.startswith("stored")
    control = d / "sessions/00001/episodes.parquet"
    data = bytearray(control.read_bytes())
    data[len(data) // 2] ^= 1
    control.write_bytes(bytes(data))
    res = cli([f"results_dir={results}", f"report_dir={tmp_path}/r", "figures=[]"], cwd=tmp_path,
              module="ctrl_exp.report")
    assert res.returncode == 2 and "00001/episodes.parquet: its sha256 differs" in res.stderr, res.stderr
    assert not (tmp_path / "r" / "s.html").exists()


def test_the_report_uses_the_sessions_asked_for_and_refuses_a_gap(two_then_four, tmp_path):
    from ctrl_exp.report.load import load

    tmp = two_then_four[0]
    (sd,), _ = load(tmp / "whole")
    assert sd.meta["sessions"] == 4 and sorted(sd.episodes.session.unique()) == [0, 1, 2, 3]
    (sd,), _ = load(tmp / "whole", sessions=2)
    assert sd.meta["sessions"] == 2 and sorted(sd.control.session.unique()) == [0, 1]
    with pytest.raises(store.StoreError, match="has the sessions 0-3, not 0-4; run its command with sessions=5"):
        load(tmp / "whole", sessions=5)
    results, d = _damaged_copy(tmp_path, tmp / "whole", "gap")
    shutil.rmtree(d / "sessions" / "00001")
    with pytest.raises(store.StoreError, match="has the sessions 0, 2-3, not 0-2; run its command with sessions=3"):
        load(results)
    res = _run(tmp_path, "sessions=4", f"results_dir={results}")  # the runner fills the gap
    assert res.returncode == 0 and "(sessions 1 added to the stored ones)" in res.stdout
    assert store_digest(results) == store_digest(tmp / "whole")
    assert np.array_equal(part_table(d, "episodes").J, part_table(tmp / "whole" / d.name, "episodes").J)


def test_an_older_store_version_is_skipped_by_the_report_with_a_line(two_then_four, tmp_path):
    from ctrl_exp.report.load import load

    results, d = _damaged_copy(tmp_path, two_then_four[0] / "whole", "old")
    old = results / "pctql-distance-w0.01-000000000000"
    old.mkdir()
    (old / "config.yaml").write_text("agent: pctql\n")
    (old / "meta.json").write_text(json.dumps({"label": "pCTQL", "identity": {"store_version": 1}}))
    setups, skipped = load(results)
    assert [s.key for s in setups] == [d.name]
    assert skipped == [(old.name, "written by store version 1, not 2: its set-up is computed anew under a new key "
                                  "by the command that made it (docs/store.md)")]


@pytest.mark.parametrize("where", ["inside_setup", "inside_part", "inside_locks", "provenance_file"])
def test_a_results_dir_inside_a_store_or_a_file_where_its_folders_go_is_refused(two_then_four, tmp_path, where):
    results, d = _damaged_copy(tmp_path, two_then_four[0] / "whole", "s")
    before = store_digest(results)
    target = {"inside_setup": d / "nested", "inside_part": d / "sessions" / "00000" / "x",
              "inside_locks": results / ".locks" / "x", "provenance_file": results}[where]
    if where == "provenance_file":
        shutil.rmtree(results / ".provenance")
        (results / ".provenance").write_text("mine")
    res = _run(tmp_path, "sessions=1", f"results_dir={target}")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    line = res.stderr.strip()
    assert "\n" not in line and line.startswith("error: "), line
    assert ("a file where the store keeps its own folder" if where == "provenance_file"
            else f"results_dir={target} is not allowed: expected a folder outside any store's") in line, line
    assert not target.exists() or where == "provenance_file"
    assert store_digest(results) == before


BIG = "1" * 400


@pytest.mark.parametrize("args,message", [
    ([f"learning.gamma={BIG}"], f"learning.gamma={BIG} is not allowed: expected a number in (0, 1]"),
    ([f"env.m={BIG}"], f"env.m={BIG} is not allowed: expected a number in [0.001, 1000]"),
    ([f"seed={BIG}"], f"seed={BIG} is not allowed: expected an integer in [0, 2^63 - 1]"),
    (["robustness.seed=4294967296"], "robustness.seed=4294967296 is not allowed: expected an integer in [0, 2^32 - 1]"),
    (["agent=[ql,ctql]"], "agent=[ql,ctql] is not allowed: expected one option of the agent group (a list merges "
                          "several into one set-up); to run each, -m agent=ql,ctql"),
    (["-m", "tutor=[lqr,energy]"], "tutor=[lqr,energy] is not allowed: expected one option of the tutor group"),
    (["experiment=[smoke,paper]"], "experiment=[smoke,paper] is not allowed: expected one option of the experiment"),
])
def test_numbers_python_cannot_hold_and_lists_of_options_are_one_line(args, message, tmp_path, capsys):
    """Before anything runs or is created: exit 2 and one line naming the parameter, the value and what is
    allowed (a 400-digit number was an OverflowError traceback; a list of a group's options ran one of them)."""
    from ctrl_exp.preflight import preflight

    with pytest.raises(SystemExit) as exc:
        preflight([*args, f"results_dir={tmp_path}/s", f"hydra.sweep.dir={tmp_path}/w"], "config")
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith(f"error: {message}") and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("when", ["new", "added", "forced"])
def test_a_full_disk_while_writing_is_one_line_and_leaves_nothing_half_visible(two_then_four, tmp_path, when,
                                                                               monkeypatch):
    """ENOSPC in the middle of a write (the third file): a StoreError naming the set-up, no temporary folder left,
    and what was stored before byte for byte as it was."""
    import errno

    import pyarrow.parquet as pq

    from ctrl_exp import runner
    from ctrl_exp.agents import Setup

    tmp = two_then_four[0]
    results, d = _damaged_copy(tmp_path, tmp / "whole", "s")
    if when == "new":
        shutil.rmtree(d)
    elif when == "added":
        shutil.rmtree(d / "sessions" / "00003")
    before = store_digest(results)
    setup = Setup(agent="pctql", episodes=30, steps=50, n_minus=30)
    design = np.zeros((5, 4))
    out = runner.SessionOutput(3, np.zeros(30), np.zeros(30), np.zeros(30, bool), -np.ones(30, np.int64),
                               np.zeros(setup.grid.shape), (np.array([-1] * 6), np.zeros(6), np.zeros(6, bool)),
                               np.zeros((51, 3)), 0.0)
    calls = []
    real = pq.write_table

    def full(*args, **kw):
        calls.append(1)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "No space left on device", str(args[1]))
        return real(*args, **kw)

    monkeypatch.setattr(pq, "write_table", full)
    with pytest.raises(store.StoreError) as err:
        store.write_setup(results, d.name, {"agent": "pctql"}, runner.tutor_table(setup, design, (
            np.array([-1] * 6), np.zeros(6), np.zeros(6, bool))),
            {3: (runner.part_tables(setup, out, design), out.q)}, {"label": "x"}, replace=when == "forced")
    line = str(err.value)
    assert line.startswith(f"results store: {d}: could not be written (No space left on device: ") and "\n" not in line
    assert store_digest(results) == before
    assert not [p for p in results.rglob(".tmp-*")]
    provenance = results / ".provenance" / f"{d.name}.json"
    assert [w["sessions"] for w in json.loads(provenance.read_text())["writes"]] == [[0, 1, 2, 3]]  # as before


def test_a_tutored_grid_gets_its_untutored_baseline_once_and_its_report_tests_against_it(tmp_path):
    """The used-by grid (CTQL and pCTQL at two omegas, no QL): QL is computed once, said in one line, and the
    report's Welch tests compare every tutored set-up with it; baseline=false leaves it out."""
    import pandas as pd
    import scipy.stats

    res = cli(["-m", "agent=ctql,pctql", "omega=0.001,0.01", *TINY, f"results_dir={tmp_path}/s",
               f"hydra.sweep.dir={tmp_path}/w"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    lines = [line for line in res.stdout.splitlines() if line.startswith(("computed", "stored"))]
    baseline = [line for line in lines if "untutored baseline" in line]
    assert len(baseline) == 1 and baseline[0].startswith("computed QL ")
    keys = sorted(p.name for p in (tmp_path / "s").iterdir() if not p.name.startswith("."))
    assert [k.split("-")[0] for k in keys] == ["ctql", "pctql", "pctql", "ql"]
    rep = cli([f"results_dir={tmp_path}/s", f"report_dir={tmp_path}/r", "figures=[]"], cwd=tmp_path,
              module="ctrl_exp.report")
    assert rep.returncode == 0, rep.stderr[-2000:]
    summary = pd.read_csv(tmp_path / "r" / "s" / "summary.csv")
    j = summary[summary.metric == "J_avg"].set_index("key")
    ql = next(k for k in keys if k.startswith("ql-"))
    per = {k: part_table(tmp_path / "s" / k, "episodes").groupby("session").J.mean().to_numpy() for k in keys}
    for k in keys:
        if k != ql:
            expected = scipy.stats.ttest_ind(per[k], per[ql], equal_var=False).pvalue
            assert j.loc[k, "p_welch"] == pytest.approx(expected, rel=1e-9)
    res = cli(["agent=ctql", *TINY, "baseline=false", f"results_dir={tmp_path}/alone",
               f"hydra.run.dir={tmp_path}/h"], cwd=tmp_path)
    assert res.returncode == 0 and [p.name[:4] for p in (tmp_path / "alone").iterdir()
                                    if not p.name.startswith(".")] == ["ctql"]
