"""The paper's claims (ctrl_exp.claims): each verdict on synthetic per-session metrics built to make the claim
hold, to make it fail, and with its set-up missing (n/a).

The synthetic frame: every set-up of the paper's grid, 10 sessions, each metric = centre + spread * z with z
the same symmetric values in a set-up-specific order. Two set-ups with the same centre therefore have the
same mean and variance (Welch p = 1); a centre moved by several spreads is significant (p << 0.05)."""

import math
import re

import numpy as np
import pandas as pd
import pytest

from ctrl_exp import claims, stats
from ctrl_exp.claims import FAILS, HOLDS, NA, ClaimInputs, check_all
from ctrl_exp.plants.pendulum import Pendulum

S = 10
OMEGAS = (0.001, 0.005, 0.01, 0.05, 0.1)
QL_D, CTQL_D, QL_G = ("ql", "distance", None), ("ctql", "distance", None), ("ql", "gym", None)


def P(reward, omega):
    return ("pctql", reward, omega)


PAPER = [QL_D, CTQL_D] + [P("distance", o) for o in OMEGAS] + [QL_G] + [P("gym", o) for o in OMEGAS]
CENTRE = {"E_t": (1000.0, 100.0), "J_avg": (1000.0, 20.0), "J_avg_t": (1100.0, 20.0), "k_g": (100.0, 10.0),
          "e_g": (0.004, 0.0005), "rob_goal": (0.95, 0.01), "rob_k_g": (110.0, 10.0)}


def key_of(setup):
    agent, reward, omega = setup
    return f"{agent}-{reward}" + (f"-w{omega:g}" if omega is not None else "") + "-0123456789ab"


def frame(centres=None, rob_shift=None, drop=(), sessions=S, setups=PAPER, censor=None):
    """centres: {(agent, reward, omega, column): centre}; rob_shift: {setup: mean of rob_e_g - e_g}
    (default 0, spread 1e-4 around it); censor: {setup: number of sessions with E_t = NaN}."""
    centres, rob_shift, censor = centres or {}, rob_shift or {}, censor or {}
    z = np.linspace(-1.5, 1.5, sessions)
    rows = []
    for i, setup in enumerate(setups):
        if setup in drop:
            continue
        agent, reward, omega = setup
        order = np.random.default_rng(i).permutation(sessions)
        vals = {col: centres.get((*setup, col), c) + sd * z[order] for col, (c, sd) in CENTRE.items()}
        vals["rob_e_g"] = vals["e_g"] + rob_shift.get(setup, 0.0) + 1e-4 * z[np.random.default_rng(99 + i)
                                                                             .permutation(sessions)]
        censored = np.zeros(sessions, bool)
        censored[:censor.get(setup, 0)] = True
        vals["E_t"] = np.where(censored, np.nan, vals["E_t"])
        vals["J_avg_t"] = np.where(censored, np.nan, vals["J_avg_t"])
        for s in range(sessions):
            rows.append({"key": key_of(setup), "label": agent, "agent": agent, "reward": reward,
                         "omega": omega if omega is not None else math.nan, "session": s,
                         "censored": bool(censored[s]), **{c: float(v[s]) for c, v in vals.items()}})
    return pd.DataFrame(rows)


def verdict(claim_id, inputs):
    (c,) = [c for c in claims.CLAIMS if c.id == claim_id]
    return c.check(inputs)


def inputs(**kw):
    return ClaimInputs(frame(**kw))


# (claim, what makes it hold, what makes it fail, a set-up whose absence makes it n/a);
# each of "hold" / "fail" is a dict of frame() arguments
WELCH_CASES = [
    ("distance.E_t.ctql", dict(centres={(*CTQL_D, "E_t"): 500}), dict(), CTQL_D),
    ("distance.E_t.ctql", dict(centres={(*CTQL_D, "E_t"): 500}), dict(centres={(*CTQL_D, "E_t"): 1500}), QL_D),
    ("distance.E_t.pctql_0.05", dict(centres={(*P("distance", 0.05), "E_t"): 500}), dict(), P("distance", 0.05)),
    ("distance.E_t.pctql_other", dict(), dict(centres={(*P("distance", 0.1), "E_t"): 2000}), P("distance", 0.001)),
    ("distance.E_t.pctql_other", dict(), dict(centres={(*P("distance", 0.005), "E_t"): 600}), QL_D),
    ("distance.J_avg.ctql", dict(centres={(*CTQL_D, "J_avg"): 1100}), dict(centres={(*CTQL_D, "J_avg"): 900}),
     CTQL_D),
    ("distance.J_avg.pctql", dict(centres={(*P("distance", o), "J_avg"): 1100 for o in OMEGAS}),
     dict(centres={(*P("distance", o), "J_avg"): 1100 for o in OMEGAS[1:]}), P("distance", 0.1)),
    ("gym.E_t.pctql_0.01", dict(), dict(centres={(*P("gym", 0.01), "E_t"): 1500}), QL_G),
    ("gym.J_avg.pctql_0.01", dict(centres={(*P("gym", 0.01), "J_avg"): 1100}), dict(), P("gym", 0.01)),
    ("gym.J_avg_t.pctql_0.01", dict(centres={(*P("gym", 0.01), "J_avg_t"): 1200}),
     dict(centres={(*P("gym", 0.01), "J_avg_t"): 1000}), QL_G),
    ("distance.k_g.nominal", dict(), dict(centres={(*CTQL_D, "k_g"): 150}), CTQL_D),
    ("distance.k_g.nominal", dict(), dict(centres={(*P("distance", 0.1), "k_g"): 50}), P("distance", 0.05)),
    ("gym.k_g.nominal", dict(), dict(centres={(*P("gym", 0.05), "k_g"): 150}), P("gym", 0.05)),
    ("distance.rob_k_g", dict(), dict(centres={(*P("distance", 0.1), "rob_k_g"): 200}), CTQL_D),
    ("gym.rob_k_g", dict(), dict(centres={(*P("gym", 0.01), "rob_k_g"): 200}), QL_G),
    ("distance.e_g.lowest", dict(centres={(*CTQL_D, "e_g"): 0.003}),
     dict(centres={(*CTQL_D, "e_g"): 0.003, (*P("distance", 0.001), "e_g"): 0.0025}), CTQL_D),
    ("gym.e_g.lowest", dict(centres={(*P("gym", 0.01), "e_g"): 0.003}), dict(centres={(*QL_G, "e_g"): 0.003}),
     P("gym", 0.01)),
    ("distance.best_omega",
     dict(centres={(*P("distance", 0.01), "E_t"): 800, (*P("distance", 0.01), "J_avg"): 1050}),
     dict(centres={(*P("distance", 0.005), "E_t"): 800, (*P("distance", 0.005), "J_avg"): 1050}),
     P("distance", 0.05)),
    ("distance.rob_e_g.centred", dict(), dict(rob_shift={QL_D: 0.001}), P("distance", 0.01)),
    ("distance.rob_e_g.centred", dict(), dict(rob_shift={P("distance", 0.05): -0.001}), QL_D),
    ("gym.rob_e_g.pctql_larger", dict(rob_shift={P("gym", o): 0.001 for o in OMEGAS}), dict(), QL_G),
    ("gym.rob_e_g.pctql_larger", dict(rob_shift={P("gym", o): 0.001 for o in OMEGAS}),
     dict(rob_shift={QL_G: 0.001, **{P("gym", o): 0.001 for o in OMEGAS}}), P("gym", 0.005)),
    ("gym.rob_e_g.pctql_larger", dict(rob_shift={P("gym", o): 0.001 for o in OMEGAS}),
     dict(rob_shift={P("gym", o): 0.001 for o in OMEGAS[1:]} | {P("gym", 0.001): -0.001}), P("gym", 0.1)),
]


@pytest.mark.parametrize("claim_id, hold, fail, needed", WELCH_CASES,
                         ids=[f"{c[0]}-{i}" for i, c in enumerate(WELCH_CASES)])
def test_claim_holds_fails_and_is_na(claim_id, hold, fail, needed):
    held = verdict(claim_id, inputs(**hold))
    assert held.verdict == HOLDS, held
    failed = verdict(claim_id, inputs(**fail))
    assert failed.verdict == FAILS, failed
    missing = verdict(claim_id, inputs(**hold, drop=(needed,)))
    assert missing.verdict == NA
    agent, reward, omega = needed
    who = f"pCTQL ω={omega:g}" if agent == "pctql" else {"ql": "QL", "ctql": "CTQL"}[agent]
    assert missing.note.startswith("needs ") and f"{who} ({reward})" in missing.note
    assert missing.missing == claims.ABSENT and held.missing == failed.missing == ""


def test_every_claim_has_cases():
    """No claim of the registry goes untested here."""
    tested = {c[0] for c in WELCH_CASES} | {"distance.tutor_share.ctql", "tutor.no_swing_up"}
    assert {c.id for c in claims.CLAIMS} == tested


