"""The report's figures as drawn, on a paper grid and on the cart-pole's 16 set-ups (tiny sizes, real runs): no two
texts overlap (matplotlib's rendered bounding boxes), at most 8 curves share an axes, one colour per set-up on the
whole page with a hue per learner and scheme, units on the value axes, and a panel without values says why."""

import colorsys
import itertools
import json
import re

import matplotlib
import matplotlib.text
import numpy as np
import pandas as pd
import pytest

from ctrl_exp import report
from ctrl_exp.report import figures as fg

from .helpers import TINY, run_in_process
from .test_report import CHROMIUM_FLAGS, _chromium

matplotlib.use("Agg")


def _run(store, *overrides):
    run_in_process([*overrides, *TINY, f"results_dir={store}"])
    return store


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("figures")
    tutors = tmp / "tutors"  # a tutor study: four tutors, both integrators, 12 set-ups of one learner
    for integrator in ("semi_implicit", "euler"):
        _run(tutors, f"env.integrator={integrator}", "grid=[{agent: ql},{agent: ctql, tutor: paper},{agent: ctql, "
             "tutor: energy},{agent: pctql, omega: 0.05, tutor: energy},{agent: ctql, tutor: near_top},{agent: ctql, "
             "tutor: energy_wrong_model}]")
    return {"paper": _run(tmp / "paper", "experiment=paper"), "cartpole": _run(tmp / "cartpole", "experiment=cartpole"),
            "tutors": tutors}


@pytest.fixture(scope="module")
def figures(stores):
    """Every figure of both studies, drawn once for the module's tests."""
    import matplotlib.pyplot as plt

    plt.rcParams["figure.max_open_warning"] = 0  # every figure kept open for the tests to read
    yield {study: _drawn(store) for study, store in stores.items()}
    plt.close("all")


def _inputs(store):
    setups, _ = report.load(store)
    per = pd.concat([report.session_metrics(sd) for sd in setups], ignore_index=True)
    competence = report.tutor_competence(setups)
    effects = report.tutor_effects(setups, per, competence) if len(competence) else pd.DataFrame()
    return setups, report.summarise(setups, per), effects


def _drawn(store) -> dict:
    """Each figure of the report as the matplotlib figure it draws (not only its PNG), by name."""
    setups, summary, effects = _inputs(store)
    out, orig = {}, fg.png
    try:
        for name, _, draw in report.FIGURES:
            fg.png = lambda fig, name=name: out.setdefault(name, fig) and "data:"
            draw(setups, setups, summary, effects)
    finally:
        fg.png = orig
    return out


def drawn_texts(fig) -> list:
    """(text artist, its rendered box) of every text the figure draws; tick labels only of the ticks inside the
    view (matplotlib keeps labels of the others, undrawn). Laid out as drawn (constrained layout included) without
    rasterising: the boxes are those of a full draw to within a thousandth of a pixel (two full draws differ as much),
    in half the time."""
    fig.draw_without_rendering()
    renderer = fig.canvas.get_renderer()
    ticks, shown = set(), []
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            pad = (hi - lo) * 1e-9
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                for label in (tick.label1, tick.label2):
                    ticks.add(id(label))
                    if (ax.get_visible() and ax.axison and label.get_visible() and label.get_text().strip()
                            and lo - pad <= tick.get_loc() <= hi + pad):
                        shown.append(label)
    for t in fig.findobj(matplotlib.text.Text):
        if id(t) not in ticks and t.get_visible() and t.get_text().strip() and (t.axes is None
                                                                                 or t.axes.get_visible()):
            shown.append(t)
    return [(t, t.get_window_extent(renderer)) for t in shown]


def overlapping(fig, tolerance=0.5) -> list[tuple[str, str]]:
    out = []
    for (a, box_a), (b, box_b) in itertools.combinations(drawn_texts(fig), 2):
        if (min(box_a.x1, box_b.x1) - max(box_a.x0, box_b.x0) > tolerance
                and min(box_a.y1, box_b.y1) - max(box_a.y0, box_b.y0) > tolerance):
            out.append((a.get_text(), b.get_text()))
    return out


