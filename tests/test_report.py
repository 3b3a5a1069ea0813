"""The report against scipy's statistics, hand-built stores and a real browser."""

import json
import re
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest
import scipy.stats

from ctrl_exp import report, stats

from .helpers import TINY, cli, in_process, part_table, synthetic_store

rng = np.random.default_rng(42)
S, E = 6, 40


def _sessions(level, spread):
    """J arrays whose per-session means are level + spread * noise, and goal always held."""
    means = level + spread * rng.standard_normal(S)
    return means[:, None] + np.zeros((S, E)), np.ones((S, E), bool)


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("synthetic")
    ql = _sessions(100.0, 5.0)
    clear = _sessions(150.0, 5.0)  # clearly better than QL
    same = (ql[0] + rng.standard_normal((S, 1)) * 0.5, ql[1])  # indistinguishable from QL
    censored_goal = np.zeros((S, E), bool)
    censored_goal[:3, 5:] = True  # three sessions reach E_t = 36, three never do
    specs = [("ql", "distance", 0.01, *ql), ("pctql", "distance", 0.05, *clear),
             ("pctql", "distance", 0.1, *same), ("ctql", "distance", 0.01, ql[0] + 1, censored_goal),
             ("pctql", "gym", 0.01, -ql[0], ql[1])]  # gym: no QL baseline
    store = synthetic_store(tmp / "store", specs)
    page = report.build(store, tmp / "reports", name="synthetic")
    summary = pd.read_csv(tmp / "reports" / "synthetic" / "summary.csv")
    return store, page, summary, {"ql": ql, "clear": clear, "same": same}


def _row(summary, label, metric, reward="distance"):
    r = summary[(summary.label == label) & (summary.metric == metric) & (summary.reward == reward)]
    assert len(r) == 1
    return r.iloc[0]


def test_p_values_are_scipy_welch(synthetic):
    _, _, summary, data = synthetic
    ql_means = data["ql"][0].mean(axis=1)
    for label, key in (("pCTQL ω=0.05", "clear"), ("pCTQL ω=0.1", "same")):
        expected = scipy.stats.ttest_ind(data[key][0].mean(axis=1), ql_means, equal_var=False).pvalue
        assert np.isclose(_row(summary, label, "J_avg").p_welch, expected, rtol=1e-12)
    assert _row(summary, "pCTQL ω=0.05", "J_avg").p_welch < 0.05 < _row(summary, "pCTQL ω=0.1", "J_avg").p_welch


def test_bold_exactly_where_p_below_005(synthetic):
    _, page, summary, _ = synthetic
    html = page.read_text()
    headline = html.split('<h2 id="tables">')[1].split('<h2 id="figures">')[0]
    bold_cells = re.findall(r'<td class="sig">(?:<span class="nowrap">)?([^<]*)', headline)
    significant = summary[summary.significant & summary.reward.eq("distance")]
    assert len(bold_cells) == len(significant) > 0
    assert _row(summary, "pCTQL ω=0.05", "J_avg").significant
    assert not _row(summary, "pCTQL ω=0.1", "J_avg").significant
    # the bold J_avg cell of the clear set-up holds its mean
    mean = _row(summary, "pCTQL ω=0.05", "J_avg")["mean"]
    assert any(c.strip().startswith(report._fmt(mean)) for c in bold_cells)


def test_holm_hedges_and_bootstrap(synthetic):
    _, _, summary, data = synthetic
    part = summary[summary.metric == "J_avg"]
    np.testing.assert_allclose(part.p_holm, stats.holm(part.p_welch.to_numpy()), equal_nan=True)
    x, y = data["clear"][0].mean(axis=1), data["ql"][0].mean(axis=1)
    pooled = np.sqrt(((S - 1) * x.var(ddof=1) + (S - 1) * y.var(ddof=1)) / (2 * S - 2))
    g = (x.mean() - y.mean()) / pooled * (1 - 3 / (4 * 2 * S - 9))
    assert np.isclose(_row(summary, "pCTQL ω=0.05", "J_avg").hedges_g, g)
    r = _row(summary, "pCTQL ω=0.05", "J_avg")
    assert r.ci_low < x.mean() < r.ci_high and np.isclose(r["mean"], x.mean()) and np.isclose(r.sd, x.std(ddof=1))


def test_holm_by_hand():
    np.testing.assert_allclose(stats.holm([0.01, 0.04, 0.03, 0.005]), [0.03, 0.06, 0.06, 0.02])
    np.testing.assert_allclose(stats.holm([0.5, np.nan, 0.01]), [0.5, np.nan, 0.02])