def test_welch_claims_report_the_decisive_p_and_the_numbers():
    import scipy.stats

    f = frame(centres={(*CTQL_D, "E_t"): 500})
    v = verdict("distance.E_t.ctql", ClaimInputs(f))
    x, y = f[f.agent.eq("ctql")].E_t, f[(f.agent == "ql") & (f.reward == "distance")].E_t
    assert v.p == pytest.approx(scipy.stats.ttest_ind(x, y, equal_var=False).pvalue)
    assert v.n == S and "CTQL 500" in v.statistic and "QL 1000" in v.statistic
    # the on-par claim's p is its smallest; the power of what is not significant is in the note
    centres = {(*P("distance", 0.001), "E_t"): 1010, (*P("distance", 0.005), "E_t"): 1050}
    f = frame(centres=centres)
    v = verdict("distance.E_t.pctql_other", ClaimInputs(f))
    ql = f[(f.agent == "ql") & (f.reward == "distance")].E_t
    p005 = scipy.stats.ttest_ind(f[f.key == key_of(P("distance", 0.005))].E_t, ql, equal_var=False).pvalue
    assert v.verdict == HOLDS and 0.05 < p005 < 0.9 and v.p == pytest.approx(p005)
    assert v.p_of == "pCTQL ω=0.005"  # the row says whose p it shows
    assert "80% power" in v.note and "pCTQL ω=0.005" in v.note
    # a claim of one comparison names none; a claim that fails shows the failing comparison's p and names it
    assert verdict("distance.E_t.ctql", ClaimInputs(f)).p_of == ""


def test_significant_the_wrong_way_is_said():
    v = verdict("distance.J_avg.ctql", inputs(centres={(*CTQL_D, "J_avg"): 900}))
    assert v.verdict == FAILS and "other direction" in v.note and v.p < 0.05


def test_censored_sessions_are_counted_and_left_out():
    # QL has the more censored sessions: leaving them out makes QL look faster, CTQL is lower all the same
    f = frame(centres={(*CTQL_D, "E_t"): 500}, censor={QL_D: 3, CTQL_D: 1})
    v = verdict("distance.E_t.ctql", ClaimInputs(f))
    assert v.verdict == HOLDS and "QL: 3/10 sessions censored" in v.note and v.n == 7
    # CTQL has them: its uncensored sessions alone could be what makes it look faster
    f = frame(centres={(*CTQL_D, "E_t"): 500}, censor={CTQL_D: 3})
    v = verdict("distance.E_t.ctql", ClaimInputs(f))
    assert v.verdict == NA and "3 censored sessions vs 0 for QL" in v.note and "favours CTQL" in v.note
    # not faster even though favoured: does not hold
    f = frame(censor={CTQL_D: 3})
    assert verdict("distance.E_t.ctql", ClaimInputs(f)).verdict == FAILS
    # on par, but with different censoring: cannot tell
    f = frame(censor={P("distance", 0.1): 2})
    v = verdict("distance.E_t.pctql_other", ClaimInputs(f))
    assert v.verdict == NA and "favours pCTQL ω=0.1" in v.note
    # significantly slower although favoured: a robust failure
    f = frame(centres={(*P("distance", 0.1), "E_t"): 2000}, censor={P("distance", 0.1): 2})
    assert verdict("distance.E_t.pctql_other", ClaimInputs(f)).verdict == FAILS
    # every session censored: no test, n/a
    v = verdict("distance.E_t.ctql", ClaimInputs(frame(censor={CTQL_D: S})))
    assert v.verdict == NA and "fewer than 2 sessions" in v.note


def test_a_failure_decides_over_an_na():
    """One omega cannot be compared (all censored), another is significantly different: does not hold."""
    f = frame(centres={(*P("distance", 0.1), "E_t"): 2000}, censor={P("distance", 0.001): S})
    assert verdict("distance.E_t.pctql_other", ClaimInputs(f)).verdict == FAILS
    f = frame(censor={P("distance", 0.001): S})
    assert verdict("distance.E_t.pctql_other", ClaimInputs(f)).verdict == NA


def test_several_baselines_are_refused():
    f = frame()
    other = f[f.key == key_of(QL_D)].assign(key="ql-distance-other")
    v = verdict("distance.E_t.ctql", ClaimInputs(pd.concat([f, other])))
    assert v.verdict == NA and "several set-ups of QL (distance)" in v.note and "one comparable group" in v.note
    assert v.missing == claims.SEVERAL


def test_robustness_claims_need_the_robustness_evaluation():
    f = frame()
    f.loc[f.key == key_of(CTQL_D), ["rob_goal", "rob_k_g", "rob_e_g"]] = math.nan
    for cid in ("distance.rob_k_g", "distance.rob_e_g.centred"):
        v = verdict(cid, ClaimInputs(f))
        assert v.verdict == NA and "needs the robustness evaluation" in v.note and "CTQL" in v.note, cid
        assert v.missing == claims.ABSENT
    assert verdict("gym.rob_k_g", ClaimInputs(f)).verdict == HOLDS


def test_rob_e_g_paired_test_is_scipys_ttest_rel():
    import scipy.stats

    f = frame(rob_shift={P("gym", o): 0.001 for o in OMEGAS} | {P("gym", 0.01): 0.00005})
    v = verdict("gym.rob_e_g.pctql_larger", ClaimInputs(f))
    rows = f[f.key == key_of(P("gym", 0.01))]
    p = scipy.stats.ttest_rel(rows.rob_e_g, rows.e_g).pvalue
    assert p > 0.05 and v.verdict == FAILS and v.p == pytest.approx(p) and v.p_of == "pCTQL ω=0.01"


def test_best_omega_ties_hold_and_ranks_are_reported():
    v = verdict("distance.best_omega", inputs())  # every omega the same: all tied first
    assert v.verdict == HOLDS and "tied with" in v.note
    v = verdict("distance.best_omega", inputs(centres={(*P("distance", 0.01), "J_avg"): 1050,
                                                        (*P("distance", 0.005), "E_t"): 800,
                                                        (*P("distance", 0.005), "J_avg_t"): 1150}))
    # ranks: omega=0.005 is first in E_t and J_avg_t, second in J_avg; omega=0.01 first in J_avg only
    assert v.verdict == FAILS and "ω=0.005 1.33" in v.statistic and "ω=0.01 is first in J_avg" in v.note
    # every session censored (no E_t, no J_avg_t anywhere): every ω would tie first there and J_avg alone decide,
    # which is not the claim's ranking: n/a, saying why
    f = frame(centres={(*P("distance", 0.01), "J_avg"): 1050})
    f.loc[f.agent == "pctql", ["E_t", "J_avg_t"]] = math.nan
    f.loc[f.agent == "pctql", "censored"] = True
    v = verdict("distance.best_omega", ClaimInputs(f))
    assert v.verdict == NA and v.note.startswith("E_t, J_avg_t: no value in any session of any ω"), v


# ---- the tutor share trend --------------------------------------------------------------------------
def _episodes(shares, episodes=100):
    """shares: per session, a function of the episode index in [0, 1) -> tutor share."""
    rows = []
    for s, f in enumerate(shares):
        for e in range(episodes):
            rows.append({"session": s, "episode": e + 1, "J": 0.0, "tutor_fraction": f(e / episodes), "goal": False})
    return pd.DataFrame(rows)


def _with_episodes(ep, sessions=S):
    return ClaimInputs(frame(sessions=sessions), episodes={key_of(CTQL_D): ep})