def test_the_overlap_check_sees_text_drawn_over_text():
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.text(0.5, 0.5, "first label")
    ax.text(0.52, 0.5, "second label")
    assert overlapping(fig) == [("first label", "second label")]
    fig, ax = plt.subplots()
    ax.set_xticks(range(12))
    ax.set_xticklabels([f"a long set-up name {i}" for i in range(12)])  # piled on each other
    assert len(overlapping(fig)) >= 10
    plt.close("all")


@pytest.mark.parametrize("study", ["paper", "cartpole", "tutors"])
def test_no_two_texts_of_any_figure_overlap(figures, study):
    figures = figures[study]
    assert {"curves", "learning", "control", "robustness", "trajectories", "tutor_effects"} <= set(figures)
    if study != "paper":
        assert "tutor_study" in figures  # two tutors or more
    for name, fig in figures.items():
        assert overlapping(fig) == [], name


def test_a_reward_of_few_set_ups_gets_a_short_row_of_panels(figures):
    """The cart-pole study: 2 set-ups with the distance reward, 14 with gym's; in the figures of a row per reward,
    each row is as tall as its set-ups need (about the same height per set-up), not as the longest row."""
    for name in ("learning", "control", "robustness"):
        fig = figures["cartpole"][name]
        fig.draw_without_rendering()
        tall = {reward: max(ax.get_position().height for ax in fig.axes if f"({reward})" in ax.get_title())
                for reward in ("distance", "gym")}
        assert tall["distance"] < 0.4 * tall["gym"], (name, tall)


def test_at_most_eight_curves_share_an_axes_and_every_set_up_is_drawn_once(stores, figures):
    setups, _ = report.load(stores["cartpole"])
    assert len(setups) == 16
    fig = figures["cartpole"]["curves"]
    drawn = [line.get_label() for ax in fig.axes for line in ax.get_lines()]
    assert max(len(ax.get_lines()) for ax in fig.axes) <= fg.MAX_CURVES
    assert sorted(drawn) == sorted(sd.label for sd in setups)
    # beyond eight, one axes per learner: its untutored baseline beside every tutored set-up compared with it
    from ctrl_exp.report.analysis import baseline_name, learner_of

    of = {(sd.reward, sd.label): sd for sd in setups}
    split = [ax for ax in fig.axes if " · baseline " in ax.get_title()]
    assert len(split) == 3  # the gym reward's 14 set-ups: QL's 6, SARSA's 4, Expected SARSA's 4
    for ax in split:
        reward, baseline = re.fullmatch(r"reward: (\w+) · baseline (.+)", ax.get_title()).groups()
        mine = [of[reward, line.get_label()] for line in ax.get_lines()]
        assert {learner_of(sd) for sd in mine} == {learner_of(mine[0])} and baseline_name(mine[0]) == baseline
        assert baseline in [line.get_label() for line in ax.get_lines()]
    # a family (learner, scheme and tutor) is never split across axes when it fits in one
    for ax in fig.axes:
        assert ax.get_legend() is None or ax.get_legend().get_bbox_to_anchor().x0 > ax.get_window_extent().x1 - 1


def test_one_colour_per_set_up_on_the_page_a_hue_per_family(stores, figures):
    setups, _ = report.load(stores["paper"])
    colours = fg.colors(setups)
    by_label = {}
    for sd in setups:  # QL distance and QL gym: one set-up name, one colour
        assert by_label.setdefault(sd.label, colours[sd.key]) == colours[sd.key]
    assert len(set(by_label.values())) == len(by_label)
    hue = {fg.family(label): colorsys.rgb_to_hls(*c)[0] for label, c in by_label.items()}
    assert set(hue) == {"QL", "CTQL", "pCTQL"} and len({round(h, 3) for h in hue.values()}) == 3
    # pCTQL's omegas: shades of one hue, lighter for a smaller omega
    shades = [colorsys.rgb_to_hls(*by_label[f"pCTQL ω={w:g}"]) for w in (0.001, 0.005, 0.01, 0.05, 0.1)]
    assert len({round(h, 3) for h, _, _ in shades}) == 1
    assert [s[1] for s in shades] == sorted((s[1] for s in shades), reverse=True)
    # the figures draw a set-up in the page's colour
    for ax in figures["paper"]["curves"].axes:
        for line in ax.get_lines():
            assert matplotlib.colors.to_rgb(line.get_color()) == pytest.approx(by_label[line.get_label()])