def test_missing_pieces_say_na_and_why(synthetic):
    _, page, summary, _ = synthetic
    e_t = _row(summary, "CTQL", "E_t")
    assert e_t.n_value == 3 and e_t["mean"] == 36 and "3/6 sessions without a value (censored" in e_t.note
    gym = _row(summary, "pCTQL ω=0.01", "J_avg", reward="gym")
    assert np.isnan(gym.p_welch) and gym.comparison.startswith("no QL baseline")
    assert not gym.significant
    html = page.read_text()
    assert "n/a: no QL baseline with this reward" in html and "censored" in html
    # E_t everywhere else is the first episode closing 31 goal episodes in a row
    assert _row(summary, "QL", "E_t")["mean"] == 31


def test_claims_that_need_set_ups_the_store_lacks_are_folded_below_the_checked_ones(synthetic):
    """A store with part of the paper grid (5 of its 13 set-ups here): the claims it checks stay in the table, the
    ones that are n/a for set-ups it does not have go under one folded line that counts them."""
    from markupsafe import escape

    store, page, _, _ = synthetic
    claims = pd.read_csv(page.parent / "synthetic" / "claims.csv", keep_default_na=False)  # "n/a" is a verdict
    needing = claims[(claims.verdict == "n/a") & claims.note.str.startswith("needs ")]
    assert 0 < len(needing) < len(claims)
    html = page.read_text()
    checked, folded = html.split('<details class="needing">', 1)
    checked = checked[checked.index('id="claims"'):]
    folded = folded[:folded.index("</table></details>")]
    assert f"<summary>{len(needing)} more claims need set-ups this store does not have" in folded
    for row in claims.itertuples():
        cell = f'<td class="l">{escape(row.claim)}</td>'
        assert (cell in folded) == (row.Index in needing.index) and (cell in checked) != (cell in folded), row.claim


def test_single_session_no_invented_p(tmp_path):
    j = np.ones((1, E))
    store = synthetic_store(tmp_path / "store", [("ql", "distance", 0.01, j, j > 0),
                                                 ("pctql", "distance", 0.01, j * 2, j > 0)])
    report.build(store, tmp_path / "reports", name="one", figures=[])
    summary = pd.read_csv(tmp_path / "reports" / "one" / "summary.csv")
    r = _row(summary, "pCTQL ω=0.01", "J_avg")
    assert np.isnan(r.p_welch) and "single session" in r.note and "fewer than 2 sessions" in r.comparison
    assert np.isnan(r.sd)