def test_tutor_share_falls():
    import scipy.stats

    falling = [lambda t, s=s: 0.8 - (0.3 + 0.02 * s) * t for s in range(S)]
    v = verdict("distance.tutor_share.ctql", _with_episodes(_episodes(falling)))
    # every session falls: the exact signed-rank p of 10 positive differences is 2 / 2^10
    assert v.verdict == HOLDS and v.p == pytest.approx(2 / 2**10) and v.n == S
    rising = [lambda t, s=s: 0.2 + (0.3 + 0.02 * s) * t for s in range(S)]
    v = verdict("distance.tutor_share.ctql", _with_episodes(_episodes(rising)))
    assert v.verdict == FAILS and "rises" in v.note
    flat = [lambda t: 0.3] * S
    v = verdict("distance.tutor_share.ctql", _with_episodes(_episodes(flat)))
    assert v.verdict == FAILS and v.note == "the share is the same at the start and at the end of every session"
    # a tutor that never acted (max Q > 0 everywhere: learning.q_init=1.0) says so: CTQL is QL there
    never = verdict("distance.tutor_share.ctql", _with_episodes(_episodes([lambda t: 0.0] * S)))
    assert never.verdict == FAILS and never.note == ("the tutor never acted in any episode: CTQL's rule chose the RL "
                                                     "policy at every step, so CTQL learned as QL")
    # mixed: first-minus-last differences of both signs; the p is scipy's signed-rank p of them
    mixed = [lambda t, s=s: 0.5 + (0.1 * s - 0.45) * (t - 0.5) for s in range(S)]
    v = verdict("distance.tutor_share.ctql", _with_episodes(_episodes(mixed)))
    first = np.array([np.mean([mixed[s](e / 100) for e in range(10)]) for s in range(S)])
    last = np.array([np.mean([mixed[s](e / 100) for e in range(90, 100)]) for s in range(S)])
    assert v.verdict == FAILS and v.p == pytest.approx(scipy.stats.wilcoxon(first - last).pvalue)
    # five sessions can never reach p < 0.05 with this test (2 / 2^5 at best): n/a, said so
    v = verdict("distance.tutor_share.ctql", _with_episodes(_episodes(falling[:5]), sessions=5))
    assert v.verdict == NA and "cannot reach p < 0.05" in v.note and v.p == pytest.approx(2 / 2**5)
    assert v.missing == ""  # n/a for the test's power: the set-ups are there
    v = verdict("distance.tutor_share.ctql", ClaimInputs(frame()))
    assert v.verdict == NA and "needs the episodes table of CTQL (distance)" in v.note and v.missing == claims.ABSENT
    v = verdict("distance.tutor_share.ctql", ClaimInputs(frame(drop=(CTQL_D,))))
    assert v.verdict == NA and v.note == "needs CTQL (distance)"


# ---- the tutor alone ----------------------------------------------------------------------------------
def test_tutor_alone_cannot_swing_up_with_gyms_integrator():
    k = (5.83, 1.83)
    v = verdict("tutor.no_swing_up", ClaimInputs(frame(), plant=Pendulum(), tutor_k=k))
    assert v.verdict == HOLDS and "goal not reached" in v.statistic
    # forward Euler adds energy every step: there the same tutor swings up
    v = verdict("tutor.no_swing_up", ClaimInputs(frame(), plant=Pendulum(integrator="euler"), tutor_k=k))
    assert v.verdict == FAILS and "settles at k_g" in v.statistic
    v = verdict("tutor.no_swing_up", ClaimInputs(frame()))
    assert v.verdict == NA and "plant" in v.note


def test_tutor_rollout_follows_the_plant_by_hand():
    """Step 0 from [pi, 0]: v = -5.83 * (-pi) = 18.3, the nearest torque is 2; then Gym's step by hand."""
    r = claims.tutor_rollout(Pendulum(), (5.83, 1.83), steps=3, n_minus=2)
    assert r.torques[0] == 2.0 and len(r.norms) == 4 and r.norms[0] == pytest.approx(math.pi)
    dt, g, l, m = 0.05, 10.0, 1.0, 1.0
    theta_dot = 0.0 + (3 * g / (2 * l) * math.sin(math.pi) + 3 / (m * l**2) * 2.0) * dt
    theta = math.pi + theta_dot * dt
    wrapped = theta - 2 * math.pi
    assert r.norms[1] == pytest.approx(math.hypot(wrapped, theta_dot))
    # near the top the tutor holds the pendulum: the goal is reached, k_g as metrics.settling_step says
    near = claims.tutor_rollout(Pendulum(), (5.83, 1.83), x0=(0.3, -1.0))
    assert near.goal and near.k_g > 0 and near.norms[near.k_g:].max() <= near.eta < near.norms[near.k_g - 1]
    assert near.eta == pytest.approx(0.05 * math.hypot(math.pi, 8))


# ---- the table ------------------------------------------------------------------------------------------
def test_check_all_one_row_per_claim():
    t = check_all(ClaimInputs(frame(), plant=Pendulum(), tutor_k=(5.83, 1.83)))
    assert list(t.columns) == ["id", "where", "claim", "verdict", "statistic", "p", "p_of", "n", "test", "test_kind",
                               "rule", "note", "missing", "setups"]
    # each claim names the set-ups it read, its own only (the inputs' record is each claim's)
    by = t.set_index("id").setups
    assert by["distance.E_t.ctql"] == ",".join(sorted([key_of(CTQL_D), key_of(QL_D)]))
    assert by["gym.E_t.pctql_0.01"] == ",".join(sorted([key_of(P("gym", 0.01)), key_of(QL_G)]))
    assert by["tutor.no_swing_up"] == ""  # no tutored set-up given: the rollout of the gain alone
    rolled = check_all(ClaimInputs(frame(), plant=Pendulum(), tutor_k=(5.83, 1.83), tutored=("a", "b")))
    assert rolled.set_index("id").setups["tutor.no_swing_up"] == "a,b"
    # a claim checked (held, failed, or n/a for its statistics) is missing nothing
    assert set(t.missing) <= {"", claims.ABSENT} and (t.missing[t.verdict != NA] == "").all()
    # each row's test is its kind's description (said once, in the report's glossary) and the claim's rule
    for c in claims.CLAIMS:
        assert c.kind in claims.TESTS and c.test == f"{claims.TESTS[c.kind].text}; {c.rule}" and c.rule
    assert set(t.test_kind) == set(claims.TESTS)  # every kind of test is used by a claim
    assert list(t.id) == [c.id for c in claims.CLAIMS] and t.id.is_unique
    assert set(t.verdict) <= {HOLDS, FAILS, NA} and t["where"].str.match(r"Sec\. \d").all()
    assert t.p.dtype == float and str(t.n.dtype) == "Int64"
    # what users read names no document outside the repository (split: the repository is searched for it)
    text = " ".join(t[["where", "claim", "statistic", "test", "note"]].astype(str).to_numpy().ravel())
    assert "SP" + "EC" not in text and ".tex" not in text and "shared" not in text
    # an empty store: everything n/a, nothing raises
    empty = check_all(ClaimInputs(frame().iloc[:0]))
    assert (empty.verdict == NA).all()


def test_from_a_synthetic_store(tmp_path):
    """ClaimInputs.from_setups and comparable_groups on set-ups read back from a store."""
    from ctrl_exp import report
    from tests.helpers import synthetic_store

    rng = np.random.default_rng(0)
    specs = []
    for agent, omega, shift in (("ql", 0.01, 0), ("ctql", 0.01, 0), ("pctql", 0.01, 5)):
        j = rng.normal(100 + shift, 1.0, (3, 40))
        specs.append((agent, "distance", omega, j, np.ones((3, 40), bool)))
    synthetic_store(tmp_path / "store", specs)
    setups = report.load(tmp_path / "store")
    setups = setups[0] if isinstance(setups, tuple) else setups  # (set-ups, skipped entries) since the split
    per_session = pd.concat([report.session_metrics(sd) for sd in setups], ignore_index=True)
    (group,) = claims.comparable_groups(setups)
    inp = ClaimInputs.from_setups(group, per_session)
    assert inp.plant == Pendulum() and inp.tutor_k == (5.83, 1.83) and len(inp.episodes) == 3
    t = check_all(inp).set_index("id")
    assert t.loc["tutor.no_swing_up", "verdict"] == HOLDS
    assert t.loc["distance.J_avg.ctql", "verdict"] == FAILS  # same J distribution as QL
    assert t.loc["distance.J_avg.pctql", "note"].startswith("needs pCTQL ω=0.001 (distance)")
    assert t.loc["gym.J_avg.pctql_0.01", "note"] == "needs QL (gym), pCTQL ω=0.01 (gym)"


def test_robustness_pairs_by_design_row_and_by_session():
    def control(values):
        """values[s][i]: k_g of session s at design row i (None: goal not reached); a nominal row first."""
        rows = []
        for s, per_row in enumerate(values):
            rows.append({"session": s, "setup": "nominal", "k_g": 1.0, "e_g_over_xmax": 0.1, "goal": True})
            for i, k in enumerate(per_row):
                rows.append({"session": s, "setup": str(i), "k_g": math.nan if k is None else float(k),
                             "e_g_over_xmax": 0.01 * i, "goal": k is not None})
        return pd.DataFrame(rows)

    a = control([[10, 20, None], [30, 40, 50]])
    b = control([[11, None, None], [31, 44, None]])
    x, y = claims.robustness_pairs(a, b, "k_g", by="setup")
    np.testing.assert_array_equal(x, [20, 30, 50])
    np.testing.assert_array_equal(y, [21, 44, np.nan])  # row 2: no session of b reaches the goal
    x, y = claims.robustness_pairs(a, b, "k_g", by="session")
    np.testing.assert_array_equal(x, [15, 40])
    np.testing.assert_array_equal(y, [11, 37.5])
    r = stats.paired(*claims.robustness_pairs(a, b, "k_g", by="setup"))
    assert r.n == 2 and r.mean_diff == pytest.approx(((20 - 21) + (30 - 44)) / 2)


