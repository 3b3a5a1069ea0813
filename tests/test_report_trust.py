"""The report as a reader sees it: nothing skipped without a word, labels and colours that tell set-ups
apart, tests computed whenever they can be, and the same bytes from the same store."""

import json
import logging
import os
import re
import shutil

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import scipy.stats

from ctrl_exp import report, stats
from ctrl_exp.errors import ConfigError

from .helpers import synthetic_store

E = 40


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    """QL, two CTQL of different lengths, a pCTQL; a gym set-up without QL."""
    tmp = tmp_path_factory.mktemp("mixed")
    rng = np.random.default_rng(7)
    ql = 100 + rng.standard_normal((4, 1)) + np.zeros((4, E))
    long_ctql = 120 + rng.standard_normal((4, 1)) + np.zeros((4, 60))
    specs = [("ql", "distance", 0.01, ql, ql > 0), ("ctql", "distance", 0.01, ql + 5, ql > 0),
             ("ctql", "distance", 0.01, long_ctql, long_ctql > 0), ("pctql", "distance", 0.05, ql - 3, ql > 0),
             ("pctql", "gym", 0.01, -ql, ql > 0)]
    return synthetic_store(tmp / "store", specs)


@pytest.fixture(scope="module")
def mixed_page(mixed, tmp_path_factory):
    """One report of the mixed store, for the tests that only read it (a build draws every figure)."""
    out = tmp_path_factory.mktemp("mixed_report")
    page = report.build(mixed, out, name="r")
    return out, page.read_text()


def _build(store, out, **kw):
    page = report.build(store, out, name=kw.pop("name", "r"), **kw)
    return page, page.read_text()


def test_labels_and_colours_tell_set_ups_apart(mixed, mixed_page):
    setups, _ = report.load(mixed)
    labels = [(sd.label, sd.reward) for sd in setups]
    assert len(set(labels)) == len(labels)
    assert {"CTQL (E=40)", "CTQL (E=60)"} <= {sd.label for sd in setups}
    colours = report.fg.colors(setups)
    assert len(set(colours.values())) == len({sd.label for sd in setups})  # one per set-up name (tests/test_figures)
    _, html = mixed_page
    assert "differ in sizes" in html and "CTQL (E=60)" in html
    assert "learning curves of different lengths share an axis" in html  # E=40 and E=60


def test_the_sizes_notice_names_only_what_keeps_set_ups_apart():
    """E and N are in a configuration (another value is not compared); S is not: set-ups of 2 and 4 sessions are
    compared, and the notice says each is summarised over its own, not that they are not compared."""
    from types import SimpleNamespace

    from ctrl_exp.report import _notices

    def sd(sessions, episodes, steps):
        return SimpleNamespace(reward="distance", meta={"agent": "ql", "sessions": sessions, "episodes": episodes,
                                                        "steps": steps, "identity": {}})

    summary = pd.DataFrame({"reward": pd.Series([], dtype=str), "comparison": pd.Series([], dtype=str),
                            "label": pd.Series([], dtype=str)})
    two_s = " ".join(_notices([sd(2, 200, 100), sd(4, 200, 100)], summary, []))
    assert "differ in sizes" not in two_s and "have 2, 4 sessions: each is summarised and tested over its own" in two_s
    two_n = " ".join(_notices([sd(2, 200, 100), sd(2, 200, 50)], summary, []))
    assert "differ in sizes (E=200 N=50; E=200 N=100)" in two_n and "different lengths" not in two_n


def test_no_baseline_said_once_at_the_top(mixed_page):
    _, html = mixed_page
    top = html.split('<h2 id="glossary">')[0]
    assert top.count("No QL baseline with the gym reward") == 1 and "agent=ql reward=gym" in top
    assert "Not tested (distance): CTQL (E=60)" in top


def test_skipped_entries_are_listed(mixed, tmp_path, caplog):
    store = tmp_path / "store"
    shutil.copytree(mixed, store)
    (store / "half-done").mkdir()
    (store / "notes.txt").write_text("mine")
    with caplog.at_level(logging.WARNING, logger="ctrl_exp.report"):
        _, html = _build(store, tmp_path / "r", figures=[])
    top = html.split('<h2 id="glossary">')[0]
    assert "Skipped store entry half-done: no meta.json" in top and "Skipped store entry notes.txt: a file" in top
    warned = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING and r.name == "ctrl_exp.report"]
    assert any("skipped" in m and "half-done" in m for m in warned)
    assert any("skipped" in m and "notes.txt" in m for m in warned)


def _episodes(d, column, change):
    import pyarrow as pa
    path = d / "sessions" / "00000" / "episodes.parquet"
    t = pq.read_table(path)
    i = t.schema.get_field_index(column)
    pq.write_table(t.set_column(i, column, pa.array(change(t.column(column).to_numpy()))), path)


def _table(d, name, change):
    path = d / "sessions" / "00000" / f"{name}.parquet"
    pq.write_table(change(pq.read_table(path)), path)


DAMAGES = [
    (lambda d: (d / "meta.json").write_text("{}"), "meta.json: lacks the keys"),
    (lambda d: _table(d, "control", lambda t: t.slice(0, 0)), "has no rows"),
    (lambda d: _table(d, "episodes", lambda t: t.drop(["J"])), "lacks the columns ['J']"),
    (lambda d: _episodes(d, "session", lambda v: v + 1), "the episodes of sessions 0-3 are not 40 rows each"),
    (lambda d: _episodes(d, "session", lambda v: v.astype(float) / 10), "its columns are"),
    (lambda d: _episodes(d, "J", lambda v: np.where(np.arange(len(v)) == 3, np.nan, v)), "J holds NaN or inf"),
]


