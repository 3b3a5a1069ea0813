"""The Optuna search (search.trials > 0): each trial is the set-up a plain run of its values computes, told what the
store holds (checked against a plain recomputation from the stored tables), served stored when asked again; the best
set-up re-measured on fresh sessions with scipy's interval; the Pareto front the non-dominated trials; every bad
setting one line before anything runs."""

import json
import math

import numpy as np
import pytest

SMALL = ["agent=pctql", "sessions=3", "episodes=300", "steps=100", "metrics.n_minus=20", "robustness.setups=20",
         "progress=false", "search.trials=4", "search.confirm=3",
         "+search.space.omega='tag(log, interval(0.001, 0.2))'"]
GOAL_WINDOW = 10  # the paper's E_t: the first episode that closes 10 goal episodes in a row (docs/model.md)


def _args(*extra):
    """SMALL with these overrides in place of its own of the same keys."""
    given = {a.split("=")[0] for a in extra}
    return [a for a in SMALL if a.split("=")[0] not in given] + list(extra)


def _run(args, capsys):
    from hydra import compose, initialize_config_dir

    from ctrl_exp.config import CONF_DIR
    from ctrl_exp.runner import run

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        run(compose(config_name="config", overrides=args), overrides=args)
    return capsys.readouterr().out.splitlines()


def _record(store):
    (path,) = (store / ".search").iterdir()
    return json.loads(path.read_text()), path.read_bytes()


def _objectives_by_hand(setup_dir, sessions, episodes):
    """E_t (censored: E + 1) and the goal share of the robustness rollouts, from the stored tables with pandas."""
    from .helpers import part_table

    ep, control = part_table(setup_dir, "episodes"), part_table(setup_dir, "control")
    e_t, share = [], []
    for s in sessions:
        run, first = 0, None
        for e, ok in enumerate(ep[ep.session == s].sort_values("episode").goal, start=1):
            run = run + 1 if ok else 0
            if run >= GOAL_WINDOW and first is None:
                first = e
        e_t.append(episodes + 1 if first is None else first)
        rows = control[(control.session == s) & (control.setup != "nominal")]
        share.append(rows.goal.mean())
    return np.array(e_t, float), np.array(share)


def test_each_trial_is_the_set_up_a_plain_run_computes_and_is_told_what_the_store_holds(tmp_path, capsys):
    from ctrl_exp import store

    from .helpers import store_digest

    lines = _run([*SMALL, f"results_dir={tmp_path}/s"], capsys)
    trials = [line for line in lines if line.startswith("trial ")]
    assert [t.split()[1] for t in trials] == ["1/4", "2/4", "3/4", "4/4"] and all("computed" in t for t in trials)
    # each line names its search (a preset runs several), by its set-up without the searched omega
    assert all(t.split()[2:6] == ["of", "pCTQL", "(distance,", "semi_implicit)"] for t in trials), trials
    record, _ = _record(tmp_path / "s")
    assert [t["number"] for t in record["trials"]] == [0, 1, 2, 3]
    for t in record["trials"]:
        omega = t["params"]["omega"]
        assert 0.001 <= omega <= 0.2
        e_t, _ = _objectives_by_hand(tmp_path / "s" / t["key"], range(3), 300)
        assert t["values"]["E_t"] == pytest.approx(e_t.mean(), abs=1e-12)
    # the first trial is what a plain run of its omega stores, under the same key, with the same bytes
    first = record["trials"][0]
    _run([a for a in SMALL if not a.startswith(("search", "+search"))] + [f"omega={first['params']['omega']!r}",
                                                                         f"results_dir={tmp_path}/plain"], capsys)
    searched = store_digest(tmp_path / "s")[first["key"]]  # without the fresh sessions 3-5 of the best set-up
    searched = {f: h for f, h in searched.items() if not f.startswith(tuple(f"sessions/{s:05d}/" for s in (3, 4, 5)))}
    assert store_digest(tmp_path / "plain")[first["key"]] == searched
    # the best set-up was measured again on sessions 3-5, its interval scipy's BCa bootstrap of their values
    import scipy.stats

    (best,) = record["best"]
    assert store.stored_sessions(tmp_path / "s" / best) == list(range(6))
    fresh, _ = _objectives_by_hand(tmp_path / "s" / best, range(3, 6), 300)
    kept = record["confirmed"][best]["E_t"]
    assert kept["values"] == fresh.tolist() and kept["mean"] == pytest.approx(fresh.mean())
    if np.ptp(fresh) > 0:
        ci = scipy.stats.bootstrap((fresh,), np.mean, n_resamples=9999, method="BCa",
                                   rng=np.random.default_rng(0)).confidence_interval
        assert kept["ci95"] == pytest.approx([ci.low, ci.high]) or not all(map(math.isfinite, ci))
    assert min(t["values"]["E_t"] for t in record["trials"]) == next(
        t["values"]["E_t"] for t in record["trials"] if t["key"] == best)