# ---- what a ranking and a paired claim say, against pandas and scipy ------------------------------------------------
def _names_in(text: str) -> list[str]:
    return re.findall(r"(QL|CTQL|pCTQL ω=[\d.]+) (?:[\d.e-]+|n/a)", text.split("lowest first: ")[1])


@pytest.mark.parametrize("centres, holds", [
    ({(*CTQL_D, "e_g"): 0.003, (*P("distance", 0.01), "e_g"): 0.0035, (*QL_D, "e_g"): 0.0045}, True),
    ({(*CTQL_D, "e_g"): 0.0035, (*P("distance", 0.05), "e_g"): 0.003, (*QL_D, "e_g"): 0.0045}, False),
])
def test_the_lowest_claim_ranks_every_mean_and_tests_the_nearest_rival(centres, holds):
    import scipy.stats

    f = frame(centres=centres)
    f.loc[(f.key == key_of(P("distance", 0.1))) & (f.session < S - 2), "e_g"] = math.nan  # 2 of S with a value
    v = verdict("distance.e_g.lowest", ClaimInputs(f))
    assert v.verdict == (HOLDS if holds else FAILS) and v.n == 2 and math.isnan(v.p)
    who = [QL_D, CTQL_D] + [P("distance", o) for o in OMEGAS]
    means = {w: f[f.key == key_of(w)].e_g.mean() for w in who}  # pandas skips NaN
    order = sorted(who, key=lambda w: means[w])
    name = {QL_D: "QL", CTQL_D: "CTQL", **{P("distance", o): f"pCTQL ω={o:g}" for o in OMEGAS}}
    assert v.statistic.startswith("mean e_g / x_max, lowest first: ")
    assert _names_in(v.statistic) == [name[w] for w in order]
    rival = order[1] if holds else order[0]
    p = scipy.stats.ttest_ind(f[f.key == key_of(CTQL_D)].e_g, f[f.key == key_of(rival)].e_g.dropna(),
                              equal_var=False).pvalue
    against = "the runner-up" if holds else "the lowest"
    assert v.note.startswith(f"CTQL vs {against}, {name[rival]}: Welch p {stats.p_text(p)}")
    assert "pCTQL ω=0.1: 8/10 sessions without a value" in v.note


def test_a_claim_on_the_lowest_mean_that_no_session_of_it_has_is_na():
    f = frame()
    f.loc[f.key == key_of(CTQL_D), "e_g"] = math.nan
    v = verdict("distance.e_g.lowest", ClaimInputs(f))
    assert v.verdict == NA and v.note == "CTQL: no session with a value (the greedy policy does not reach the goal)"
    assert _names_in(v.statistic)[-1] == "CTQL"  # ranked last, its mean n/a
    assert v.statistic.endswith("CTQL n/a")


def test_the_paired_claim_says_each_difference_and_p_as_scipy_computes_them():
    import scipy.stats

    shift = {P("gym", o): 0.001 for o in OMEGAS} | {P("gym", 0.05): -0.001}
    f = frame(rob_shift=shift)
    v = verdict("gym.rob_e_g.pctql_larger", ClaimInputs(f))
    parts = v.statistic.split("; ")
    assert len(parts) == 1 + len(OMEGAS)
    for part, w in zip(parts, [QL_G] + [P("gym", o) for o in OMEGAS]):
        rows = f[f.key == key_of(w)]
        d = rows.rob_e_g - rows.e_g
        p = scipy.stats.ttest_rel(rows.rob_e_g, rows.e_g).pvalue
        who = "QL" if w == QL_G else f"pCTQL ω={w[2]:g}"
        assert part == f"{who} perturbed − nominal {claims._num(d.mean())} (mean over {S} sessions), p " \
                       f"{stats.p_text(p)}", part
    # omega 0.05 is significant the other way: it fails the claim, says so and decides its p
    assert v.verdict == FAILS and v.p_of == "pCTQL ω=0.05"
    assert "pCTQL ω=0.05: significant, but smaller under perturbation" in v.note


def test_a_tie_for_the_lowest_mean_holds_and_names_who_ties():
    f = frame(centres={(*CTQL_D, "e_g"): 0.003, (*P("distance", 0.05), "e_g"): 0.003})
    v = verdict("distance.e_g.lowest", ClaimInputs(f))
    assert v.verdict == HOLDS and v.note.endswith("; tied with pCTQL ω=0.05"), v.note
    alone = verdict("distance.e_g.lowest", ClaimInputs(frame(centres={(*CTQL_D, "e_g"): 0.003})))
    assert alone.verdict == HOLDS and "tied" not in alone.note


def test_a_paired_comparison_without_two_pairs_is_na_and_says_whose():
    import scipy.stats

    f = frame()
    f.loc[(f.key == key_of(P("distance", 0.01))) & (f.session > 0), "rob_e_g"] = math.nan  # one pair left
    v = verdict("distance.rob_e_g.centred", ClaimInputs(f))
    r = stats.paired(f[f.key == key_of(P("distance", 0.01))].rob_e_g.to_numpy(float),
                     f[f.key == key_of(P("distance", 0.01))].e_g.to_numpy(float), test="t")
    assert r.reason and v.verdict == NA and v.n == 1 and math.isnan(v.p) and v.p_of == ""
    assert f"pCTQL ω=0.01: {r.reason}" in v.note.split("; ")
    rows = f[f.key == key_of(QL_D)]
    p = scipy.stats.ttest_rel(rows.rob_e_g, rows.e_g).pvalue
    assert v.statistic.startswith(f"QL perturbed − nominal {claims._num((rows.rob_e_g - rows.e_g).mean())} (mean over "
                                  f"{S} sessions), p {stats.p_text(p)}")


def _sd(key, agent, plant=None, actions=(-2.0, 0.0, 2.0), k=(5.83, 1.83), sequential=None, tutor=None):
    """A set-up as the report hands it to the claims: key, meta (its identity's plant and grid, agent, tutor_k),
    its tables and its sessions=auto record."""
    from types import SimpleNamespace

    plant = plant or {"m": 1.0, "l": 1.0, "g": 10.0, "dt": 0.05, "max_speed": 8.0, "max_torque": 2.0,
                      "integrator": "semi_implicit"}
    meta = {"agent": agent, "tutor_k": list(k), "identity": {"plant": plant, "grid": {"actions": list(actions)}}}
    if agent != "ql":  # the tutor as the identity stores it (a tutored set-up's)
        meta["identity"]["tutor"] = tutor or {"k": list(k), "eps_c": 0.03}
    return SimpleNamespace(key=key, meta=meta, episodes=pd.DataFrame({"key": [key]}), control=pd.DataFrame(),
                           sequential=sequential)


def test_a_group_of_one_gain_and_several_tutors_checks_no_tutored_claim():
    """The energy tutors, near_top and the paper's tutor share K = [5.83, 1.83]: a group whose pCTQL omega = 0.05 is
    the energy tutor's, beside a CTQL of the paper's, is no evidence for the paper's claims about one tutor; every
    claim that needs a tutored set-up is n/a (several), the untutored ones are still checked."""
    energy = {"k": [5.83, 1.83], "eps_c": 0.03, "kind": "energy", "switch_angle": 0.5}
    f = frame()
    setups = [_sd(k, a, tutor=energy if a == "pctql" else None)
              for k, a in ((key_of(QL_D), "ql"), (key_of(CTQL_D), "ctql"), (key_of(P("distance", 0.05)), "pctql"))]
    inp = ClaimInputs.from_setups(setups, f)
    assert inp.tutor_k is None and inp.problems["tutor"].kind == claims.SEVERAL
    assert str(inp.problems["tutor"]) == ("the set-ups have 2 different tutors (one gain K, (5.83, 1.83), other kinds, "
                                          "models or actions)")
    v = verdict("distance.E_t.pctql_0.05", inp)
    assert v.verdict == NA and v.missing == claims.SEVERAL and v.note.startswith("pCTQL ω=0.05 (distance): the "
                                                                                   "set-ups have 2 different tutors")
    assert verdict("distance.E_t.ctql", inp).missing == claims.SEVERAL
    # a set-up the store does not have is absent, whatever its tutors would be: "needs", not "different tutors"
    f_absent = f[f.key != key_of(P("distance", 0.05))]
    absent = ClaimInputs.from_setups(setups, f_absent)
    v = verdict("distance.E_t.pctql_0.05", absent)
    assert v.verdict == NA and v.missing == claims.ABSENT and v.note == "needs pCTQL ω=0.05 (distance)", v
    # one tutor, whatever the order of its stored keys: checked
    same = ClaimInputs.from_setups([_sd(key_of(QL_D), "ql"), _sd(key_of(CTQL_D), "ctql", tutor={"k": [5.83, 1.83],
                                                                                                 "eps_c": 0.03}),
                                    _sd(key_of(P("distance", 0.05)), "pctql", tutor={"eps_c": 0.03,
                                                                                     "k": [5.83, 1.83]})], f)
    assert same.problems == {} and verdict("distance.E_t.ctql", same).verdict != NA


