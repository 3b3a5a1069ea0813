"""The group-sequential design against independent truth: the published Lan-DeMets O'Brien-Fleming bounds, and the
procedure simulated on synthetic sessions (unequal variances, censoring) under the null and an alternative."""

import json
import math
import re
import warnings

import numpy as np
import pytest

from ctrl_exp import sequential as sq

# the values tabulated for Lan and DeMets' O'Brien-Fleming-type spending function with 5 equally spaced looks,
# two-sided alpha = 0.05
PUBLISHED = [4.877, 3.357, 2.680, 2.290, 2.031]


def test_the_efficacy_bounds_are_the_published_ones():
    bounds = sq.efficacy_bounds([0.2, 0.4, 0.6, 0.8, 1.0], 0.05)
    np.testing.assert_allclose(bounds, PUBLISHED, atol=0.002)


def test_the_whole_alpha_is_spent_and_no_more():
    design = sq.Design(batch=5, maximum=30)
    assert design.looks == [5, 10, 15, 20, 25, 30]
    assert design.power(0.0, futility=False) == pytest.approx(0.05, abs=2e-4)  # rejection under the null
    c, a = design.bounds()
    assert (np.diff(c) < 0).all() and (a <= c).all() and a[-1] == 0  # bounds fall; futility never above efficacy
    assert sq.Design(batch=7, maximum=30).looks == [7, 14, 21, 28, 30]  # the last look at the maximum


def _simulate(design, rng, n_reps, mean_x, sd_x, sd_y, censor):
    """The procedure's decisions (sequential.decide) on n_reps pairs of synthetic session sequences, their z at each
    look from scipy's Welch test on the sessions so far (vectorised over the pairs); and beside it the naive
    procedure's rejection rate: Welch at p < alpha after every batch, stopping at the first significant look."""
    from scipy import stats as st

    x = rng.normal(mean_x, sd_x, (n_reps, design.maximum))
    y = rng.normal(0.0, sd_y, (n_reps, design.maximum))
    x[rng.random(x.shape) < censor] = np.nan  # censored sessions: left out
    y[rng.random(y.shape) < censor] = np.nan
    z = np.empty((n_reps, len(design.looks)))
    for k, n in enumerate(design.looks):
        with warnings.catch_warnings():  # a group with fewer than 2 values left: NaN, as the module's z
            warnings.simplefilter("ignore")
            res = st.ttest_ind(x[:, :n], y[:, :n], axis=1, equal_var=False, nan_policy="omit")
            diff = np.nanmean(x[:, :n], axis=1) - np.nanmean(y[:, :n], axis=1)
        z[:, k] = np.copysign(st.norm.isf(np.asarray(res.pvalue) / 2), diff)
    for i in range(3):  # the module's own statistic is this one
        assert sq.z_of(x[i, :design.looks[1]], y[i, :design.looks[1]]) == pytest.approx(z[i, 1], rel=1e-9)
    bounds = design.bounds()
    def decisions(futility):
        return np.array([next(d for k in range(len(design.looks))
                              if (d := sq.decide(design, bounds, k, z[i, k], futility))) for i in range(n_reps)])

    naive = (np.abs(z) >= st.norm.isf(design.alpha / 2)).any(axis=1).mean()
    return decisions(True), decisions(False), naive


def test_under_the_null_the_type_one_error_holds_over_all_looks_where_naive_repeated_tests_inflate_it():
    """2000 simulated comparisons with equal means, sd 1 against 3, 20% of sessions censored, 6 looks."""
    design = sq.Design(batch=5, maximum=30)
    decisions, never_futile, naive = _simulate(design, np.random.default_rng(1), 2000, 0.0, 1.0, 3.0, 0.2)
    rate = (decisions == "rejected").mean()
    mc = 3 * math.sqrt(0.05 * 0.95 / 2000)  # three Monte-Carlo standard errors
    assert rate <= 0.05 + mc, rate
    worst = (never_futile == "rejected").mean()  # the futility stops never taken: the efficacy bounds alone
    assert rate <= worst <= 0.05 + mc, worst
    assert naive > 0.05 + mc and naive > 1.5 * rate, (naive, rate)  # what looking six times at p < 0.05 costs