def test_value_axes_have_units_and_an_empty_panel_says_why(figures):
    figures = figures["cartpole"]
    for name in ("curves", "tutor_used"):
        assert all("[" in ax.get_ylabel() for ax in figures[name].axes if ax.axison), name
    for name in ("learning", "control", "robustness"):
        assert all("[" in ax.get_xlabel() for ax in figures[name].axes if ax.axison), name
    # a panel turned off (no session has a value) holds the reason
    off = [ax for name in ("learning", "control") for ax in figures[name].axes if not ax.axison]
    assert off and all(any(t.get_text().startswith(("no session has a value", "no set-up"))
                           for t in ax.texts) for ax in off)


def test_the_tutor_studys_markers_say_what_they_mark(figures):
    fig = figures["cartpole"]["tutor_study"]
    (legend,) = fig.legends  # below the panels
    legend = [t.get_text() for t in legend.get_texts()]
    # the cart-pole's one integrator, named for it, and its tutors by their conf/tutor option
    assert [t for t in legend if "Euler" in t] == ["cartpole: forward Euler (hollow)"]
    assert "tutor cartpole_lqr" in legend and "tutor cartpole_pole_only" in legend
    assert any("SARSA" in t for t in legend)  # the schemes of every learner, not CTQL/pCTQL only


def test_the_tutor_studys_share_axis_spans_0_to_100_percent_and_no_tick_passes_it(figures):
    """The points of one share sit side by side (an offset per scheme); the axis is the share's whole range, so a
    tutor that always reaches the goal does not read as 103%."""
    assert "tutor_study" in figures["cartpole"]  # two tutors
    for study in [s for s in figures if "tutor_study" in figures[s]]:
        for ax in figures[study]["tutor_study"].axes:
            if not ax.axison:
                continue
            lo, hi = ax.get_xlim()
            assert lo < 0 and hi > 100, (study, lo, hi)
            assert [float(t) for t in ax.get_xticks()] == [0, 20, 40, 60, 80, 100]
            xs = [x for line in ax.lines for x in line.get_xdata()]
            assert xs and lo < min(xs) and max(xs) < hi


def test_a_store_of_both_plants_states_each_plants_x_max_and_eta(stores, tmp_path):
    import shutil

    both = tmp_path / "both"
    shutil.copytree(stores["paper"], both)
    for d in stores["cartpole"].iterdir():
        if not d.name.startswith("."):
            shutil.copytree(d, both / d.name)
    html = report.build(both, tmp_path / "r", name="both", figures=[]).read_text()
    setups, _ = report.load(both)
    intro = html.split('<h2 id="claims">')[0]
    for plant in ("pendulum", "cartpole"):
        meta = next(sd.meta for sd in setups if sd.meta.get("plant", "pendulum") == plant)
        stated = f"{plant} (N = {meta['steps']}): x_max = {report.fmt(meta['x_max'], 5)}, &eta; = " \
                 f"{report.fmt(meta['eta'], 4)}"
        assert stated in intro, stated
    # the deviations state each plant's robustness design (its perturbed constants and its start box)
    deviations = html.split('<h2 id="deviations">')[1]
    assert "the pendulum: 5 Latin-hypercube set-ups" in deviations and "theta_dot0 in [-8, 8]" in deviations
    assert "the cartpole: 5 Latin-hypercube set-ups" in deviations and "masspole" in deviations