@pytest.mark.parametrize("tutor, said", [
    ({"kind": "energy", "switch_angle": 0.5}, "the energy tutor"),
    ({"action": "continuous"}, "tutor.action=continuous"),
    ({"kind": "near_top", "action": "continuous"}, "the near_top tutor, tutor.action=continuous"),
])
def test_the_tutor_alone_claim_is_n_a_for_a_group_of_another_kind_of_tutor_than_the_papers(tutor, said):
    """The rollout is the paper's tutor's (linear, the grid torque nearest to -Kx): a group of one tutor of another kind
    or action gets no gain K for it, and the claim says which tutor it is, as another kind (neither a set-up to add
    nor several tutors); the paper's tutor, its action written or left out, is checked."""
    f = frame()
    stored = {"k": [5.83, 1.83], "eps_c": 0.03, **tutor}
    setups = [_sd(key_of(QL_D), "ql"), _sd(key_of(CTQL_D), "ctql", tutor=stored)]
    inp = ClaimInputs.from_setups(setups, f)
    assert inp.tutored == (key_of(CTQL_D),)  # whose tutor the rollout would be: the claim reads it
    assert inp.tutor_k is None and inp.problems["tutor"].kind == claims.OTHER
    note = f"needs the paper's kind of tutor (linear, the grid torque nearest to -Kx); this group's: {said}"
    assert str(inp.problems["tutor"]) == note
    v = verdict("tutor.no_swing_up", inp)
    assert v.verdict == NA and v.missing == claims.OTHER and v.note == note
    assert verdict("distance.E_t.ctql", inp).verdict != NA  # the learning claims do not need the paper's tutor
    for paper in ({"k": [5.83, 1.83], "eps_c": 0.03}, {"k": [5.83, 1.83], "eps_c": 0.03, "action": "nearest"}):
        plain = ClaimInputs.from_setups([_sd(key_of(QL_D), "ql"), _sd(key_of(CTQL_D), "ctql", tutor=paper)], f)
        assert plain.tutor_k == (5.83, 1.83) and plain.problems == {}
        assert verdict("tutor.no_swing_up", plain).verdict != NA


def test_claim_inputs_from_set_ups_name_what_makes_a_group_not_one():
    rows = pd.DataFrame({"key": ["a", "b", "c", "zz"], "E_t": [1.0, 2.0, 3.0, 4.0]})
    record = {"baseline": "a", "metrics": {}}
    one = ClaimInputs.from_setups([_sd("a", "ql"), _sd("b", "ctql", sequential=record), _sd("c", "pctql")], rows)
    assert list(one.sessions.key) == ["a", "b", "c"] and list(one.sessions.index) == [0, 1, 2]
    assert list(one.sessions.columns) == ["key", "E_t"]  # the rows of its set-ups alone, renumbered, nothing added
    assert one.problems == {} and one.tutor_k == (5.83, 1.83) and one.plant == Pendulum()
    assert one.actions.dtype == float and list(one.actions) == [-2.0, 0.0, 2.0]
    assert set(one.episodes) == set(one.control) == {"a", "b", "c"} and one.sequential == {"b": record}
    # two plants, two torque grids, two tutors, no tutored set-up: each said, the claims that need it n/a
    two_plants = ClaimInputs.from_setups([_sd("a", "ql"), _sd("b", "ctql", plant={**_sd("x", "ql").meta["identity"]
                                                                                  ["plant"], "m": 1.5})], rows)
    def said(inp):
        return {k: (str(v), v.kind) for k, v in inp.problems.items()}

    assert two_plants.plant is None and said(two_plants) == {
        "plant": ("the set-ups have 2 different plants: pass one comparable group", claims.SEVERAL)}
    two_grids = ClaimInputs.from_setups([_sd("a", "ql"), _sd("b", "ctql", actions=(-1.0, 1.0))], rows)
    assert two_grids.actions is None and said(two_grids) == {
        "plant": ("the set-ups have 2 different torque grids: pass one comparable group", claims.SEVERAL)}
    two_tutors = ClaimInputs.from_setups([_sd("a", "ql", k=(0, 0)), _sd("b", "ctql"), _sd("c", "pctql", k=(1, 2))],
                                         rows)
    assert two_tutors.tutor_k is None and said(two_tutors) == {  # QL's stored K is never read
        "tutor": ("the set-ups have 2 different tutors [(1, 2), (5.83, 1.83)]", claims.SEVERAL)}
    untutored = ClaimInputs.from_setups([_sd("a", "ql")], rows)
    assert said(untutored) == {"tutor": ("no CTQL or pCTQL set-up, so no tutor gain K", claims.ABSENT)}
    v = verdict("tutor.no_swing_up", two_tutors)
    assert v.verdict == NA and v.note == "the set-ups have 2 different tutors [(1, 2), (5.83, 1.83)]"
    assert v.missing == claims.SEVERAL
    v = verdict("tutor.no_swing_up", untutored)
    assert v.note == "no CTQL or pCTQL set-up, so no tutor gain K" and v.missing == claims.ABSENT
    # a group of two plants and no tutored set-up: both said; absent first, as running it is the first step
    both = ClaimInputs.from_setups([_sd("a", "ql"), _sd("b", "ql", plant={**_sd("x", "ql").meta["identity"]
                                                                          ["plant"], "m": 1.5})], rows)
    v = verdict("tutor.no_swing_up", both)
    assert v.note == ("the set-ups have 2 different plants: pass one comparable group; no CTQL or pCTQL set-up, so "
                      "no tutor gain K") and v.missing == claims.ABSENT
    v = verdict("tutor.no_swing_up", ClaimInputs(rows))  # inputs made without from_setups: what they lack said
    assert v.note == "needs the plant and the tutor gain K of the set-ups" and v.missing == claims.ABSENT


def test_a_claim_on_a_decided_comparison_uses_the_sequential_decision_not_a_fixed_sample_test():
    cl = claims
    rng = np.random.default_rng(0)
    x, y = rng.normal(0, 1, 12), rng.normal(3, 1, 12)  # clearly lower by a fixed-sample Welch test
    assert cl._welch_outcome("pCTQL", x, y, "lower").verdict == cl.HOLDS
    futile = {"decision": "futile", "look": 2, "looks": 4, "sessions": 12}
    out = cl._welch_outcome("pCTQL", x, y, "lower", decision=futile)
    assert out.verdict == cl.FAILS and "sessions=auto: futile (futility bound) at look 2 of 4 (12 sessions)" in out.text
    same = rng.normal(0, 1, 12)
    rejected = {"decision": "rejected", "look": 1, "looks": 4, "sessions": 12}
    assert cl._welch_outcome("pCTQL", x, same, "lower").verdict == cl.FAILS
    assert cl._welch_outcome("pCTQL", x - 5, same, "lower", decision=rejected).verdict == cl.HOLDS
    # the decision is the one on these two set-ups and exactly these sessions, or none
    rows = pd.DataFrame({"key": ["t"] * 12, "session": range(12)})
    base = pd.DataFrame({"key": ["b"] * 15, "session": range(15)})
    earlier = {"decision": "rejected", "look": 1, "looks": 4, "sessions": 8}  # decided before the set-up's last look
    inp = cl.ClaimInputs(sessions=pd.DataFrame(), sequential={"t": {"baseline": "b", "metrics": {
        "E_t": rejected, "J_avg": earlier}}})
    assert cl._decided(inp, rows, base, "E_t") == rejected and cl._decided(inp, rows, base, "J_avg") == earlier
    assert cl._decided(inp, rows, base, "J_avg_t") is None
    assert cl._decided(inp, rows, base.assign(key="other"), "E_t") is None
    assert cl._decided(inp, rows.iloc[:10], base, "E_t") is None