def test_the_same_search_again_serves_every_trial_stored_and_writes_the_same_record(tmp_path, capsys):
    from .helpers import store_digest

    args = _args("search.trials=3", "search.confirm=0", f"results_dir={tmp_path}/s")
    _run(args, capsys)
    before, raw = _record(tmp_path / "s")
    digest = store_digest(tmp_path / "s")
    lines = _run(args, capsys)
    trials = [line for line in lines if line.startswith("trial ")]
    assert len(trials) == 3 and all(" stored " in t for t in trials), lines
    assert _record(tmp_path / "s")[1] == raw and store_digest(tmp_path / "s") == digest


def test_a_choice_asked_twice_is_one_set_up_computed_once(tmp_path, capsys):
    lines = _run(_args("search.confirm=0", "search.sampler=random", "+search.space.omega='choice(0.01, 0.05)'",
                       f"results_dir={tmp_path}/s"), capsys)
    trials = [line for line in lines if line.startswith("trial ")]
    record, _ = _record(tmp_path / "s")
    keys = [t["key"] for t in record["trials"]]
    assert len(set(keys)) <= 2 < len(keys)
    assert sum(" computed " in t for t in trials) == len(set(keys))  # the repeats are served stored
    assert len([d for d in (tmp_path / "s").iterdir() if d.name.startswith("pctql")]) == len(set(keys))


def test_two_objectives_give_the_pareto_front_of_the_trials_and_the_report_shows_it(tmp_path, capsys):
    """With forward Euler the paper's tutor swings the pendulum up alone, so the greedy policies' goal shares differ
    from trial to trial (at these sizes from 0.15 to 0.75): a front that leaves trials out, not every trial tied."""
    from ctrl_exp.report import build

    _run(_args("search.trials=5", "search.confirm=2", "search.objectives=[E_t,goal_share]", "env.integrator=euler",
               "episodes=100", "steps=200", "metrics.n_minus=150", "+search.space.omega='interval(0.05, 0.95)'",
               f"results_dir={tmp_path}/s"), capsys)
    record, _ = _record(tmp_path / "s")
    points = {t["key"]: (t["values"]["E_t"], -t["values"]["goal_share"]) for t in record["trials"]}

    def dominated(p):
        return any(q[0] <= p[0] and q[1] <= p[1] and q != p for q in points.values())

    front = sorted(k for k, p in points.items() if not dominated(p))
    assert 0 < len(front) < len(points) and not record.get("tied"), points  # the test is not a degenerate front
    assert sorted(record["best"]) == front
    assert set(record["confirmed"]) == set(record["best"])
    page = build(tmp_path / "s", tmp_path / "r").read_text()
    assert "Searches (search.trials)" in page and "on the Pareto front" in page
    assert page.count("goal_share on fresh sessions [95% CI]") == 1 and "All 5 trials" in page
    others = len({t["key"] for t in record["trials"]} - set(record["best"]))
    # the other figures draw the search's best set-ups and the baseline, not every trial
    left_out = f"The tables and figures leave out the {others} trials of the searches that are not their best"
    assert (left_out in page) == (others > 0)
    import pandas as pd

    summary = pd.read_csv(tmp_path / "r" / "s" / "summary.csv")  # every set-up, the trials too
    assert {t["key"] for t in record["trials"]} <= set(summary.key)
    tables = page.split('id="tables"')[1].split('id="figures"')[0]
    setups = page.split('id="setups"')[1].split('id="tables"')[0]
    for t in record["trials"]:
        label = f"ω={t['params']['omega']:g}"
        assert (label in tables) == (label in setups) == (t["key"] in record["best"]), t