def test_under_the_alternative_the_power_is_the_designs():
    """2000 simulated comparisons with a difference of 1 sd: the rejection rate is the normal-theory power of the
    design with its futility stops (Design.power), within Monte-Carlo error and the small-sample gap between Welch's
    t and z; never taking a futility stop would reject more often."""
    design = sq.Design(batch=10, maximum=40)
    decisions, _, _ = _simulate(design, np.random.default_rng(2), 2000, 1.0, 1.0, 1.0, 0.0)
    expected = design.power(1.0)
    rate = (decisions == "rejected").mean()
    assert abs(rate - expected) < 3 * math.sqrt(expected * (1 - expected) / 2000) + 0.01, (rate, expected)
    assert design.power(1.0, futility=False) > expected
    stopped_early = np.isin(decisions, ["rejected", "futile"]).mean()
    assert stopped_early > 0.9  # with a large effect almost every comparison is decided before or at the maximum


AUTO = ["agent=pctql", "omega=0.05", "episodes=800", "steps=400", "robustness.setups=0", "progress=false",
        "sessions=auto", "sequential.batch=4", "sequential.maximum=12"]


def test_sessions_auto_stops_when_every_comparison_is_decided_and_stores_what_it_ran(tmp_path):
    from .helpers import cli, store_digest

    res = cli([*AUTO, "sequential.metrics=[J_avg]", f"results_dir={tmp_path}/auto", f"hydra.run.dir={tmp_path}/h"],
              cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    lines = res.stdout.splitlines()
    assert lines[0].startswith("look 1/3 (4 sessions): pCTQL ω=0.05 (distance) vs its baseline, J_avg: z = ")
    assert lines[0].endswith("(reject |z| >= 3.71, futile |z| < 0.00): go on")
    assert lines[1].startswith("look 2/3 (8 sessions)") and lines[1].endswith("decided: different (efficacy bound)")
    assert lines[2].startswith("computed pCTQL ω=0.05") and not any(line.startswith("look 3") for line in lines)
    # what it stored is what sessions=8 stores: the same bytes
    plain = cli([a for a in AUTO if not a.startswith(("sessions", "sequential"))] + ["sessions=8",
                f"results_dir={tmp_path}/eight", f"hydra.run.dir={tmp_path}/h"], cwd=tmp_path)
    assert plain.returncode == 0, plain.stderr[-2000:]
    assert store_digest(tmp_path / "auto") == store_digest(tmp_path / "eight")  # hidden .sequential/ left out
    kept = json.loads(next((tmp_path / "auto" / ".sequential").iterdir()).read_text())
    assert kept["metrics"]["J_avg"]["decision"] == "rejected" and kept["metrics"]["J_avg"]["sessions"] == 8
    from ctrl_exp.report import build

    page = build(tmp_path / "auto", tmp_path / "r").read_text()
    assert "Sessions until decided (sessions=auto)" in page
    assert re.search(r"J_avg</td><td class=\"l\">different \(efficacy bound\)</td><td>2 of 3</td><td>8</td>", page)


@pytest.mark.parametrize("args, needle", [
    (["sequential.maximum=3"], "error: sequential.maximum=3 is not allowed: expected an integer >= sequential.batch"),
    (["sequential.batch=1"], "error: sequential.batch=1 is not allowed: expected an integer in [2, 10000]"),
    (["sequential.alpha=0.7"], "error: sequential.alpha=0.7 is not allowed: expected a number in (0, 0.5)"),
    (["sequential.metrics=[k_g]"],
     "error: sequential.metrics=[k_g] is not allowed: expected a non-empty list of ['E_t', 'J_avg', 'J_avg_t']"),
    (["baseline=false"], "error: baseline=false is not allowed: expected true with sessions=auto"),
    (["sequential.effect=0"], "error: sequential.effect=0 is not allowed: expected a number > 0"),
])
def test_sessions_auto_refuses_bad_settings_in_one_line_before_anything_runs(tmp_path, capsys, args, needle):
    from ctrl_exp.preflight import preflight

    given = {a.split("=")[0] for a in args}
    base = [a for a in AUTO if a.split("=")[0] not in given]
    with pytest.raises(SystemExit) as exc:
        preflight([*base, *args, f"results_dir={tmp_path}/s", f"hydra.sweep.dir={tmp_path}/m"], "config")
    err = capsys.readouterr().err
    assert exc.value.code == 2 and needle in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "s").exists()