def test_a_welch_comparison_says_its_numbers_its_direction_and_the_sessions_its_power_needs():
    rng = np.random.default_rng(3)
    x, y = rng.normal(10, 1, 8), rng.normal(10.4, 1, 8)  # not significant
    p = stats.welch(x, y)[0]
    text = f"pCTQL {claims._ms(x)} vs QL {claims._ms(y)}, p {stats.p_text(p)}"
    need = stats.welch_power_n(x, y, claims.POWER, stats.ALPHA)[0]
    observed = "lower" if x.mean() < y.mean() else "higher"
    for expect, verdict_ in (("par", HOLDS), ("lower", FAILS), ("higher", FAILS)):
        o = claims._welch_outcome("pCTQL", x, y, expect)
        assert (o.verdict, o.text, o.note, o.name, o.n) == (verdict_, text, "", "pCTQL", 8) and o.p == p
        if expect in ("par", observed):
            assert o.power == f"pCTQL {need}" and isinstance(need, int) and need > 8
        else:  # more sessions would find the difference the other way: no count of sessions makes it hold
            assert o.power == "pCTQL n/a (the observed difference is the other way)"
    lower, higher = y - 3, y + 3  # significant either way
    right = claims._welch_outcome("CTQL", lower, y, "lower")
    assert right.verdict == HOLDS and right.note == "" and right.power == ""
    wrong = claims._welch_outcome("CTQL", higher, y, "lower")
    assert wrong.verdict == FAILS and wrong.note == "CTQL: significant in the other direction"
    assert claims._welch_outcome("CTQL", higher, y, "par").verdict == FAILS
    # no variance in either group: no test, n/a with the reason, no power to state
    flat = claims._welch_outcome("CTQL", np.ones(4), np.ones(4), "par")
    assert (flat.verdict, flat.note, flat.power, flat.name) == (NA, "CTQL: no variance in either group", "", "CTQL")
    assert math.isnan(flat.p) and flat.text == "CTQL 1 ± 0 vs QL 1 ± 0, p n/a"
    # a sessions=auto decision: named in the text, as decided
    for decision, said in (("rejected", "different (efficacy bound)"), ("futile", "futile (futility bound)"),
                           ("maximum", "not rejected at the maximum"), ("other", "other")):
        o = claims._welch_outcome("CTQL", x, y, "lower", decision={"decision": decision, "look": 2, "looks": 3,
                                                                   "sessions": 8})
        assert o.text == f"{text.replace('pCTQL', 'CTQL')}; sessions=auto: {said} at look 2 of 3 (8 sessions)"
        assert o.power == ""  # a sequential design planned its own power
    # a sessions=auto run that stopped at its maximum with no values to test (every session censored) decided
    # nothing: n/a, not "does not hold", whichever decision it recorded
    censored = np.full(4, np.nan)
    for decision in ("maximum", "undecided"):
        o = claims._welch_outcome("CTQL", censored, y, "lower", decision={"decision": decision, "look": 2,
                                                                          "looks": 2, "sessions": 4})
        assert (o.verdict, o.n) == (NA, 0) and o.note.startswith("CTQL: "), o


def test_censored_sessions_that_could_make_the_result_are_na_and_say_which_way_they_lean():
    rng = np.random.default_rng(4)
    x, y = rng.normal(500, 50, 10), rng.normal(1000, 50, 10)  # x significantly lower
    x[:3] = np.nan  # three of x censored: leaving them out favours x, the result x lower could come from it
    p = stats.welch(x, y)[0]
    o = claims._welch_outcome("CTQL", x, y, "lower", censored=(3, 0))
    assert o.verdict == NA and o.p == p and o.name == "CTQL" and o.n == 7
    assert o.note == ("CTQL: 3 censored sessions vs 0 for QL: leaving them out favours CTQL, so the test on the other "
                      "sessions cannot decide")
    # the same counts the other way (QL censored): the bias works against the result, which stands
    stands = claims._welch_outcome("CTQL", rng.normal(500, 50, 10), np.r_[np.full(3, np.nan), y[3:]], "lower",
                                   censored=(0, 3))
    assert stands.verdict == HOLDS and stands.note == ""


def test_the_claims_table_holds_each_verdict_as_checked():
    f = frame(centres={(*CTQL_D, "E_t"): 500, (*P("distance", 0.005), "E_t"): 1050})
    inp = ClaimInputs(f, plant=Pendulum(), tutor_k=(5.83, 1.83))
    table = check_all(inp).set_index("id")
    for c in claims.CLAIMS:
        v = c.check(inp)
        row = table.loc[c.id]
        assert (row.verdict, row.statistic, row.p_of, row.note, row.test_kind, row.rule, row.test) == (
            v.verdict, v.statistic, v.p_of, v.note, c.kind, c.rule, c.test), c.id
        assert (math.isnan(row.p) and math.isnan(v.p)) or row.p == v.p, c.id
        assert (row.n is pd.NA and v.n is None) or row.n == v.n, c.id
    assert list(check_all(inp, claims.CLAIMS[:2]).id) == [c.id for c in claims.CLAIMS[:2]]  # the claims asked for


def test_a_comparable_group_shares_all_but_agent_tutor_omega_reward_and_threshold():
    from types import SimpleNamespace

    def sd(**identity):
        base = {"seed": 0, "episodes": 100, "plant": {"m": 1.0, "l": 1.0}}
        return SimpleNamespace(meta={"identity": {**base, **identity}})

    one = [sd(agent="ql", reward="distance"), sd(agent="ctql", tutor={"k": [1, 2]}, reward="gym"),
           sd(agent="pctql", omega=0.01, state_threshold=0.0), sd(plant={"l": 1.0, "m": 1.0})]  # key order too
    assert [len(g) for g in claims.comparable_groups(one)] == [4]
    other = [sd(agent="ql"), sd(agent="ql", seed=1), sd(agent="ql", episodes=50), sd(agent="ql")]
    groups = claims.comparable_groups(other)
    assert [len(g) for g in groups] == [2, 1, 1] and groups[0] == [other[0], other[3]]


def test_a_comparable_group_has_one_configuration_and_the_untutored_baseline_is_in_each_of_its_tutors():
    """An ablation flips one setting at a time: each CTQL variant is checked against the QL that reads what it
    reads alike (one QL for the tutor's and the threshold's variants, a QL of its own for the prize's), never two
    set-ups of one role in a group; the gym reward's set-ups join every configuration they agree with (pCTQL's with
    the paper's tutor not the one with the continuous action)."""
    from types import SimpleNamespace

    def sd(agent, reward="distance", prize=5.0, **more):
        rewards = {"distance": {"name": "distance", "prize": prize, "prize_radius": 0.05, "velocity_weight": 0.1},
                   "gym": {"name": "gym", "torque_weight": 0.001, "velocity_weight": 0.1}}
        ident = {"agent": agent, "seed": 0, "episodes": 100, "reward": rewards[reward], **more}
        if agent != "ql":
            ident.setdefault("tutor", {"eps_c": 0.03, "k": [5.83, 1.83]})
        return SimpleNamespace(meta={"identity": ident})

    paper = sd("ctql")
    ql, ql0, gym_ql, gym_p = sd("ql"), sd("ql", prize=0.0), sd("ql", "gym"), sd("pctql", "gym", omega=0.01)
    continuous = sd("ctql", tutor={"action": "continuous", "eps_c": 0.03, "k": [5.83, 1.83]})
    nearest = sd("ctql", tutor={"action": "nearest", "eps_c": 0.03, "k": [5.83, 1.83]})  # the omitted value, written
    threshold, zero = sd("ctql", state_threshold=0.05), sd("ctql", state_threshold=0.0)
    prize0, energy = sd("ctql", prize=0.0), sd("pctql", omega=0.01, tutor={"kind": "energy", "k": [5.83, 1.83]})
    groups = claims.comparable_groups([ql, paper, continuous, threshold, ql0, prize0, gym_ql, gym_p, energy])
    names = {id(v): k for k, v in locals().items() if isinstance(v, SimpleNamespace)}
    as_sets = sorted(sorted(names[id(s)] for s in g) for g in groups)
    expected = [[ql, paper, gym_ql, gym_p], [ql, continuous, gym_ql], [ql, threshold, gym_ql, gym_p],
                [ql0, prize0, gym_ql, gym_p], [ql, energy, gym_ql]]
    assert as_sets == sorted(sorted(names[id(s)] for s in g) for g in expected)
    # a value the identity leaves out is compared as the value itself (the nearest action, the threshold 0)
    assert claims.own_settings(paper) == claims.own_settings(nearest) == claims.own_settings(zero)
    # two distance QLs beside the gym reward's set-ups: one group each, never both in one
    two = claims.comparable_groups([ql, ql0, gym_ql, gym_p])
    assert sorted(sorted(map(id, g)) for g in two) == sorted([sorted(map(id, [ql, gym_ql, gym_p])),
                                                             sorted(map(id, [ql0, gym_ql, gym_p]))])


def test_a_claim_against_ql_takes_the_sequential_decision_and_says_what_sessions_lack():
    f = frame(centres={(*CTQL_D, "E_t"): 500})
    record = {key_of(CTQL_D): {"baseline": key_of(QL_D), "metrics": {
        "E_t": {"decision": "futile", "look": 2, "looks": 3, "sessions": S}}}}
    v = verdict("distance.E_t.ctql", ClaimInputs(f, sequential=record))
    assert v.verdict == FAILS and "sessions=auto: futile (futility bound) at look 2 of 3" in v.statistic
    assert verdict("distance.E_t.ctql", ClaimInputs(f)).verdict == HOLDS  # without it: Welch's fixed-sample test
    # k_g: the sessions whose greedy policy does not reach the goal, counted per set-up
    g = frame()
    g.loc[(g.key == key_of(CTQL_D)) & (g.session < 3), "k_g"] = math.nan
    v = verdict("distance.k_g.nominal", ClaimInputs(g))
    assert "CTQL: 3/10 sessions without a value (the greedy policy does not reach the goal)" in v.note.split("; ")
    # J_avg,t: a censored session has none, said as censored
    h = frame(censor={P("gym", 0.01): 2})
    v = verdict("gym.J_avg_t.pctql_0.01", ClaimInputs(h))
    assert "pCTQL ω=0.01: 2/10 sessions censored (no E_t within E episodes), left out of the test" in v.note