@pytest.mark.parametrize("args, needle", [
    (["+search.space.omega='interval(0.5, 1.2)'"],
     "search.space.omega=interval(0.5, 1.2) is not allowed: omega=1.2 is inside it, and there omega=1.2 is not "
     "allowed"),
    (["+search.space.omega='tag(log, interval(0, 0.1))'"], "expected a log interval of numbers > 0"),
    (["+search.space.omega='interval(0.1, 0.01)'"], "expected an interval(a, b) of finite numbers with a < b"),
    (["+search.space.omega=0.1"], "expected interval(a, b), tag(log, interval(a, b))"),
    (["+search.space.gain='interval(1, 2)'"], "expected a key of the set-up's config (gain is not one"),
    (["+search.space.tutor.k='interval(1, 2)'"], "expected a key with one value (tutor.k is a list: search one of"),
    (["+search.space.sessions='range(2, 5)'"], "expected a setting of the set-up's learner, tutor, reward or plant"),
    (["+search.space.seed='range(0, 5)'"], "expected a setting of the set-up's learner, tutor, reward or plant"),
    (["+search.space.episodes='range(100, 300)'"], "(seeds, sizes, the robustness design and run flags are not"),
    (["agent=ctql"], "search.space.omega='tag(log, interval(0.001, 0.2))' is not allowed: expected a key this set-up "
                     "reads (it needs agent=pctql"),
    (["+search.sampler_options.bogus=1"], "search.sampler_options={\"bogus\": 1} is not allowed: Optuna's TPESampler "
                                          "refuses it"),
    (["search.sampler=cmaes"], "search.sampler=cmaes is not allowed: expected one of ['tpe', 'random', 'nsga2']"),
    (["search.objectives=[E_t,goal_share]", "robustness.setups=0"], "expected E_t alone with robustness.setups=0"),
    (["search.objectives=[J_avg]"], "expected a list of one or two of ['E_t', 'goal_share']"),
    (["+search.space.omega=interval(0.001, 0.1)"], "+search.space.omega=interval(0.001, 0.1) is not allowed: Hydra "
     "reads an unquoted range as a sweep; a search's range is a string, quoted inside the shell's quotes: "
     "\"+search.space.omega='interval(0.001, 0.1)'\""),
    (["search.trials=-1"], "search.trials=-1 is not allowed: expected an integer in [0, 10000]"),
    (["search.trials=10001"], "search.trials=10001 is not allowed: expected an integer in [0, 10000]"),
    (["search.confirm=1"], "search.confirm=1 is not allowed: expected 0 (no re-measurement) or an integer in [2"),
    (["sessions=auto"], "sessions=auto is not allowed: expected an integer with search.trials > 0"),
])
def test_a_bad_search_setting_is_one_line_before_anything_runs(tmp_path, capsys, args, needle):
    from ctrl_exp.preflight import preflight

    base = [a for a in SMALL if not (a.startswith("+search.space") and any(g.startswith("+search.space")
                                                                           for g in args))]
    given = {a.split("=")[0] for a in args}
    base = [a for a in base if a.split("=")[0] not in given]
    with pytest.raises(SystemExit) as exc:
        preflight([*base, *args, f"results_dir={tmp_path}/s"], "config")
    err = capsys.readouterr().err
    assert exc.value.code == 2 and needle in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "s").exists()


def test_a_search_of_a_grid_is_one_line_naming_search_trials(tmp_path, capsys):
    from ctrl_exp.preflight import preflight

    base = [a for a in SMALL if not a.startswith("agent=")]
    with pytest.raises(SystemExit) as exc:  # its first set-up (QL) does not read omega: not what is wrong
        preflight([*base, "experiment=smoke", f"results_dir={tmp_path}/s"], "config")
    err = capsys.readouterr().err
    assert exc.value.code == 2 and len(err.strip().splitlines()) == 1, err
    assert "search.trials=4 is not allowed: expected 0 in a job of several set-ups (a grid)" in err