@pytest.mark.parametrize("damage,needle", DAMAGES)
def test_damaged_set_up_is_one_line_and_nothing_written(mixed, tmp_path, damage, needle):
    """Damage is caught by the manifest; a malformed file that its manifest lists (a writer's bug) by the checks of
    what is read."""
    from ctrl_exp import store as st

    for manifest_too in (False, True):
        store = tmp_path / f"store-{manifest_too}"
        shutil.copytree(mixed, store)
        d = next(d for d in store.iterdir() if d.name.startswith("ql-"))
        damage(d)
        if manifest_too:
            st.write_manifest(d)
            st.write_manifest(d / "sessions" / "00000")
        expected = needle if manifest_too else "manifest"
        with pytest.raises(ConfigError, match=f"results store: .*{expected.replace('[', '.').replace(']', '.')}"):
            report.build(store, tmp_path / "out", name="x")
        assert not (tmp_path / "out").exists()


def test_bad_report_arguments(mixed, tmp_path):
    for kw, needle in (({"select": 5}, "select=5"), ({"name": ".."}, "name='..'"), ({"name": ".hidden"}, "name=")):
        with pytest.raises(ConfigError, match=needle.replace(".", r"\.")):
            report.build(mixed, tmp_path, **kw)
    with pytest.raises(ConfigError) as err:
        report.build("/", tmp_path)
    assert "name=''" not in str(err.value)
    target = tmp_path / "a-file"
    target.write_text("x")
    with pytest.raises(ConfigError, match="report_dir"):
        report.build(mixed, target, name="r")
    assert target.read_text() == "x"


def test_welch_with_one_constant_group_is_computed():
    ql, ctql = np.ones(6), np.array([0.2, 0.5, 0.9, 0.54, 0.1, 1.0])
    p, why = stats.welch(ctql, ql)
    # Welch against a constant group is the one-sample t-test against that constant
    assert why is None and np.isclose(p, scipy.stats.ttest_1samp(ctql, 1.0).pvalue, rtol=1e-12)
    assert np.isnan(stats.welch(ql, ql * 2)[0])  # neither varies: n/a


def test_page_defines_its_metrics_and_uses_the_runs_values(mixed_page):
    _, html = mixed_page
    glossary = html.split('<h2 id="glossary">')[1].split("</dl>")[0]
    for term in ("E_t", "J_avg", "J_avg,t", "k_g", "e_g", "goal", "&eta;", "censored", "n/a"):
        assert term in glossary, term
    assert "no robustness evaluation (robustness.setups = 0)" in html  # the synthetic store has none
    assert "1000 Latin-hypercube" not in html and "Definition learning_metrics" not in html


def test_same_store_same_bytes_and_stale_temporaries_removed(mixed, mixed_page, tmp_path):
    """A second build (into a folder a killed build left a temporary in) gives the first one's bytes."""
    a = mixed_page[0] / "r.html"
    folder = tmp_path / "b"
    folder.mkdir()
    stale = folder / f".r.html.{subprocess_pid()}.tmp"  # a dead process's
    stale.write_text("half")
    alive = folder / f".r.html.{os.getppid()}.tmp"  # a live process (not this one)
    alive.write_text("being written")
    b, _ = _build(mixed, folder)
    assert a.read_bytes() == b.read_bytes()
    for name in ("summary.csv", "summary.parquet", "session_metrics.csv", "report.json"):
        assert (a.parent / "r" / name).read_bytes() == (b.parent / "r" / name).read_bytes(), name
    assert not stale.exists() and alive.exists()


def subprocess_pid() -> int:
    import subprocess
    import sys
    return int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                              text=True, check=True).stdout)