def test_a_claim_that_holds_over_several_comparisons_shows_the_weakest():
    import scipy.stats

    centres = {(*P("distance", o), "J_avg"): 1100 - 200 * i * 0.05 for i, o in enumerate(OMEGAS)}
    f = frame(centres=centres)  # every omega significantly higher, the last the least
    v = verdict("distance.J_avg.pctql", ClaimInputs(f))
    ql = f[(f.agent == "ql") & (f.reward == "distance")].J_avg
    ps = {o: scipy.stats.ttest_ind(f[f.key == key_of(P("distance", o))].J_avg, ql, equal_var=False).pvalue
          for o in OMEGAS}
    weakest = max(ps, key=ps.get)
    assert v.verdict == HOLDS and max(ps.values()) < 0.05
    assert v.p == pytest.approx(ps[weakest]) and v.p_of == f"pCTQL ω={weakest:g}"


def test_robustness_pairs_align_design_rows_in_number_order_and_keep_only_shared_ones():
    def control(rows, shift):
        out = [{"session": 0, "setup": "nominal", "k_g": 1.0, "e_g_over_xmax": 0.1, "goal": True}]
        out += [{"session": 0, "setup": str(i), "k_g": float(i) + shift, "e_g_over_xmax": 0.0, "goal": True}
                for i in rows]
        return pd.DataFrame(out)

    a, b = control(range(12), 0.5), control([1, 2, 10, 11, 3], 0.25)  # b has no row 0, 4-9: those are not pairs
    x, y = claims.robustness_pairs(a, b)  # by design row, the default
    assert x.dtype == y.dtype == float
    np.testing.assert_array_equal(x, [1.5, 2.5, 3.5, 10.5, 11.5])  # 1, 2, 3, 10, 11: as numbers, not as text
    np.testing.assert_array_equal(y, [1.25, 2.25, 3.25, 10.25, 11.25])


def test_numbers_are_written_with_three_digits_or_whole_from_999_5_on():
    assert [claims._num(v) for v in (0.012345, 12.345, 999.4, 999.5, 1234.25, -2345.75, 250.0, math.nan, None)] == [
        "0.0123", "12.3", "999", "1000", "1234", "-2346", "250", "n/a", "n/a"]


def test_a_set_up_is_found_by_its_omega_to_nine_digits_and_two_of_one_name_are_named():
    f = frame()
    near = f.key == key_of(P("gym", 0.01))
    v = verdict("gym.J_avg.pctql_0.01", ClaimInputs(f.assign(omega=np.where(near, 0.01 * (1 + 1e-6), f.omega))))
    assert v.verdict == NA and v.note == "needs pCTQL ω=0.01 (gym)"  # 1e-6 apart: another omega
    assert verdict("gym.J_avg.pctql_0.01", ClaimInputs(f.assign(omega=np.where(near, 0.01 * (1 + 1e-12), f.omega)))
                   ).verdict != NA
    twice = pd.concat([f, f[near].assign(key="pctql-gym-w0.01-other")], ignore_index=True)
    v = verdict("gym.J_avg.pctql_0.01", ClaimInputs(twice))
    assert v.verdict == NA and v.note == (f"several set-ups of pCTQL ω=0.01 (gym) ({key_of(P('gym', 0.01))}, "
                                          "pctql-gym-w0.01-other): pass one comparable group at a time")
    assert v.missing == claims.SEVERAL


def test_ranks_are_competition_ranks_with_ties_and_nan_last():
    means = {"a": 1.0, "b": 2.0, "c": math.nan, "d": 1.0 * (1 + 1e-12)}
    assert claims._rank(means, "lower") == {"a": 1, "b": 3, "c": 4, "d": 1}
    assert claims._rank(means, "higher") == {"a": 2, "b": 1, "c": 4, "d": 2}


def test_the_tutor_share_trend_reads_a_tenth_of_the_episodes_and_at_least_one():
    ep = pd.DataFrame({"session": [0] * 5 + [1] * 5, "episode": list(range(1, 6)) * 2,
                       "tutor_fraction": [0.9, 0.1, 0.1, 0.1, 0.2, 0.8, 0.1, 0.1, 0.1, 0.3]})
    first, last = claims._first_last(ep)
    np.testing.assert_array_equal(first, [0.9, 0.8])  # five episodes: one each end
    np.testing.assert_array_equal(last, [0.2, 0.3])


def test_a_censored_j_avg_t_comparison_says_how_many_sessions_it_left_out():
    v = verdict("gym.J_avg_t.pctql_0.01", inputs(centres={(*P("gym", 0.01), "J_avg_t"): 1200}, censor={QL_G: 2}))
    assert "QL: 2/10 sessions censored (no E_t within E episodes), left out of the test" in v.note.split("; ")


def test_a_comparison_left_undecided_by_censoring_still_says_the_sessions_its_power_needs():
    f = frame(censor={P("distance", 0.1): 2})
    v = verdict("distance.E_t.pctql_other", ClaimInputs(f))
    x, y = (f[f.key == key_of(s)].E_t.to_numpy() for s in (P("distance", 0.1), QL_D))
    need, _ = stats.welch_power_n(x, y, claims.POWER, stats.ALPHA)
    assert v.verdict == NA and f"pCTQL ω=0.1 {need}" in v.note.split("power at the observed difference: ")[1]


def test_censoring_that_favours_the_baseline_names_it():
    v = verdict("distance.E_t.pctql_other", inputs(censor={QL_D: 2}))
    assert v.verdict == NA and "leaving them out favours QL, so the test on the other sessions cannot decide" in v.note


def test_a_comparison_whose_power_cannot_be_computed_says_why():
    same = {(*P("gym", 0.01), "J_avg"): CENTRE["J_avg"][0]}  # the same sessions as QL's: no difference
    f = frame(centres=same)
    f.loc[f.key == key_of(P("gym", 0.01)), "J_avg"] = f.loc[f.key == key_of(QL_G), "J_avg"].to_numpy()
    v = verdict("gym.J_avg.pctql_0.01", ClaimInputs(f))
    assert v.verdict == FAILS
    assert v.note.endswith("pCTQL ω=0.01 n/a (no observed difference: no number of sessions detects it)"), v.note


def test_claim_inputs_read_set_ups_without_a_sessions_auto_record():
    from types import SimpleNamespace

    rows = pd.DataFrame({"key": ["a", "b"], "E_t": [1.0, 2.0]})
    plain = [SimpleNamespace(**{k: v for k, v in vars(_sd(key, agent)).items() if k != "sequential"})
             for key, agent in (("a", "ql"), ("b", "ctql"))]
    assert ClaimInputs.from_setups(plain, rows).sequential == {}


def test_the_claims_table_has_its_columns_in_order_and_p_as_floats():
    out = check_all(inputs())
    assert list(out.columns) == claims.COLUMNS and out.p.dtype == float


def test_a_claim_over_two_comparisons_names_the_deciding_one_and_one_without_p_names_the_first():
    def held(name, p):
        return claims.Outcome(HOLDS, f"{name} text", p, 10, "", name=name)

    v = claims._combine([held("a", 0.01), held("b", 0.03)])
    assert (v.verdict, v.p, v.p_of, v.n) == (HOLDS, 0.03, "b", 10)
    v = claims._combine([held("a", math.nan), held("b", math.nan)])  # no p (a rollout): the first decides
    assert v.verdict == HOLDS and math.isnan(v.p) and v.p_of == "a"
    assert claims._combine([held("a", 0.01)]).p_of == ""


def test_means_within_a_billionth_of_each_other_tie_at_any_magnitude():
    assert claims._close(2.0, 2.0) and claims._close(1000.0, 1000.0 * (1 + 1e-12))
    assert not claims._close(1000.0, 1000.0 * (1 + 1e-8))
    assert claims._rank({"a": 1000.0, "b": 1000.0 * (1 + 1e-12), "c": 2000.0}, "lower") == {"a": 1, "b": 1, "c": 3}