def test_the_omega_search_preset_runs_four_searches_through_the_cores_launcher(tmp_path):
    from .helpers import cli

    res = cli(["-m", "experiment=omega_search", "sessions=2", "episodes=60", "steps=50", "metrics.n_minus=10",
               "robustness.setups=4", "search.trials=2", "search.confirm=2", "progress=false",
               f"results_dir={tmp_path}/s", f"hydra.sweep.dir={tmp_path}/m"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    records = [json.loads(p.read_text()) for p in sorted((tmp_path / "s" / ".search").iterdir())]
    assert len(records) == 4 and all(len(r["trials"]) == 2 for r in records)
    assert {(r["label"], json.loads(json.dumps(r["settings"]["space"]))["omega"]) for r in records} == {
        ("pCTQL", "tag(log, interval(0.001, 0.2))")}
    integrators = {(tmp_path / "s" / r["trials"][0]["key"] / "meta.json").read_text().count('"euler"') > 0
                   for r in records}
    assert integrators == {True, False}


def test_a_tutors_gain_is_searched_by_its_items_index_and_each_trial_holds_that_gain(tmp_path, capsys):
    args = [a for a in _args("agent=ctql", "search.trials=2", "search.confirm=0", f"results_dir={tmp_path}/s")
            if not a.startswith("+search.space")]
    _run([*args, "+search.space.tutor.k.0='interval(4, 8)'"], capsys)
    record, _ = _record(tmp_path / "s")
    for t in record["trials"]:
        meta = json.loads((tmp_path / "s" / t["key"] / "meta.json").read_text())
        assert meta["tutor_k"] == [t["params"]["tutor.k.0"], 1.83]  # the first gain searched, the second as given


def test_hydra_sweeper_optuna_is_the_same_search_spelled_as_a_hydra_sweeper(tmp_path, capsys):
    from .helpers import cli, store_digest

    base = [a for a in SMALL if not a.startswith(("search.", "+search."))]
    res = cli(["-m", "hydra/sweeper=optuna", "omega=tag(log, interval(0.001, 0.2))", "hydra.sweeper.n_trials=3",
               "hydra.sweeper.confirm=2", *base, f"results_dir={tmp_path}/hydra", f"hydra.sweep.dir={tmp_path}/m"],
              cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    assert sum(line.startswith("trial ") for line in res.stdout.splitlines()) == 3
    _run([*base, "search.trials=3", "search.confirm=2", "+search.space.omega='tag(log, interval(0.001, 0.2))'",
          f"results_dir={tmp_path}/section"], capsys)
    assert _record(tmp_path / "hydra")[1] == _record(tmp_path / "section")[1]
    assert store_digest(tmp_path / "hydra") == store_digest(tmp_path / "section")


def test_the_sweepers_translation_makes_each_swept_key_a_range_and_keeps_the_rest():
    from ctrl_exp.search import sweeper_job

    job = sweeper_job(["agent=ctql", "tutor.k.0=interval(2, 8)", "agent.state_threshold=-1,0", "seed=range(0, 3)"],
                      {"n_trials": 5, "objectives": ["E_t", "goal_share"], "sampler": None, "seed": 7,
                       "confirm": None, "params": {"tutor.k.1": "interval(1, 3)", "seed": "ignored: swept"}})
    assert job == ["agent=ctql", "search.trials=5", "search.objectives=[E_t,goal_share]", "search.seed=7",
                   "++search.space.tutor.k.0='interval(2, 8)'", "++search.space.agent.state_threshold='choice(-1,0)'",
                   "++search.space.seed='range(0, 3)'", "++search.space.tutor.k.1='interval(1, 3)'"]


@pytest.mark.parametrize("args, needle", [
    (["omega=interval(0.5, 1.2)"], "search.space.omega=interval(0.5, 1.2) is not allowed: omega=1.2 is inside it"),
    (["hydra.sweeper.params.omega=interval(0.01, 0.1)"], "hydra.sweeper.params.omega=interval(0.01, 0.1) is not "
     "allowed: with hydra/sweeper=optuna a range goes on the key itself (omega=interval(0.01, 0.1))"),
    (["omega=tag(log, interval(0.001, 0.2))"], "search.trials=0 is not allowed: expected an integer >= 1 with "
     "search.space set"),
])
def test_hydra_sweeper_optuna_refuses_in_one_line_before_anything_runs(tmp_path, capsys, args, needle):
    from ctrl_exp.preflight import preflight

    base = [a for a in SMALL if not a.startswith(("search.", "+search."))]
    trials = [] if "search.trials=0" in needle else ["hydra.sweeper.n_trials=2"]
    with pytest.raises(SystemExit) as exc:
        preflight(["-m", "hydra/sweeper=optuna", *base, *trials, *args, f"results_dir={tmp_path}/s",
                   f"hydra.sweep.dir={tmp_path}/m"], "config")
    err = capsys.readouterr().err
    assert exc.value.code == 2 and needle in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "s").exists()


def test_hydra_sweeper_params_quoted_on_the_command_line_are_the_search_space_checked_and_run(tmp_path):
    from .helpers import cli

    base = [a for a in SMALL if not a.startswith(("search.", "+search."))]
    bad = cli(["-m", "hydra/sweeper=optuna", "+hydra.sweeper.params.omega='interval(0.5, 1.2)'",
               "hydra.sweeper.n_trials=2", *base, f"results_dir={tmp_path}/bad", f"hydra.sweep.dir={tmp_path}/m"],
              cwd=tmp_path)
    assert bad.returncode == 2 and "omega=1.2 is inside it" in bad.stderr, bad.stderr[-2000:]
    assert not (tmp_path / "bad").exists()
    plus = cli(["-m", "hydra/sweeper=optuna", "hydra.sweeper.params.omega='interval(0.01, 0.1)'",
                "hydra.sweeper.n_trials=2", *base, f"results_dir={tmp_path}/p", f"hydra.sweep.dir={tmp_path}/m1"],
               cwd=tmp_path)
    assert plus.returncode == 2 and len(plus.stderr.strip().splitlines()) == 1, plus.stderr[-2000:]
    assert "add it with a plus: +hydra.sweeper.params.omega=" in plus.stderr
    res = cli(["-m", "hydra/sweeper=optuna", "+hydra.sweeper.params.omega='interval(0.01, 0.1)'",
               "hydra.sweeper.n_trials=2", "hydra.sweeper.confirm=0", *base, f"results_dir={tmp_path}/s",
               f"hydra.sweep.dir={tmp_path}/m2"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    record, _ = _record(tmp_path / "s")
    assert record["settings"]["space"] == {"omega": "interval(0.01, 0.1)"} and len(record["trials"]) == 2


def test_a_search_whose_trials_all_tie_names_no_best(tmp_path, capsys):
    """At sizes where every session is censored each trial's E_t is E + 1: Optuna's best is then its first trial.
    The line, the record and the page say that every trial tied and name no best; the fresh sessions' E_t says
    how many were censored (counted E + 1), not a bare mean with an interval."""
    from ctrl_exp import report

    store = tmp_path / "s"
    lines = _run(_args("episodes=30", "steps=50", "metrics.n_minus=10", "robustness.setups=2", "search.trials=3",
                       "search.confirm=2", "sessions=2", f"results_dir={store}"), capsys)
    (last,) = [line for line in lines if not line.startswith(("trial ", "computed "))]
    assert last.startswith("every trial tied (E_t 31): no best; the first, omega=") and \
        "(2/2 censored, counted 31) on fresh sessions 2-3" in last, last
    record, _ = _record(store)
    assert record["tied"] is True
    page = report.build(store, tmp_path / "r", name="s", figures=[]).read_text()
    assert "Every trial scored the same (E_t): no trial is best" in page and "first of the tied trials" in page
    assert " *</td>" not in page  # no trial starred as the best