def test_sessions_auto_with_force_recomputes_the_first_look_only(tmp_path, capsys):
    from hydra import compose, initialize_config_dir

    from ctrl_exp.config import CONF_DIR
    from ctrl_exp.runner import run

    args = [a for a in AUTO if not a.startswith("episodes")] + ["episodes=50", "sequential.metrics=[J_avg]",
                                                                 f"results_dir={tmp_path}/s"]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        run(compose(config_name="config", overrides=args), overrides=args)
        first = capsys.readouterr().out
        forced = [*args, "force=true"]
        run(compose(config_name="config", overrides=forced), overrides=forced)
        again = capsys.readouterr().out
    (d,) = [p for p in (tmp_path / "s").iterdir() if p.name.startswith("pctql")]
    writes = json.loads((tmp_path / "s" / ".provenance" / f"{d.name}.json").read_text())["writes"]
    looks = first.count("look ")
    assert looks >= 1 and again.count("look ") == looks  # the same data, the same looks
    # a forced write starts the set-up's provenance anew: the forced run recomputed 0-3 at its first look, then
    # each later look added only its batch (recomputing at every look would leave one write of 0 ... n-1)
    assert [w["sessions"] for w in writes] == [list(range(4 * i, 4 * i + 4)) for i in range(looks)], writes


def test_sessions_auto_without_a_tutored_set_up_is_one_line(tmp_path):
    from .helpers import cli

    base = [a for a in AUTO if not a.startswith(("agent", "omega"))]
    res = cli([*base, "agent=ql", f"results_dir={tmp_path}/s", f"hydra.run.dir={tmp_path}/h"], cwd=tmp_path)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "sessions=auto is not allowed here: expected a command with a tutored set-up" in res.stderr


def test_a_multirun_of_sessions_auto_decides_each_jobs_comparisons_and_its_baselines_grow_with_them(tmp_path):
    from .helpers import cli

    res = cli(["-m", "experiment=smoke", "sessions=auto", "sequential.batch=2", "sequential.maximum=6",
               "sequential.metrics=[J_avg]", "episodes=200", "steps=100", "metrics.n_minus=20", "robustness.setups=0",
               "progress=false", f"results_dir={tmp_path}/s", f"hydra.sweep.dir={tmp_path}/m"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    lines = res.stdout.splitlines()
    # the two QL cells are the baselines of the three tutored ones: they compute nothing of their own
    assert sum(line.startswith("baseline QL") for line in lines) == 2, lines
    records = [json.loads(p.read_text()) for p in (tmp_path / "s" / ".sequential").iterdir()]
    assert len(records) == 3 and all(r["metrics"]["J_avg"]["decision"] for r in records)
    from ctrl_exp import store

    for r in records:  # each tutored set-up holds the sessions of its last look; its baseline at least as many
        n = r["metrics"]["J_avg"]["sessions"]
        assert store.stored_sessions(tmp_path / "s" / r["key"]) == list(range(n))
        assert len(store.stored_sessions(tmp_path / "s" / r["baseline"])) >= n


def test_a_multirun_of_sessions_auto_without_a_tutored_job_is_one_line(tmp_path, capsys):
    from ctrl_exp.preflight import preflight

    base = [a for a in AUTO if not a.startswith(("agent", "omega"))]
    with pytest.raises(SystemExit) as exc:
        preflight(["-m", *base, "agent=ql", "seed=0,1", f"results_dir={tmp_path}/s", f"hydra.sweep.dir={tmp_path}/m"],
                  "config")
    err = capsys.readouterr().err
    assert exc.value.code == 2 and len(err.strip().splitlines()) == 1, err
    assert "sessions=auto is not allowed here: expected a command with a tutored set-up" in err


def test_a_comparison_without_a_statistic_at_the_last_look_is_undecided_not_not_rejected():
    """z is NaN where a group has fewer than 2 values (every session censored): the looks go on, and at the last one
    nothing was tested, so the decision is "undecided" (the claims say n/a), not "maximum" (not rejected)."""
    design = sq.Design(batch=2, maximum=4)
    bounds = design.bounds()
    assert sq.decide(design, bounds, 0, math.nan) is None
    assert sq.decide(design, bounds, 1, math.nan) == "undecided"
    assert sq.decide(design, bounds, 1, 0.1) == "maximum"
    assert sq.decide(design, bounds, 1, 10.0) == "rejected"
    assert set(sq.DECISIONS) == {"rejected", "futile", "maximum", "undecided"}