def test_point_figure_has_units_and_fitted_axis(mixed):
    """Negative metrics are drawn as points on an axis fitted to them, never as bars from 0."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    setups, _ = report.load(mixed)
    per = pd.concat([report.session_metrics(sd) for sd in setups], ignore_index=True)
    summary = report.summarise(setups, per)
    captured = {"fig": _figure(report.fg.points, setups, summary, ["J_avg"])}
    gym_ax = captured["fig"].axes[1]
    lo, hi = gym_ax.get_xlim()  # the metric across, one row per set-up
    assert hi < 0 and lo < -100  # fitted to J_avg ~ -100, not from 0
    assert "reward per episode" in gym_ax.get_xlabel()
    assert not gym_ax.patches  # no bars
    plt.close("all")


def test_claims_section_and_index_side_by_side(mixed, tmp_path):
    page, html = _build(mixed, tmp_path, name="gym_int", figures=[])
    assert '<h2 id="claims">Paper claims</h2>' in html
    assert html.index('id="claims"') < html.index('id="setups"')  # at the top
    claims = pd.read_csv(tmp_path / "gym_int" / "claims.csv", keep_default_na=False)
    assert len(claims) >= 15 and set(claims.verdict) <= {"holds", "does not hold", "n/a"}
    assert (claims.integrator == "semi_implicit").all()
    # each row links its kind of test, described once in the glossary (the row keeps only its rule)
    import markupsafe

    from ctrl_exp import claims as cl
    links = re.findall(r'<a href="#test-([a-z_]+)">', html)
    assert len(links) == len(claims) and set(links) == set(claims.test_kind)
    for kind in set(links):
        assert html.count(f'id="test-{kind}"') == 1
        assert html.count(str(markupsafe.escape(cl.TESTS[kind].text))) == 1, kind
    # a second report of the other integrator: the index sets their verdicts side by side
    other = tmp_path / "euler_int"
    other.mkdir()
    flipped = claims.assign(integrator="euler", verdict=np.where(claims.verdict == "holds", "does not hold",
                                                                  claims.verdict))
    flipped.to_csv(other / "claims.csv", index=False)
    (tmp_path / "euler_int.html").write_text("<html></html>")
    (other / "report.json").write_text(json.dumps({"name": "euler_int", "html": "euler_int.html",
                                                   "results_dir": "x", "setups": [], "sizes": []}))
    from ctrl_exp.report.html import claims_side_by_side, write_index
    index = write_index(tmp_path).read_text()
    assert "side by side" in index and "gym_int (semi_implicit)" in index and "euler_int (euler)" in index
    # one report of a store with both integrators: a table (group) per integrator, each its own column and verdicts
    both = tmp_path / "both"
    both.mkdir()
    pd.concat([claims.assign(group=0), flipped.assign(group=1)]).to_csv(both / "claims.csv", index=False)
    reports = [{"name": n} for n in ("both", "euler_int", "gym_int")]
    side = claims_side_by_side(tmp_path, reports)
    assert side["columns"] == ["both (semi_implicit)", "both (euler)", "euler_int (euler)", "gym_int (semi_implicit)"]
    for row in side["rows"]:
        mine, theirs, euler, semi = row["verdicts"]
        assert (mine, theirs) == (semi, euler), row
    # two tables of one integrator in one report: told apart by their sizes
    pd.concat([claims.assign(group=0), claims.assign(group=1, sizes="S=20 E=10000 N=400")]).to_csv(
        both / "claims.csv", index=False)
    side = claims_side_by_side(tmp_path, reports)
    assert side["columns"][:2] == [f"both (semi_implicit, {claims.sizes.iloc[0]})",
                                   "both (semi_implicit, S=20 E=10000 N=400)"]


def test_tutor_competence_and_effects(mixed, mixed_page):
    """Every tutored set-up has the tutor-alone evaluation; set-up minus QL is the difference of the session
    means, its bootstrap interval around it."""
    setups, _ = report.load(mixed)
    per = pd.concat([report.session_metrics(sd) for sd in setups], ignore_index=True)
    competence = report.tutor_competence(setups)
    assert set(competence.key) == {sd.key for sd in setups if sd.meta["agent"] != "ql"}
    # from [pi, 0] with Gym's integrator the paper's tutor never reaches the goal alone
    assert not competence.nominal_goal.any() and (competence.competence == 0).all()
    effects = report.tutor_effects(setups, per, competence)
    ql = per[(per.agent == "ql") & (per.reward == "distance")].J_avg.to_numpy()
    row = effects[(effects.label == "pCTQL ω=0.05") & (effects.metric == "J_avg")].iloc[0]
    mine = per[per.key == row.key].J_avg.to_numpy()
    assert np.isclose(row["diff"], mine.mean() - ql.mean(), rtol=1e-12)
    assert row.ci_low <= row["diff"] <= row.ci_high
    base = next(sd for sd in setups if sd.meta["agent"] == "ql" and sd.reward == "distance")
    assert (row.baseline, row.baseline_key) == (base.label, base.key)  # which QL each difference is against
    # a set-up without 2 values is named by its label, not as the bootstrap's "sample 1"
    short = per.copy()
    short.loc[short.key == row.key, "J_avg"] = np.nan
    lacking = report.tutor_effects(setups, short, competence)
    lacking = lacking[(lacking.key == row.key) & (lacking.metric == "J_avg")].iloc[0]
    assert lacking.note == "fewer than 2 sessions with a value of J_avg: pCTQL ω=0.05" and "sample" not in lacking.note
    assert "gym" not in set(effects.reward)  # no QL baseline there: no difference invented
    _, html = mixed_page
    assert '<h2 id="tutor">The tutor alone</h2>' in html and "What the tutor changes" in html
    assert f'<td class="l">J_avg</td><td class="l">{base.label}</td>' in html


def test_sharper_statistics_beside_welch(mixed, tmp_path):
    """Power, probability of improvement and IQM in the summary, against scipy computed directly."""
    setups, _ = report.load(mixed)
    per = pd.concat([report.session_metrics(sd) for sd in setups], ignore_index=True)
    summary = report.summarise(setups, per)
    ql = per[(per.agent == "ql") & (per.reward == "distance")].J_avg.to_numpy()
    for label in ("CTQL (E=40)", "pCTQL ω=0.05"):
        row = summary[(summary.label == label) & (summary.metric == "J_avg")].iloc[0]
        x = per[per.key == row.key].J_avg.to_numpy()
        u = scipy.stats.mannwhitneyu(x, ql).statistic
        assert np.isclose(row.p_improvement, u / (len(x) * len(ql)))
        assert np.isclose(row.iqm, scipy.stats.trim_mean(x, 0.25))
        if row.p_welch >= 0.05:
            n = int(row.n_for_power)
            diff, va, vb = x.mean() - ql.mean(), x.var(ddof=1), ql.var(ddof=1)
            assert stats.welch_power(n, diff, va, vb) >= 0.8 > stats.welch_power(n - 1, diff, va, vb)
        else:
            assert np.isnan(row.n_for_power)
    rng = np.random.default_rng(3)
    ql_j = 100 + 5 * rng.standard_normal((6, 1)) + np.zeros((6, E))
    same = ql_j + 4 + 2 * rng.standard_normal((6, 1))  # a small difference, not significant at S = 6
    store = synthetic_store(tmp_path / "s", [("ql", "distance", 0.01, ql_j, ql_j > 0),
                                             ("pctql", "distance", 0.1, same, same > 0)])
    setups, _ = report.load(store)
    per = pd.concat([report.session_metrics(sd) for sd in setups], ignore_index=True)
    summary = report.summarise(setups, per)
    checked = 0
    for row in summary[(summary.p_welch >= 0.05) & summary.n_for_power.notna()].itertuples():
        x = per[per.key == row.key][row.metric].to_numpy(float)
        base = per[(per.agent == "ql") & (per.reward == row.reward)][row.metric].to_numpy(float)
        diff, va, vb = np.nanmean(x) - np.nanmean(base), np.nanvar(x, ddof=1), np.nanvar(base, ddof=1)
        n = int(row.n_for_power)
        assert stats.welch_power(n, diff, va, vb) >= 0.8 > stats.welch_power(n - 1, diff, va, vb)
        checked += 1
    assert checked >= 1


def test_full_disk_is_one_line_and_leaves_no_half_file(mixed, tmp_path):
    import subprocess
    full = tmp_path / "full"
    full.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(full)], capture_output=True).returncode:
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    try:
        with pytest.raises(ConfigError, match="report_dir=.*free space"):
            report.build(mixed, full, name="r")
        assert not list(full.rglob("*.tmp")) and not (full / "r.html").exists()
    finally:
        subprocess.run(["umount", str(full)], capture_output=True)


def _figure(fn, *args):
    """Call a figure function and keep the matplotlib figure it drew (instead of only its PNG)."""
    import matplotlib
    matplotlib.use("Agg")
    captured = {}
    orig = report.fg.png

    def keep(fig):
        captured["fig"] = fig
        return orig(fig)

    report.fg.png = keep
    try:
        fn(*args)
    finally:
        report.fg.png = orig
    return captured["fig"]


def test_figures_as_a_reader_sees_them(mixed):
    import matplotlib.pyplot as plt
    setups, _ = report.load(mixed)
    # trajectories: small multiples, one row per set-up; theta_dot's label is a dotted theta, not theta
    fig = _figure(report.fg.trajectories, setups)
    assert len(fig.axes) == 3 * len(setups)
    titles = [ax.get_title() for ax in fig.axes[:3]]
    assert titles[1] == r"$\dot{\theta}$ [rad/s]" and titles[0] == r"$\theta$ [rad]"
    # learning curves: legends beside the axes (never over the curves); a warning where lengths differ
    fig = _figure(report.fg.curves, setups, setups, "J", "J_e")
    for ax in fig.axes:
        legend = ax.get_legend()
        assert legend is not None and legend.get_bbox_to_anchor().x0 > ax.get_window_extent().x1 - 1
    assert "different lengths" in fig.axes[0].get_title()
    # the section heading is words, not a LaTeX label
    assert all("Definition" not in caption for _, caption, _ in report.FIGURES)
    plt.close("all")


def test_hostile_report_arguments_are_one_line_before_anything_is_written(mixed, tmp_path):
    """Found by a hostile-input pass: each was a traceback, a half-written report or a misleading message."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "clash").write_text("a user's file")
    (out / "clash2.html").mkdir()
    (tmp_path / "afile").write_text("x")
    cases = [({"figures": [["curves"]]}, r"^figures=\[\['curves'\]\] is not allowed"),
             ({"figures": [{"a": 1}]}, r"^figures="),
             ({"name": "a" * 250}, r"^name='a{250}' is not allowed: .*at most 200 characters"),
             ({"name": "clash"}, r"^name='clash' is not allowed: .*it is a file"),
             ({"name": "clash2"}, r"^name='clash2' is not allowed: .*it is a folder"),
             ({"report_dir": tmp_path / "afile" / "sub"}, r"^report_dir=.*afile is a file"),
             ({"report_dir": tmp_path / ("d" * 300)}, r"^report_dir=.*a usable path \(File name too long\)"),
             ({"report_dir": mixed}, r"^report_dir=.*a folder outside the results store"),
             ({"report_dir": next(d for d in mixed.iterdir() if d.name.startswith("ql-"))},
              r"^report_dir=.*a folder outside the results store")]
    before = sorted(p.name for p in out.iterdir())
    for kw, needle in cases:
        kw = {"report_dir": out, "name": "r", **kw}
        with pytest.raises(ConfigError, match=needle):
            report.build(mixed, kw.pop("report_dir"), **kw)
    assert sorted(p.name for p in out.iterdir()) == before
    assert sorted(p.name for p in mixed.iterdir() if not p.name.startswith(".")) == \
        sorted(p.name for p in mixed.iterdir() if (p / "meta.json").is_file())  # nothing written into the store