def test_the_lowest_mean_text_lists_every_set_up_with_its_mean():
    f = frame(centres={(*CTQL_D, "e_g"): 0.003})
    v = verdict("distance.e_g.lowest", ClaimInputs(f))
    means = {s: f[f.key == key_of(s)].e_g.mean() for s in PAPER if s[1] == "distance"}
    ranked = sorted(means, key=means.get)
    assert v.statistic == "mean e_g / x_max, lowest first: " + ", ".join(
        f"{claims._short(a, o)} {claims._num(means[(a, r, o)])}" for a, r, o in ranked)


def test_a_lowest_mean_claim_on_a_set_up_without_values_is_na_with_no_p_and_no_sessions():
    f = frame()
    f.loc[f.key == key_of(CTQL_D), "e_g"] = math.nan
    v = verdict("distance.e_g.lowest", ClaimInputs(f))
    assert v.verdict == NA and math.isnan(v.p) and v.n == 0


def test_a_lowest_mean_rival_without_a_welch_p_says_why():
    f = frame(centres={(*CTQL_D, "e_g"): 0.003})
    runner_up = f.key == key_of(P("distance", 0.001))
    f.loc[runner_up, "e_g"] = 0.0031  # one value for every session: no variance
    f.loc[f.key == key_of(CTQL_D), "e_g"] = 0.003
    v = verdict("distance.e_g.lowest", ClaimInputs(f))
    assert "CTQL vs the runner-up, pCTQL ω=0.001: Welch p n/a (" in v.note


def test_a_robustness_claim_without_the_evaluation_names_each_set_up_it_lacks():
    f = frame()
    f.loc[f.key.isin([key_of(QL_G), key_of(P("gym", 0.01))]), "rob_goal"] = math.nan
    v = verdict("gym.rob_k_g", ClaimInputs(f))
    assert v.verdict == NA and v.note == ("needs the robustness evaluation (robustness.setups > 0) of QL, "
                                          "pCTQL ω=0.01")


def test_a_paired_claim_that_holds_has_no_note_and_names_its_deciding_comparison():
    v = verdict("gym.rob_e_g.pctql_larger", inputs(rob_shift={P("gym", o): 0.001 for o in OMEGAS}))
    assert v.verdict == HOLDS and v.note == "" and v.p_of.startswith("pCTQL ω=")


def test_the_tutor_rollout_takes_the_torques_and_the_start_it_is_given():
    plant = Pendulum()
    r = claims.tutor_rollout(plant, (5.83, 1.83), actions=[-1.0, 1.0], x0=(1.0, 2.0), steps=3)
    assert set(r.torques) <= {-1.0, 1.0} and r.norms[0] == math.hypot(1.0, 2.0)


def test_robustness_pairs_are_the_shared_rows_whichever_set_up_comes_first():
    def control(rows, shift):
        return pd.DataFrame([{"session": 0, "setup": str(i), "k_g": float(i) + shift, "e_g_over_xmax": 0.0,
                              "goal": True} for i in rows])

    x, y = claims.robustness_pairs(control([1, 2, 10], 0.25), control(range(12), 0.5))
    np.testing.assert_array_equal(x, [1.25, 2.25, 10.25])
    np.testing.assert_array_equal(y, [1.5, 2.5, 10.5])


def test_one_plant_whatever_the_order_of_its_stored_keys():
    rows = pd.DataFrame({"key": ["a", "b"], "E_t": [1.0, 2.0]})
    plant = _sd("a", "ql").meta["identity"]["plant"]
    reordered = dict(reversed(list(plant.items())))
    one = ClaimInputs.from_setups([_sd("a", "ql"), _sd("b", "ctql", plant=reordered)], rows)
    assert one.problems == {} and one.plant == Pendulum()


def test_a_claim_missing_one_set_up_and_holding_two_of_another_says_both():
    f = frame(drop=[CTQL_D])
    twice = pd.concat([f, f[f.key == key_of(QL_D)].assign(key="ql-distance-other")], ignore_index=True)
    v = verdict("distance.E_t.ctql", ClaimInputs(twice))
    assert v.verdict == NA and v.note == ("needs CTQL (distance); several set-ups of QL (distance) "
                                          "(ql-distance-0123456789ab, ql-distance-other): pass one comparable group "
                                          "at a time")
    assert v.missing == claims.ABSENT  # running the absent one comes first
    twice_only = pd.concat([frame(), f[f.key == key_of(QL_D)].assign(key="ql-distance-other")], ignore_index=True)
    assert verdict("distance.E_t.ctql", ClaimInputs(twice_only)).missing == claims.SEVERAL


def test_combined_power_notes_list_each_comparison_and_an_na_decider_shows_no_p():
    def outcome(verdict_, p, name, power=""):
        return claims.Outcome(verdict_, f"{name} text", p, 10, "", power=power, name=name)

    v = claims._combine([outcome(FAILS, 0.4, "a", "a 30"), outcome(FAILS, 0.6, "b", "b 90")])
    assert v.note == "sessions per group a Welch test needs for 80% power at the observed difference: a 30, b 90"
    v = claims._combine([outcome(NA, 0.3, "a")])
    assert v.verdict == NA and math.isnan(v.p) and v.p_of == ""


def test_equal_means_tie_also_at_zero():
    assert claims._close(0.0, 0.0) and not claims._close(0.0, 1e-300)


def test_a_lowest_mean_claim_notes_its_rival_its_ties_and_the_sessions_without_a_value():
    f = frame(centres={(*CTQL_D, "e_g"): 0.003, (*P("distance", 0.01), "e_g"): 0.003})
    f.loc[f.key == key_of(P("distance", 0.01)), "e_g"] = f.loc[f.key == key_of(CTQL_D), "e_g"].to_numpy()
    f.loc[f.key == key_of(P("distance", 0.05)), "e_g"] = f.loc[f.key == key_of(CTQL_D), "e_g"].to_numpy()
    f.loc[(f.key == key_of(QL_D)) & (f.session < 2), "e_g"] = math.nan
    v = verdict("distance.e_g.lowest", ClaimInputs(f))
    ctql = f[f.key == key_of(CTQL_D)].e_g.to_numpy()
    p, _ = stats.welch(ctql, ctql)
    assert v.verdict == HOLDS and v.note.split("; ") == [
        f"CTQL vs the runner-up, pCTQL ω=0.01: Welch p {stats.p_text(p)}", "tied with pCTQL ω=0.01, pCTQL ω=0.05",
        f"QL: 2/{S} sessions without a value (the greedy policy does not reach the goal)"]


def test_a_centred_robustness_claim_that_holds_names_its_deciding_comparison():
    v = verdict("distance.rob_e_g.centred", inputs())
    assert v.verdict == HOLDS and v.note == "" and v.p_of in {"QL", "CTQL", *(f"pCTQL ω={o:g}" for o in OMEGAS)}


def test_censored_sessions_bias_only_e_t_comparisons():
    """QL's censored sessions lack E_t, not J_avg: a J_avg comparison stands whatever the censoring."""
    v = verdict("distance.J_avg.ctql", inputs(centres={(*CTQL_D, "J_avg"): 1100}, censor={QL_D: 3}))
    assert v.verdict == HOLDS and "censored" not in v.note


def test_a_p_of_exactly_0_05_is_not_significant_in_welchs_paired_and_combined_rules(monkeypatch):
    """The rule is p < 0.05: a p of 0.05 itself is on par, in a Welch comparison, a paired t-test and the choice of a
    claim's deciding comparison (p injected: no sample gives exactly 0.05)."""
    x, y = np.linspace(0.0, 1.0, 10), np.linspace(0.5, 1.5, 10)
    monkeypatch.setattr(stats, "welch", lambda a, b: (0.05, None))
    assert claims._welch_outcome("CTQL", x, y, "par").verdict == HOLDS
    assert claims._welch_outcome("CTQL", x, y, "lower").verdict == FAILS
    monkeypatch.setattr(stats, "paired", lambda a, b, test: stats.Paired(0.05, 0.1, 0.1, 10, None))
    rows = pd.DataFrame({"rob_e_g": x, "e_g": y})
    assert claims._paired_outcome("QL", rows, "par").verdict == HOLDS
    on_par, significant = (claims.Outcome(HOLDS, "a", 0.05, 10, "", name="a"),
                           claims.Outcome(HOLDS, "b", 0.01, 10, "", name="b"))
    v = claims._combine([on_par, significant])
    assert (v.p, v.p_of) == (0.01, "b")  # the largest significant p, not 0.05's


def test_a_metric_every_session_should_have_names_the_sessions_without_a_value():
    """J_avg has a value in every stored session; one missing (a store read wrong) is said, not silently left out."""
    f = frame()
    f.loc[(f.key == key_of(CTQL_D)) & (f.session == 3), "J_avg"] = math.nan
    v = verdict("distance.J_avg.ctql", ClaimInputs(f))
    assert "CTQL: 1/10 sessions without a value (no value stored)" in v.note
    assert "without a value" not in verdict("distance.J_avg.ctql", ClaimInputs(frame())).note