@pytest.mark.skipif(_chromium() is None, reason="Debian's chromium is not installed (.ci/run installs it)")
def test_the_paper_cartpole_and_used_by_pages_load_every_image_and_the_paper_page_is_short(stores, tmp_path):
    """In headless Chromium at 1400 px: every image of each page loads, no console message is an error, and the
    paper grid's page (folded full statistics) is under 10,000 px tall."""
    import re
    import subprocess

    used_by = _run(tmp_path / "used_by",  # the README's used-by grid, agent=ctql,pctql omega=0.001,0.01, in one job
                   "grid=[{agent: ctql},{agent: pctql, omega: 0.001},{agent: pctql, omega: 0.01}]")
    # the paper page whole (its height is measured), the others with the figures of most text (a build draws them all)
    pages = {name: report.build(store, tmp_path / "reports", name=name, figures=figures)
             for name, store, figures in (("paper", stores["paper"], None),
                                          ("cartpole", stores["cartpole"], ["curves", "tutor_study", "robustness"]),
                                          ("used_by", used_by, ["learning", "tutor_effects"]))}
    for name, page in pages.items():
        html = page.read_text()
        if name == "used_by":  # its untutored baseline came with it: J_avg of each tutored set-up tested against QL
            summary = pd.read_csv(page.parent / name / "summary.csv")
            tested = summary[(summary.metric == "J_avg") & (summary.comparison != "baseline")]
            assert len(tested) == 3 and tested.p_welch.notna().all() and "against Q-learning (QL)" not in html
            assert "compared with Q-learning (QL)" in html
        probe = page.with_name(f"probe-{name}.html")
        probe.write_text(html.replace(
            "</body>", "<script>window.addEventListener('load', () => { const i = [...document.images]; "
            "document.title = 'images ' + i.filter(x => x.complete && x.naturalWidth > 0).length + '/' + i.length"
            " + ' height ' + document.documentElement.scrollHeight; });</script></body>"))
        flags = [*CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / ('profile-' + name)}", "--window-size=1400,1000",
                 "--enable-logging=stderr", "--v=0"]
        run = subprocess.run([_chromium(), *flags, "--virtual-time-budget=5000", "--dump-dom", probe.as_uri()],
                             capture_output=True, text=True, timeout=120, check=False)
        title = re.search(r"<title>images (\d+)/(\d+) height (\d+)</title>", run.stdout)
        assert title, (name, run.stdout[:300])
        loaded, total, height = map(int, title.groups())
        assert total == html.count("<img ") >= 2 and loaded == total, (name, loaded, total)
        assert not [line for line in run.stderr.splitlines() if "CONSOLE" in line and "rror" in line], name
        if name == "paper":
            assert height < 10_000, height


def test_a_learner_with_more_set_ups_than_fit_gets_an_axes_per_tutor_each_with_its_baseline(stores, figures):
    """Twelve set-ups of Q-learning with four tutors: one axes per tutor, each with both QL baselines (one per
    integrator) beside that tutor's set-ups, at most two axes side by side."""
    from ctrl_exp.labels import tutor_name

    setups, _ = report.load(stores["tutors"])
    ctql = [(tutor_name(sd), sd.meta["integrator"]) for sd in setups if sd.meta["agent"] == "ctql"]
    assert ctql == sorted(ctql) and len(ctql) == 8  # the page's order: by tutor, then integrator, within a scheme
    fig = figures["tutors"]["curves"]
    drawn = [ax for ax in fig.axes if ax.get_lines()]
    titles = sorted(ax.get_title() for ax in drawn)
    assert titles == [f"reward: distance · baseline QL, tutor {t}"
                      for t in ("energy", "energy_wrong_model", "near_top", "paper")]
    of = {sd.label: sd for sd in setups}
    for ax in drawn:
        for line in ax.get_lines():  # two integrators in one axes: forward Euler's dashed
            assert line.get_linestyle() == ("--" if of[line.get_label()].meta["integrator"] == "euler" else "-")
        mine = [of[line.get_label()] for line in ax.get_lines()]
        assert sorted(sd.label for sd in mine if sd.meta["agent"] == "ql") == ["QL (euler)", "QL (semi_implicit)"]
        assert len({json.dumps(sd.meta["identity"]["tutor"]) for sd in mine if sd.meta["agent"] != "ql"}) == 1
    assert {round(ax.get_position().x0, 2) for ax in fig.axes} == {round(ax.get_position().x0, 2)
                                                                   for ax in fig.axes[:2]}  # two columns


def test_the_tutor_study_figure_keeps_its_texts_apart_with_values_in_every_panel(stores):
    """The tiny sessions leave E_t censored (its panel says so): with values in both panels, four tutors' long
    names and both panels' titles still do not overlap."""
    import matplotlib.pyplot as plt

    _, _, effects = _inputs(stores["tutors"])
    values = np.linspace(-300, 300, len(effects))
    effects = effects.assign(diff=values, ci_low=values - 50, ci_high=values + 50)
    drawn, orig = [], fg.png
    try:
        fg.png = lambda fig: drawn.append(fig) or "data:"
        fg.tutor_study(effects)
    finally:
        fg.png = orig
    (fig,) = drawn
    assert all(ax.get_lines() for ax in fig.axes) and effects.tutor.nunique() == 4
    assert overlapping(fig) == []
    plt.close(fig)