def test_a_figure_asked_for_that_does_not_apply_is_said(mixed, tmp_path):
    _, html = _build(mixed, tmp_path, figures=["robustness", "learning"], curves="ql-*")
    notices = html.split('<h2 id="figures">')[1].split("<figure>")[0]
    assert "Asked for, but not drawn: they do not apply to these set-ups: robustness." in notices
    assert "curves= has no effect here" in notices and html.count("<img ") == 1


def test_a_fully_censored_metric_says_censored_and_a_mean_sd_cell_does_not_wrap(tmp_path):
    """E_t of sessions that never hold the goal 31 episodes in a row: "censored (4/4)", never "n/a ± n/a"."""
    never = np.zeros((4, E), dtype=bool)
    j = 100 + np.arange(4)[:, None] + np.zeros((4, E))
    store = synthetic_store(tmp_path / "store", [("ql", "distance", 0.01, j, never),
                                                  ("ctql", "distance", 0.01, j + 1, never)])
    _, html = _build(store, tmp_path / "r", figures=[])
    i = html.find("n/a &plusmn; n/a")
    assert "censored (4/4)" in html and i < 0 and "n/a ± n/a" not in html, html[i - 400:i + 40]
    assert "<span class=\"nowrap\">102 &plusmn; 1.29</span>" in html  # CTQL's J_avg (101 ... 104): one line
    # a control metric the greedy policy never reaches has no value, in the headline table as in the full one
    store = synthetic_store(tmp_path / "unreached", [("ql", "distance", 0.01, j, never),
                                                     ("ctql", "distance", 0.01, j + 1, never)], reached=False)
    _, html = _build(store, tmp_path / "r2", figures=[])
    tables = html.split('id="tables"')[1].split('id="figures"')[0]
    assert tables.count("censored (4/4)") == 4 and tables.count("no value (4/4)") >= 2, tables