def test_report_from_smoke_store_matches_scipy(tmp_path):
    res = cli(["experiment=smoke", *TINY, f"results_dir={tmp_path}/store"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    res = cli([f"results_dir={tmp_path}/store", f"report_dir={tmp_path}/reports", "name=smoke"],
              cwd=tmp_path, module="ctrl_exp.report")
    assert res.returncode == 0, res.stderr[-2000:]
    summary = pd.read_csv(tmp_path / "reports" / "smoke" / "summary.csv")
    per = {}
    for d in (tmp_path / "store").iterdir():
        if d.name.startswith("."):
            continue
        ep = part_table(d, "episodes")
        per[d.name] = ep.groupby("session").J.mean().to_numpy()
    base = next(k for k in per if k.startswith("ql-distance"))
    other = next(k for k in per if k.startswith("pctql-distance"))
    expected = scipy.stats.ttest_ind(per[other], per[base], equal_var=False).pvalue
    got = summary[(summary.key == other) & (summary.metric == "J_avg")].p_welch.iloc[0]
    assert np.isclose(got, expected, rtol=1e-12)
    index = (tmp_path / "reports" / "index.html").read_text()
    assert 'href="smoke.html"' in index


def test_index_lists_every_report(synthetic, tmp_path):
    store = synthetic[0]
    for name in ("first", "second"):
        report.build(store, tmp_path, name=name, select=["ql-*", "pctql-distance-*"], figures=[])
    index = (tmp_path / "index.html").read_text()
    assert 'href="first.html"' in index and 'href="second.html"' in index
    info = json.loads((tmp_path / "first" / "report.json").read_text())
    assert len(info["setups"]) == 3


def test_curves_selection_limits_the_learning_curves(synthetic, tmp_path):
    store = synthetic[0]
    full = report.build(store, tmp_path, name="all", figures=["curves", "learning"]).read_text()
    few = report.build(store, tmp_path, name="few", curves=["ql-*"], figures=["curves", "learning"]).read_text()
    img = re.compile(r'<img alt="Cumulative reward per episode J_e" src="([^"]+)"')
    assert img.search(few).group(1) != img.search(full).group(1)  # a different figure ...
    assert few.count("<img ") == full.count("<img ") == 2  # ... and the other figure still there
    with pytest.raises(report.ConfigError, match="^curves="):
        report.build(store, tmp_path, name="none", curves=["nothing-*"])


@pytest.mark.parametrize("args,message", [
    (["results_dir=/nonexistent/store"], "error: results_dir='/nonexistent/store' is not allowed"),
    (["select=[nothing-*]"], "error: select=['nothing-*'] is not allowed"),
    (["name=../evil"], "error: name='../evil' is not allowed"),
    (["bogus=1"], "error: bogus=1 is not allowed: expected a key of the config: ['curves', 'figures', 'name'"),
    (["figures=[curves,bogus]"], "error: figures=['curves', 'bogus'] is not allowed: expected null (every figure)"),
    (["figures=bogus"], "error: figures='bogus' is not allowed: expected null (every figure)"),  # as written
    (["figures=''"], "error: figures='' is not allowed: expected null (every figure)"),
    (["select=[]"], "error: select=[] is not allowed: expected null (every set-up), a glob pattern or a list of glob "
                    "patterns on set-up folder names; none selects no set-up, which makes no report"),
])
def test_report_bad_input(synthetic, args, message, tmp_path, monkeypatch):
    store = synthetic[0]
    base = [] if any(a.startswith("results_dir=") for a in args) else [f"results_dir={store}"]
    res = in_process(report.main, [*base, f"report_dir={tmp_path}", *args], tmp_path, monkeypatch, "ctrl-exp-report")
    assert res.returncode == 2 and res.stderr.startswith(message), res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def _chromium():
    return shutil.which("chromium") or shutil.which("chromium-browser")


CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.mark.skipif(_chromium() is None, reason="Debian's chromium is not installed (.ci/run installs it)")
def test_report_renders_in_headless_chromium(synthetic, tmp_path):
    _, page, _, _ = synthetic
    probe = tmp_path / "probe.html"
    probe.write_text(page.read_text().replace(
        "</body>", "<script>window.addEventListener('load', () => { const i = [...document.images]; "
        "document.title = 'images ' + i.filter(x => x.complete && x.naturalWidth > 0).length + '/' + i.length; "
        "});</script></body>"))
    flags = [*CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}"]
    dom = subprocess.run([_chromium(), *flags, "--virtual-time-budget=5000", "--dump-dom", probe.as_uri()],
                         capture_output=True, text=True, timeout=120, check=False)
    title = re.search(r"<title>(.*?)</title>", dom.stdout).group(1)
    n = page.read_text().count("<img ")
    assert n >= 5 and title == f"images {n}/{n}", title
    shot = tmp_path / "shot.png"
    subprocess.run([_chromium(), *flags, "--window-size=1400,3000", f"--screenshot={shot}", page.as_uri()],
                   capture_output=True, timeout=120, check=False)
    from PIL import Image
    im = np.asarray(Image.open(shot).convert("RGB"), dtype=float)
    assert im.shape[0] == 3000 and im.std() > 10  # not a blank page
    colourful = (np.abs(im[..., 0] - im[..., 2]) > 60).mean()  # the plotted curves and bars
    assert colourful > 0.001


def test_baseline_must_share_the_configuration(tmp_path):
    """A QL run with other sizes is no baseline: the comparison says so instead of testing."""
    ql = np.ones((3, 40)) + np.arange(3)[:, None]
    other = np.ones((3, 30)) * 5 + np.arange(3)[:, None]
    store = synthetic_store(tmp_path / "store", [("ql", "distance", 0.01, ql, ql > 0),
                                                 ("pctql", "distance", 0.01, other, other > 0)])
    report.build(store, tmp_path / "reports", name="mixed", figures=[])
    summary = pd.read_csv(tmp_path / "reports" / "mixed" / "summary.csv")
    r = _row(summary, "pCTQL ω=0.01", "J_avg")
    assert np.isnan(r.p_welch) and "otherwise the same configuration" in r.comparison


def test_report_on_a_corrupt_store_is_one_line(synthetic, tmp_path):
    store = tmp_path / "store"
    shutil.copytree(synthetic[0], store)
    victim = next(d for d in store.iterdir() if d.name.startswith("ql-")) / "sessions" / "00000" / "control.parquet"
    victim.write_bytes(b"not parquet at all")
    res = cli([f"results_dir={store}", f"report_dir={tmp_path}/r"], cwd=tmp_path, module="ctrl_exp.report")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr.startswith("error: results store: ") and "control.parquet" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and not (tmp_path / "r").exists()


def test_figures_option_draws_those_alone_and_the_page_says_which_are_not(synthetic, tmp_path):
    store, page, _, _ = synthetic
    every = page.read_text()
    captions = re.findall(r'<img alt="([^"]+)"', every)
    assert "Not drawn" not in every and len(captions) >= 6
    none = report.build(store, tmp_path, name="none", figures=[]).read_text()
    assert "<img " not in none
    assert f"Not drawn (the figures option): {', '.join(report.FIGURE_NAMES)}." in none
    two = report.build(store, tmp_path, name="two", figures=["tutor_used", "curves"]).read_text()
    assert re.findall(r'<img alt="([^"]+)"', two) == ["Cumulative reward per episode J_e",
                                                      "Steps that used the control tutor"]  # the page's order
    left = [n for n in report.FIGURE_NAMES if n not in ("curves", "tutor_used")]
    assert f"Not drawn (the figures option): {', '.join(left)}." in two
    # the tables and the tests are the full report's
    for stem in ("summary", "session_metrics", "claims"):
        assert (tmp_path / "two" / f"{stem}.csv").read_bytes() == \
            (page.parent / "synthetic" / f"{stem}.csv").read_bytes(), stem
    img = re.compile(r'<img alt="Steps that used the control tutor" src="([^"]+)"')
    assert img.search(two).group(1) == img.search(every).group(1)  # the same figure, bit for bit
    one = report.build(store, tmp_path, name="one", figures="tutor_used").read_text()  # a name alone
    assert re.findall(r'<img alt="([^"]+)"', one) == ["Steps that used the control tutor"]
    with pytest.raises(report.ConfigError, match=r"^figures='learn' is not allowed"):
        report.build(store, tmp_path, name="bad", figures="learn")


@pytest.mark.parametrize("arg,message", [
    ("figures=${nope}", "error: figures: Interpolation key 'nope' not found"),
    ("+figs=curves", "error: figs='curves' is not allowed: expected a key of the report's config"),
    ("figures=curves,learning", "error: figures=curves,learning is a sweep (several values), which runs only as a "
                                "multirun (-m); for a list write figures=[a,b]"),
])
def test_report_config_mistakes_are_one_line(synthetic, arg, message, tmp_path, monkeypatch):
    res = in_process(report.main, [f"results_dir={synthetic[0]}", f"report_dir={tmp_path}/r", arg], tmp_path,
                     monkeypatch, "ctrl-exp-report")
    assert res.returncode == 2 and res.stderr.startswith(message), res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and not (tmp_path / "r").exists()


def test_report_bad_input_in_its_own_process_is_one_line_and_exit_2(synthetic, tmp_path):
    """The refusals above, called in the test's process, end as the command does: here the command itself."""
    res = cli([f"results_dir={synthetic[0]}", f"report_dir={tmp_path}/r", "name=../evil"], cwd=tmp_path,
              module="ctrl_exp.report")
    assert res.returncode == 2 and res.stderr.startswith("error: name='../evil' is not allowed"), res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and res.stdout == "" and not (tmp_path / "r").exists()


def test_a_store_of_several_tutors_gets_a_claims_group_per_tutor_and_integrator(tmp_path, monkeypatch):
    """The claims need one tutor: a group per tutor of each integrator, each with that integrator's QL baseline,
    checked (no claim n/a for "different tutors"), the first of each integrator open and the others folded, each with
    the command of a page of its own (a name of its own: the integrators' groups have the same tutors)."""
    import html as html_lib

    from .helpers import run_in_process

    store = tmp_path / "store"
    for integrator in ("semi_implicit", "euler"):
        run_in_process(["grid=[{agent: ql},{agent: ctql, tutor: paper},{agent: ctql, tutor: energy}]",
                        f"env.integrator={integrator}", *TINY, f"results_dir={store}"])
    text = html_lib.unescape(report.build(store, tmp_path / "reports", name="two", figures=[]).read_text())
    assert "different tutors" not in text and "several set-ups of" not in text
    # each tutor named, the paper's linear one too (its stored label says no tutor)
    assert {"CTQL [paper tutor] (euler)", "CTQL [energy tutor] (semi_implicit)"} <= set(
        re.findall(r'<td class="l">(CTQL [^<]*)</td>', text))
    commands = re.findall(r"This group on a page of its own: <code>python -m ctrl_exp\.report results_dir=\S+ "
                          r"report_dir=\S+ name=(\S+) select=\[([^\]]+)\]", text)
    # each group by where it departs from the paper's settings: the integrator, the tutor by its option
    assert sorted(name for name, _ in commands) == [
        "store-euler-env.integrator-euler", "store-euler-tutor-energy--env.integrator-euler",
        "store-semi_implicit-paper-settings", "store-semi_implicit-tutor-energy"]
    for name, select in commands:
        keys = select.split(",")
        assert len(keys) == 2 and keys[0].startswith("ql-") and keys[1].startswith("ctql-"), (name, keys)
    claims_part = text.split('id="claims"')[1].split('id="tests"')[0]
    opened = claims_part.split("more groups of set-ups")[0]
    assert re.findall(r"integrator <b>(\w+)</b> and \S+ \S+ \S+ \(([^)]+)\)", opened) == [
        ("semi_implicit", "the paper's settings"), ("euler", "env.integrator=euler")]
    assert len(re.findall(r'<details class="group">', claims_part)) == 2
    table = pd.read_csv(tmp_path / "reports" / "two" / "claims.csv", keep_default_na=False)
    assert sorted(set(zip(table.integrator, table.settings))) == [
        ("euler", "env.integrator=euler"), ("euler", "tutor=energy, env.integrator=euler"),
        ("semi_implicit", "the paper's settings"), ("semi_implicit", "tutor=energy")]
    # the claims are checked per tutor: the paper tutor's rollout alone has a verdict in each integrator's group (with
    # forward Euler it swings up: the paper's claim does not hold there); the energy tutor is not the claim's kind
    rollout = {(r.integrator, r.settings): r for r in table[table.id == "tutor.no_swing_up"].itertuples()}
    assert rollout["semi_implicit", "the paper's settings"].verdict == "holds"
    assert rollout["euler", "env.integrator=euler"].verdict == "does not hold"
    for where in (("euler", "tutor=energy, env.integrator=euler"), ("semi_implicit", "tutor=energy")):
        energy = rollout[where]
        assert energy.verdict == "n/a" and energy.note == ("needs the paper's kind of tutor (linear, the grid torque "
                                                           "nearest to -Kx); this group's: the energy tutor")
    # the index sets side by side the group of each integrator the page shows open, and counts the folded ones
    index = (tmp_path / "reports" / "index.html").read_text().split("side by side")[1]
    assert re.findall(r"<th>([^<]*)</th>", index) == ["claim", "two (semi_implicit)", "two (euler)"]
    assert "2 more groups (other configurations) are on the reports' pages" in index
    alone = pd.read_csv(tmp_path / "reports" / "two" / "tutor_competence.csv")  # read tutor by tutor
    assert list(alone.tutor) == sorted(alone.tutor) and len(set(alone.tutor)) == 2
    assert list(alone.integrator) == ["euler", "semi_implicit"] * 2
    # a plant line per integrator, its set-ups named (three each); the censored sessions as k of n, set-ups without
    # one left out
    plants = re.findall(r"<li>(pendulum: [^<]*)</li>", text)
    assert len(plants) == 2 and all(p.count(" (distance)") == 3 for p in plants), plants
    assert "<p>." not in text and "<p>Plants:</p>" in text
    line = re.search(r"Censored sessions \(no E_t\): ([^<]*)\.</p>", text).group(1)
    # 30 episodes: no session closes the 31 goal episodes in a row that E_t needs, so every session is censored (the
    # notices say so once, at the top)
    assert ("E = 30 is below the 31 goal episodes in a row that E_t needs: no session of those 6 set-ups can have an "
            "E_t or a J_avg,t (each is censored); run episodes=31 or more for them.") in text
    assert re.findall(r"\(distance\): (\d+) of (\d+)", line) == [("2", "2")] * 6, line
    monkeypatch.setattr(report, "LISTED", 2)  # more set-ups than are named: counted
    counted = report.build(store, tmp_path / "reports", name="counted", figures=[]).read_text()
    assert re.findall(r"<li>pendulum: [^<]*integrator (\w+)[^<]* \((\d) set-ups\)</li>", counted) == [
        ("euler", "3"), ("semi_implicit", "3")]
    name, select = commands[0]
    apart = report.build(store, tmp_path / "reports", name=name, select=select.split(","), figures=[]).read_text()
    assert "on a page of its own" not in apart and "different tutors" not in apart