@pytest.mark.parametrize("env, tutors, others", [
    ("cartpole", ["cartpole_lqr", "cartpole_pole_only"], []),
    ("pendulum", ["paper", "poles", "lqr"], []),
    ("pendulum", ["paper", "lqr"], ["tutor.k=[5.0,1.5]"]),  # a gain of the user's own: no option name fits
])
def test_set_ups_that_differ_in_their_tutor_are_labelled_by_its_option_name(tmp_path, env, tutors, others):
    from ctrl_exp.report.load import load

    from .helpers import TINY, run_in_process

    store = tmp_path / "s"
    runs = [[f"tutor={t}"] for t in tutors] + [[f"tutor={tutors[0]}", o] for o in others]
    for extra in runs:
        run_in_process([f"env={env}", "agent=ctql", *TINY, "metrics.n_minus=10", "baseline=false",
                        f"results_dir={store}", *extra])
    labels = sorted(sd.label for sd in load(store)[0])
    if others:  # the gains tell them apart where one is no option's
        assert all("k=[" in label for label in labels) and not any("tutor=" in label for label in labels), labels
    else:
        assert labels == sorted(f"CTQL (tutor={t})" for t in tutors), labels


def test_a_tutor_an_option_sets_is_called_by_that_option_in_the_result_lines_page_and_exports(tmp_path, capsys):
    """energy_wrong_model is the energy tutor believing a rod 1.3 m long: it is called by its option's name, not
    "[energy tutor, l=1.3]"; the energy option is its kind's namesake; a model that no option sets says what
    differs from the plant's."""
    from .helpers import TINY, run_in_process

    store = tmp_path / "s"
    runs = [["agent=ctql", "tutor=energy_wrong_model"], ["agent=pctql", "omega=0.05", "tutor=energy_wrong_model"],
            ["agent=ctql", "tutor=energy"], ["agent=ctql", "tutor=energy", "tutor.model.l=1.2"]]
    for extra in runs:
        run_in_process([*extra, *TINY, "metrics.n_minus=10", "baseline=false", f"results_dir={store}"])
    lines = [re.match(r"\S+ +(.*?) +(?:distance|gym) +E_t ", line).group(1)
             for line in capsys.readouterr().out.splitlines()]
    named = ["CTQL [energy_wrong_model tutor]", "pCTQL [energy_wrong_model tutor] ω=0.05", "CTQL [energy tutor]",
             "CTQL [energy tutor, l=1.2]"]
    assert lines == named
    report.build(store, tmp_path / "r", name="s", figures=[])
    page = (tmp_path / "r" / "s.html").read_text()
    assert "l=1.3" not in page and all(label in page for label in named)
    exported = pd.read_csv(tmp_path / "r" / "s.setups.csv")
    assert set(exported.label) == set(named)


def test_set_ups_of_two_plants_are_labelled_by_the_plant_not_by_its_every_parameter(tmp_path):
    """QL on the pendulum and on the cart-pole: "QL (pendulum)" and "QL (cartpole)"; what follows from the plant (its
    grid, eta, reward weights) is not listed; what differs within a plant still is (the cart-pole's two tutors)."""
    from ctrl_exp.report.load import load

    from .helpers import TINY, run_in_process

    store = tmp_path / "s"
    for extra in (["agent=ql"], ["agent=ql", "env=cartpole"], ["agent=ctql", "env=cartpole", "tutor=cartpole_lqr"],
                  ["agent=ctql", "env=cartpole", "tutor=cartpole_pole_only"]):
        run_in_process([*extra, *TINY, "metrics.n_minus=10", "baseline=false", f"results_dir={store}"])
    labels = sorted(sd.label for sd in load(store)[0])
    assert labels == ["CTQL (tutor=cartpole_lqr)", "CTQL (tutor=cartpole_pole_only)", "QL (cartpole)",
                      "QL (pendulum)"], labels


def test_a_commands_result_lines_tell_its_set_ups_apart_as_the_report_does(tmp_path, capsys):
    from .helpers import TINY, run_in_process

    run_in_process(["env=cartpole", "agent=ctql", "grid=[{tutor: cartpole_lqr},{tutor: cartpole_pole_only}]", *TINY,
                    "metrics.n_minus=10", f"results_dir={tmp_path}/s"])
    lines = capsys.readouterr().out.splitlines()
    assert [re.match(r"\S+ +(.*?) +(?:distance|gym) +E_t ", line).group(1) for line in lines] == [
        "CTQL (tutor=cartpole_lqr)", "CTQL (tutor=cartpole_pole_only)", "QL"], lines


def test_result_lines_of_a_multiruns_jobs_tell_their_set_ups_apart_across_jobs(tmp_path):
    """Each job of a cores multirun prints its own lines; two jobs whose set-ups share a label say what differs
    (E=20, E=30), as the report would, instead of "pCTQL ω=0.01" twice. The store's labels are unchanged."""
    from .helpers import TINY, cli

    tiny = [a for a in TINY if not a.startswith(("episodes=", "metrics.n_minus="))]
    res = cli(["-m", "episodes=20,30", *tiny, "metrics.n_minus=10", f"results_dir={tmp_path}/s",
               f"hydra.sweep.dir={tmp_path}/sw"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    shown = sorted(re.match(r"computed +(.*?) +(?:distance|gym) +E_t ", line).group(1)
                   for line in res.stdout.splitlines())
    assert shown == ["QL (E=20)", "QL (E=30)", "pCTQL ω=0.01 (E=20)", "pCTQL ω=0.01 (E=30)"], res.stdout
    stored = sorted(json.loads(p.read_text())["label"] for p in (tmp_path / "s").glob("*/meta.json"))
    assert stored == ["QL", "QL", "pCTQL ω=0.01", "pCTQL ω=0.01"]


def test_a_later_job_with_the_same_set_up_says_which_job_of_the_command_computed_it(tmp_path):
    """-m agent=ctql,pctql omega=0.001,0.01: CTQL reads no omega, so jobs #0 and #1 have one set-up. Job #1 finds
    it stored and its line says job #0 computed it, with the override that differs; a rerun of the command finds
    everything stored, without that."""
    from .helpers import TINY, cli

    tiny = [a for a in TINY if not a.startswith("metrics.n_minus=")]
    args = ["-m", "agent=ctql,pctql", "omega=0.001,0.01", *tiny, "metrics.n_minus=10", f"results_dir={tmp_path}/s",
            f"hydra.sweep.dir={tmp_path}/sw"]
    first = cli(args, cwd=tmp_path)
    assert first.returncode == 0, first.stderr[-2000:]
    ctql = [line for line in first.stdout.splitlines() if " CTQL " in line]
    assert [line.split()[0] for line in ctql] == ["computed", "stored"], first.stdout
    # and why it is one: job #0's omega, which CTQL does not read
    assert ctql[1].endswith("(computed by job #0 of this command, whose omega=0.001 gives the same set-up)"), ctql[1]
    again = cli(args, cwd=tmp_path)
    assert again.returncode == 0 and "computed by job" not in again.stdout, again.stdout


def test_a_store_of_two_tutors_gets_the_claims_checked_per_tutor_each_with_the_select_command_of_its_page(tmp_path):
    """The claims are about one tutor: a store of two gets a claims group per tutor, each with its QL baseline and
    checked (never n/a for "different tutors"), named by the tutor's option; each group's exact select command
    reports it alone with the same verdicts. Two tutors one option name calls alike (the paper's, with the nearest
    and the continuous action) are named by the setting that differs."""
    from .helpers import TINY, run_in_process

    store = tmp_path / "s"
    for tutor in ("paper", "lqr"):
        run_in_process(["agent=ctql", f"tutor={tutor}", *TINY, f"results_dir={store}"])
    mixed = report.build(store, tmp_path / "r", name="s", figures=[]).read_text()
    assert "different tutors" not in mixed and "several set-ups of" not in mixed
    claims_part = mixed.split('id="claims"')[1].split('id="tests"')[0]
    headers = re.findall(r"and S=\S+ E=\S+ N=\S+ \(([^)]+)\): (\d+) of the paper grid's 13 agent, reward and &omega; "
                         r"combinations are in this group",
                         claims_part)
    # the paper's tutor's group is the paper's settings (shown open), the other named by its option
    assert sorted(headers) == [("the paper&#39;s settings", "2"), ("tutor=lqr", "2")], headers
    # one open, the other folded with its verdicts counted
    assert len(re.findall(r'<details class="group"><summary>semi_implicit, S=\S+ E=\S+ N=\S+, <b>tutor=lqr</b>: '
                          r"\d+ holds?, \d+ do(?:es)? not hold, \d+ n/a</summary>", claims_part)) == 1
    table = pd.read_csv(tmp_path / "r" / "s" / "claims.csv", keep_default_na=False)
    assert list(table.settings.unique()) == ["the paper's settings", "tutor=lqr"]
    assert list(table.group.unique()) == [0, 1]
    commands = re.findall(r"This group on a page of its own: <code>(python -m ctrl_exp\.report [^<]+)</code>", mixed)
    assert len(commands) == 2
    for command in commands:  # each, as written, reports one tutor with its baseline: the same verdicts alone
        select = re.search(r"select=\[([^\]]+)\]", command).group(1).split(",")
        name = re.search(r"name=(\S+)", command).group(1)
        assert str(store) in command and len(select) == 2 and name.endswith(("tutor-lqr", "paper-settings")), command
        assert f"report_dir={tmp_path / 'r'} " in command  # beside the page that prints it, as its index lists it
        page = report.build(store, tmp_path / "r", name=name, select=select, figures=[]).read_text()
        assert "on a page of its own" not in page
        # the group's page says its settings, as the group did (not "the paper's settings" of a page of one group)
        said = "tutor=lqr" if name.endswith("tutor-lqr") else "the paper&#39;s settings"
        assert f"N=50 ({said}): 2 of the paper grid" in page.split('id="claims"')[1].split("<table")[0], name
        alone = pd.read_csv(tmp_path / "r" / name / "claims.csv", keep_default_na=False)
        mine = table[table.settings == ("tutor=lqr" if name.endswith("tutor-lqr") else "the paper's settings")]
        assert list(alone.verdict) == list(mine.verdict) and list(alone.p) == list(mine.p)
    # what was run: the tutors by option name beside their gains, QL with none
    run_rows = mixed.split('id="setups"')[1].split("</table>")[0]
    assert run_rows.count('<td class="l">none (untutored)</td>') == 1
    assert '<td class="l">paper (K = [' in run_rows and '<td class="l">lqr (K = [' in run_rows
    actions = tmp_path / "a"
    for extra in ([], ["tutor.action=continuous"]):
        run_in_process(["agent=ctql", *extra, *TINY, f"results_dir={actions}"])
    alike = report.build(actions, tmp_path / "ra", name="a", figures=[]).read_text()
    assert re.findall(r"N=\S+ \(([^)]*)\): 2 of the paper grid", alike) == ["the paper&#39;s settings",
                                                                          "tutor.action=continuous"]
    names = re.findall(r"This group on a page of its own: <code>python -m ctrl_exp\.report \S+ \S+ name=(\S+)", alike)
    assert names == ["a-semi_implicit-paper-settings", "a-semi_implicit-tutor.action-continuous"], names
    rollout = pd.read_csv(tmp_path / "ra" / "a" / "claims.csv", keep_default_na=False)
    rollout = rollout[rollout.id == "tutor.no_swing_up"]
    assert rollout.verdict.tolist() == ["holds", "n/a"]  # the paper's tutor's rollout, not the continuous one's
    assert rollout.note.iloc[1].endswith("this group's: tutor.action=continuous")


def test_a_claim_a_groups_departure_does_not_reach_is_the_earlier_groups_verdict_said_once(tmp_path):
    """reward.prize=0 beside the paper's settings: the gym reward reads no prize, so the gym claims of the prize
    group read the very set-ups of the paper's group; they are folded as its verdicts (the same rows, pointed to),
    not counted again, while the distance claims are the prize group's own."""
    from .helpers import TINY, run_in_process

    store = tmp_path / "s"
    for extra in (["agent=ql"], ["agent=ctql"], ["agent=pctql", "reward=gym"], ["agent=ql", "reward=gym"],
                  ["agent=ctql", "reward.prize=0"]):
        run_in_process([*extra, *TINY, "metrics.n_minus=10", f"results_dir={store}"])
    page = report.build(store, tmp_path / "r", name="s", figures=[]).read_text()
    table = pd.read_csv(tmp_path / "r" / "s" / "claims.csv", keep_default_na=False)
    assert list(table.settings.unique()) == ["the paper's settings", "reward.prize=0.0"]
    paper, prize = (table[table.settings == s].set_index("id") for s in table.settings.unique())
    gym = [c for c in prize.index if c.startswith("gym.") and prize.at[c, "missing"] == ""]
    assert gym and (prize.loc[gym, "same_as"] == "the paper's settings").all()
    for c in gym:  # the same set-ups, the same verdict and p
        assert (prize.at[c, "setups"], prize.at[c, "verdict"], str(prize.at[c, "p"])) == (
            paper.at[c, "setups"], paper.at[c, "verdict"], str(paper.at[c, "p"]))
    own = prize.loc["distance.J_avg.ctql"]
    assert own.same_as == "" and own.setups != paper.at["distance.J_avg.ctql", "setups"]
    assert (paper.same_as == "").all()
    summary = re.search(r"<summary>semi_implicit, S=\S+ E=\S+ N=\S+, <b>reward\.prize=0\.0</b>: ([^<]*)</summary>",
                        page).group(1)
    assert summary.endswith(f", {len(gym)} as in another group"), summary
    assert f"{len(gym)} more claim{'s' if len(gym) > 1 else ''} read" in page


def test_each_claims_groups_own_page_has_a_name_of_its_own():
    """The command of a group's own page names it by its settings, or by its number where they are long: the ablation's
    long-named groups of one integrator never share a page (the second would overwrite the first)."""
    from types import SimpleNamespace

    group = [SimpleNamespace(key="ql-distance-1"), SimpleNamespace(key="ctql-distance-2")]
    long_a = "env.integrator=euler, agent.state_threshold=0.05, tutor.action=continuous"
    long_b = "discretization.angles=a uniform grid of 39 values from -3.14 to 3.14, learning.q_init=1.0"
    names = [re.search(r"name=(\S+)", report._alone(group, "/x/abl", "/x/r", "euler", s, n)).group(1)
             for n, s in enumerate([report.PAPERS, "reward.prize=0.0", long_a, long_b])]
    assert names == ["abl-euler-paper-settings", "abl-euler-reward.prize-0.0", "abl-euler-group2", "abl-euler-group3"]
    command = report._alone(group, "/x/abl", "/x/r", "euler", "reward.prize=0.0", 1)
    assert command == ("python -m ctrl_exp.report results_dir=/x/abl report_dir=/x/r name=abl-euler-reward.prize-0.0 "
                       "select=[ql-distance-1,ctql-distance-2]")


def test_a_metric_of_one_value_says_it_has_no_spread():
    """E_t where one session of four holds the goal: its mean and "1 session: no spread", never "± n/a"."""
    from ctrl_exp.report.html import mean_sd

    assert str(mean_sd({"n": 4, "n_value": 1, "mean": 8999.0, "sd": float("nan")})) == \
        '<span class="nowrap">8999 (1 session: no spread)</span>'
    assert str(mean_sd({"n": 4, "n_value": 0, "mean": float("nan"), "sd": float("nan")})) == "censored (4/4)"
    # censoring is the learning times' (E_t, J_avg,t); a control metric the greedy policy never reaches has no value
    none = {"n": 4, "n_value": 0, "mean": float("nan"), "sd": float("nan")}
    assert [str(mean_sd({**none, "metric": m})) for m in ("E_t", "J_avg_t", "k_g", "rob_e_g")] == [
        "censored (4/4)", "censored (4/4)", "no value (4/4)", "no value (4/4)"]
    two = '<span class="nowrap">10 &plusmn; 1.5</span>'
    assert str(mean_sd({"n": 4, "n_value": 2, "mean": 10.0, "sd": 1.5})) == two


def test_set_ups_of_one_label_are_told_apart_by_the_config_keys_that_set_what_differs():
    """Two DQN set-ups that differ in learner.tau say so by that key (not the identity's path dqn.tau); CTQL
    variants by learning.q_init and agent.state_threshold; the one that departs nowhere from the group's common
    values is "common settings", never "baseline" (the untutored set-up is the baseline)."""
    from ctrl_exp.labels import unique

    def shown(*runs):
        out = _as_stored(*runs)
        unique(out)
        return [sd.label for sd in out]

    pytest.importorskip("jax")
    dqn = ["learner=dqn", "agent=ql"]  # learner.tau=1.0 is left out of the identity: the label still says it
    assert shown(dqn, [*dqn, "learner.tau=0.5"]) == ["DQN (learner.tau=1.0)", "DQN (learner.tau=0.5)"]
    ctql = ["agent=ctql"]
    assert shown(ctql, [*ctql, "learning.q_init=1.0"], [*ctql, "agent.state_threshold=0.05"]) == [
        "CTQL (common settings)", "CTQL (learning.q_init=1.0)", "CTQL (agent.state_threshold=0.05)"]
    # a reward weight, a plant constant and a grid by their config keys; another grid of the paper grid's length
    # is not called by its length alone
    import numpy as np

    angles = "[" + ",".join(f"{a:.12g}" for a in np.linspace(-np.pi, np.pi, 39)) + "]"
    assert shown(ctql, [*ctql, "reward.prize=0"], [*ctql, "env.m=1.1"], [*ctql, f"discretization.angles={angles}"]) \
        == ["CTQL (common settings)", "CTQL (reward.prize=0.0)", "CTQL (env.m=1.1)",
            "CTQL (discretization.angles=a uniform grid of 39 values from -3.14 to 3.14)"]
    uneven = "[" + ",".join(f"{a:.12g}" for a in np.linspace(-np.pi, np.pi, 39) ** 3 / np.pi ** 2) + "]"
    assert shown(ctql, [*ctql, f"discretization.angles={uneven}"]) == [  # two: each says its own
        "CTQL (discretization.angles=paper)", "CTQL (discretization.angles=another grid of 39 values)"]


def _as_stored(*runs):
    """Each override list's set-up as the report reads it (key, meta with its identity, label, reward), unrun."""
    from types import SimpleNamespace

    from ctrl_exp import identity
    from ctrl_exp.config import build_setup, composer, setup_configs

    out = []
    with composer() as compose:
        for overrides in runs:
            (c,) = setup_configs(compose(list(overrides)), list(overrides))
            s = build_setup(c)
            meta = {"identity": identity.of(s, 0, c["robustness"]), "label": s.label, "plant": s.plant.name}
            out.append(SimpleNamespace(key=f"{s.label}-{len(out)}", meta=meta, reward=s.reward.name, label=None))
    return out


def test_the_tutor_column_has_one_form_an_option_name_or_custom_then_what_the_tutor_is():
    from ctrl_exp.report.analysis import tutor_description

    paper, energy, own = _as_stored(["agent=ctql"], ["agent=ctql", "tutor=energy_wrong_model"],
                                    ["agent=ctql", "tutor.k=[6,2]"])
    assert tutor_description(paper) == "paper (linear, K = [5.83, 1.83])"
    assert tutor_description(energy).startswith("energy_wrong_model (energy, K = [5.83, 1.83], switch ")
    assert tutor_description(energy).endswith(", believes l = 1.3)")
    assert tutor_description(own) == "custom (linear, K = [6, 2])"
