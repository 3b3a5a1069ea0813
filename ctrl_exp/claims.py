"""The paper's claims as checks over a report's per-session metrics: a registry of `Claim`s, each with
where the paper makes it, a short paraphrase, the statistic and the test, and a function that turns
`ClaimInputs` into a `Verdict` (holds / does not hold / n/a, and why).

The paper's rule decides: Welch's t-test (``scipy.stats.ttest_ind(equal_var=False)``), two-sided,
p < 0.05. "X < QL" or "X > QL" holds when the difference is significant and in that direction; "on par"
holds when it is not significant. A claim about several set-ups holds when it holds for each of them,
does not hold when it fails for one, and is n/a when one comparison cannot be made (e.g. fewer than 2
sessions with a value) and none fails. Claims about a ranking, a trend or the same sessions under two
conditions state their own test. Only the paper's set-ups are looked at (QL, CTQL, pCTQL with
omega in PAPER_OMEGAS); a claim whose set-ups are missing is n/a and says which it needs.

Inputs: one comparable group at a time. The set-ups of one group share everything but agent, omega and reward,
with one tutor (``comparable_groups`` splits a store so); within a group each of (agent, reward, omega) must be one
set-up, else the claims that need it are n/a ("several set-ups ...").

    inputs = ClaimInputs.from_setups(group, per_session)   # per_session: report.session_metrics rows
    table = check_all(inputs)                              # one row per claim
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pandas as pd

from . import stats
from .grid import Grid, nearest_index
from .metrics import settling_step
from .plants.pendulum import Pendulum, wrap_angle
from .sequential import DECISIONS

HOLDS, FAILS, NA = "holds", "does not hold", "n/a"
# why a claim is n/a for what its inputs hold: a set-up (or its table) they lack, or several set-ups where it needs one
# ... or a set-up of another kind than the claim is about (a group whose tutor is not the paper's kind, for the rollout)
ABSENT, SEVERAL, OTHER = "absent", "several", "other"
PAPER_OMEGAS = (0.001, 0.005, 0.01, 0.05, 0.1)
POWER = 0.8
MIN_SIGNED_RANK = 6  # two-sided exact signed-rank p >= 2 / 2^n: below 6 pairs it never reaches 0.05
TREND_SHARE = 0.1  # the tutor-share trend compares the first and the last 10% of each session's episodes
# the tutor-alone rollout: the paper's episode length, goal window and tolerance
ROLLOUT_STEPS, ROLLOUT_N_MINUS, ROLLOUT_ETA_FRACTION = 400, 300, 0.05
NAMES = {"ql": "QL", "ctql": "CTQL", "pctql": "pCTQL"}
DIRECTIONS = {"lower", "higher", "par"}


# ---- inputs and outputs --------------------------------------------------------------------------
@dataclass
class ClaimInputs:
    """What the claims read.

    sessions: one row per session and set-up, with the columns of ``report.session_metrics``: key,
      label, agent ('ql' | 'ctql' | 'pctql'), reward ('distance' | 'gym'), omega (NaN or None but for
      pCTQL), session, J_avg, E_t (NaN = censored), censored, J_avg_t, k_g, e_g (nominal, e_g / x_max,
      NaN when the goal is not reached), rob_goal, rob_k_g, rob_e_g.
    episodes: set-up key -> its episodes table (session, episode, J, tutor_fraction, goal).
    control: set-up key -> its control table (session, setup, ..., k_g, e_g_over_xmax, goal); only
      ``robustness_pairs`` reads it.
    plant, tutor_k, actions: the plant, the tutor's gain K and the torque grid of the group, for the
      tutor-alone rollout (None: that claim is n/a; actions None: the paper's 25 torques).
    problems: why the group is not one comparable group, or lacks what a claim needs (set by from_setups, each a
      Missing); any problem makes the claims it concerns n/a.
    """

    sessions: pd.DataFrame
    episodes: dict[str, pd.DataFrame] = field(default_factory=dict)
    control: dict[str, pd.DataFrame] = field(default_factory=dict)
    plant: Pendulum | None = None
    tutor_k: tuple[float, float] | None = None
    actions: np.ndarray | None = None
    problems: dict[str, Missing] = field(default_factory=dict)  # "plant" / "tutor" -> why it is not known
    sequential: dict[str, dict] = field(default_factory=dict)  # key -> its sessions=auto decisions (see _decided)
    tutored: tuple[str, ...] = ()  # the keys of the tutored set-ups (whose tutor the rollout is)
    read: set[str] = field(default_factory=set)  # the set-ups a claim has read (check_all: each claim's own)

    @classmethod
    def from_setups(cls, setups: Iterable, sessions: pd.DataFrame) -> ClaimInputs:
        """From the report's set-ups (anything with .key, .meta, .episodes, .control: report.SetupData)
        of one comparable group, and their per-session metrics (rows of other set-ups are dropped)."""
        setups = list(setups)
        keys = {sd.key for sd in setups}
        rows = sessions[sessions.key.isin(keys)].reset_index(drop=True)
        problems = {}
        plants = {json.dumps(sd.meta["identity"]["plant"], sort_keys=True) for sd in setups}
        grids = {json.dumps(sd.meta["identity"]["grid"]["actions"]) for sd in setups}
        tutors = {tuple(sd.meta["tutor_k"]) for sd in setups if sd.meta["agent"] != "ql"}
        # the tutors as stored: one gain K may be several tutors (the energy tutors, near_top and the paper's share it)
        stored = {json.dumps(sd.meta["identity"].get("tutor"), sort_keys=True) for sd in setups
                  if sd.meta["agent"] != "ql"}
        plant = actions = k = None
        if len(plants) == 1:
            plant = Pendulum(**json.loads(plants.pop()))
        elif plants:
            problems["plant"] = Missing(f"the set-ups have {len(plants)} different plants: pass one comparable "
                                        "group", SEVERAL)
        if len(grids) == 1:
            actions = np.asarray(json.loads(grids.pop()), dtype=float)
        elif grids:
            problems["plant"] = Missing(f"the set-ups have {len(grids)} different torque grids: pass one "
                                        "comparable group", SEVERAL)
        if len(tutors) == 1 and len(stored) == 1:
            k = tutors.pop()
            tutor = json.loads(stored.pop()) or {}
            other = ([f"the {tutor['kind']} tutor"] if "kind" in tutor else []) + (
                [f"tutor.action={tutor['action']}"] if tutor.get("action", "nearest") != "nearest" else [])
            if other:  # the rollout is the paper's tutor's: another tutor's would need its own
                k = None
                problems["tutor"] = Missing(f"needs the paper's kind of tutor (linear, the grid torque nearest to "
                                            f"-Kx); this group's: {', '.join(other)}", OTHER)
        elif len(tutors) > 1:
            problems["tutor"] = Missing(f"the set-ups have {len(tutors)} different tutors {sorted(tutors)}", SEVERAL)
        elif len(stored) > 1:
            problems["tutor"] = Missing(f"the set-ups have {len(stored)} different tutors (one gain K, "
                                        f"{list(tutors)[0]}, other kinds, models or actions)", SEVERAL)
        else:
            problems["tutor"] = Missing("no CTQL or pCTQL set-up, so no tutor gain K")
        decided = {sd.key: sd.sequential for sd in setups if getattr(sd, "sequential", None)}
        return cls(rows, {sd.key: sd.episodes for sd in setups}, {sd.key: sd.control for sd in setups},
                   plant, k, actions, problems, decided,
                   tuple(sorted(sd.key for sd in setups if sd.meta["agent"] != "ql")))


# what a set-up of a comparable group reads beyond what every set-up of the group shares: its agent and omega (the
# claims' roles), its tutor, CTQL's state rule and its reward (a group has the distance and the gym reward side by side)
OWN = ("agent", "tutor", "omega", "reward", "state_threshold")


def own_settings(sd) -> dict[str, str]:
    """A set-up's settings beyond its group's shared ones, as the claims compare them (each value as JSON): each of its
    reward's parameters (not the reward's name), its tutor whole (two tutors are one only where every field is) and
    CTQL's state threshold, each where the set-up reads it, with the value its identity leaves out filled in (the
    tutor's nearest action, the threshold 0)."""
    from .labels import value_at
    from .spec import dotted

    ident = sd.meta["identity"]
    flat = dotted(ident)
    own = {k: json.dumps(v) for k, v in flat.items() if k.startswith("reward.") and k != "reward.name"}
    if "tutor" in ident:
        own["tutor"] = json.dumps({**ident["tutor"], "action": value_at(flat, "tutor.action")}, sort_keys=True)
    if ident.get("agent") == "ctql":
        own["state_threshold"] = json.dumps(value_at(flat, "state_threshold"))
    return own


def comparable_groups(setups: Iterable) -> list[list]:
    """Split set-ups (with .meta['identity']) into the groups the claims are checked on, each like the paper's grid:
    set-ups that share everything but agent, omega, tutor, CTQL's threshold and reward, and agree wherever two of them
    read one of those (one tutor, one threshold, one prize, ...): the largest such groups. An untutored set-up reads no
    tutor, so it is in the group of each of its tutored set-ups' tutors (an ablation's QL is the baseline of its CTQL
    with the paper's tutor and of the one with the continuous action). Each (agent, reward, omega) has at most one
    set-up in a group (two of one are told apart by a setting both read); the paper's grid is one group per
    integrator and sizes."""
    shared: dict[str, list] = {}
    for sd in setups:
        ident = {k: v for k, v in sd.meta["identity"].items() if k not in OWN}
        shared.setdefault(json.dumps(ident, sort_keys=True), []).append(sd)
    out = []
    for members in shared.values():
        own = [own_settings(sd) for sd in members]
        agree = [{j for j, b in enumerate(own) if j != i and all(a[k] == b[k] for k in a.keys() & b.keys())}
                 for i, a in enumerate(own)]
        out += [[members[i] for i in group] for group in _largest_groups(agree)]
    return out


def _largest_groups(agree: list[set[int]]) -> list[list[int]]:
    """The largest sets of members that pairwise agree (agree[i]: the members i agrees with), each in the members'
    order, in the order of their first members: the maximal cliques (Bron and Kerbosch, with a pivot)."""
    found = []

    def grow(group: set, candidates: set, excluded: set) -> None:
        if not candidates and not excluded:
            found.append(sorted(group))
            return
        pivot = max(candidates | excluded, key=lambda u: len(agree[u] & candidates))
        for v in sorted(candidates - agree[pivot]):
            grow(group | {v}, candidates & agree[v], excluded & agree[v])
            candidates = candidates - {v}
            excluded = excluded | {v}

    grow(set(), set(range(len(agree))), set())
    return sorted(found)


@dataclass(frozen=True)
class Verdict:
    """verdict: HOLDS, FAILS or NA; statistic: the numbers that decide it; p: the p-value of the
    deciding comparison (the first that fails, else the weakest that holds; NaN when the claim has
    none); n: the fewest sessions with a value in any group compared; note: why n/a, censored or
    missing values, power; p_of: for a claim over several comparisons, the one whose p is shown; missing: for a
    claim n/a for what its inputs hold, ABSENT, SEVERAL or OTHER (Missing.kind), else ""."""

    verdict: str
    statistic: str = ""
    p: float = math.nan
    n: int | None = None
    note: str = ""
    p_of: str = ""
    missing: str = ""


@dataclass(frozen=True)
class Test:
    """A kind of test the claims use: its short name (the claims table's link into the report's glossary) and
    what it computes, said once for every claim that uses it."""

    name: str
    text: str


@dataclass(frozen=True)
class Claim:
    id: str
    where: str  # section / figure of the paper
    claim: str  # what the paper says, paraphrased
    statistic: str  # what is computed
    kind: str  # the kind of test (a key of TESTS)
    rule: str  # when it holds, in terms of that test
    check: Callable[[ClaimInputs], Verdict]

    @property
    def test(self) -> str:
        """The whole description: the kind of test, then the claim's rule."""
        return f"{TESTS[self.kind].text}; {self.rule}"


CLAIMS: list[Claim] = []
COLUMNS = ["id", "where", "claim", "verdict", "statistic", "p", "p_of", "n", "test", "test_kind", "rule", "note",
           "missing", "setups"]


def claim(id: str, where: str, text: str, statistic: str, kind: str, rule: str):
    """Register a check function as a claim, decided by a test of `kind` (TESTS) with `rule`."""
    def register(fn: Callable[[ClaimInputs], Verdict]):
        assert all(c.id != id for c in CLAIMS), id
        assert kind in TESTS, kind
        CLAIMS.append(Claim(id, where, text, statistic, kind, rule, fn))
        return fn
    return register


def check_all(inputs: ClaimInputs, claims: Iterable[Claim] | None = None) -> pd.DataFrame:
    """One row per claim: id, where, claim, verdict, statistic, p, p_of (which comparison's p, for a claim over
    several), n, test (the whole description), test_kind (a key of TESTS), rule, note, missing (Verdict.missing),
    setups (the keys of the set-ups it read, comma-separated: two groups that share them give it the same verdict)."""
    rows = []
    for c in (CLAIMS if claims is None else claims):
        inputs.read.clear()
        v = c.check(inputs)
        rows.append({"id": c.id, "where": c.where, "claim": c.claim, "verdict": v.verdict,
                     "statistic": v.statistic, "p": v.p, "p_of": v.p_of, "n": v.n, "test": c.test,
                     "test_kind": c.kind, "rule": c.rule, "note": v.note, "missing": v.missing,
                     "setups": ",".join(sorted(inputs.read))})
    out = pd.DataFrame(rows, columns=COLUMNS)
    out["p"] = out["p"].astype(float)
    out["n"] = out["n"].astype("Int64")
    return out


# ---- looking up set-ups --------------------------------------------------------------------------
def _label(agent: str, reward: str, omega: float | None = None) -> str:
    who = f"pCTQL ω={omega:g}" if agent == "pctql" else NAMES[agent]
    return f"{who} ({reward})"


def _short(agent: str, omega: float | None = None) -> str:
    return f"pCTQL ω={omega:g}" if agent == "pctql" else NAMES[agent]


class Missing(Exception):
    """A set-up a claim needs is not (uniquely) in the inputs: the claim is n/a with this reason. kind: ABSENT (the
    inputs lack the set-up, or a table of it), SEVERAL (they hold several where the claim needs one) or OTHER (theirs
    is of another kind than the claim is about)."""

    def __init__(self, note: str, kind: str = ABSENT):
        assert kind in (ABSENT, SEVERAL, OTHER), kind
        super().__init__(note)
        self.kind = kind


def _rows(inp: ClaimInputs, agent: str, reward: str, omega: float | None = None) -> pd.DataFrame:
    """The sessions of the one set-up of (agent, reward, omega); a tutored one only where the group has one tutor (the
    paper's claims are about one: a set-up of another tutor is no evidence for them)."""
    s = inp.sessions
    part = s[(s.agent == agent) & (s.reward == reward)]
    if agent == "pctql":
        om = pd.to_numeric(part.omega, errors="coerce").to_numpy(dtype=float)
        part = part[np.isclose(om, omega, rtol=1e-9, atol=1e-12)]
    keys = sorted(set(part.key))
    if not keys:  # absent first: a set-up the store does not have is not one of several tutors
        raise Missing(f"needs {_label(agent, reward, omega)}")
    tutors = inp.problems.get("tutor")
    if agent != "ql" and tutors is not None and tutors.kind == SEVERAL:
        raise Missing(f"{_label(agent, reward, omega)}: {tutors}", SEVERAL)
    if len(keys) > 1:
        raise Missing(f"several set-ups of {_label(agent, reward, omega)} ({', '.join(keys)}): pass one "
                      "comparable group at a time", SEVERAL)
    inp.read.add(keys[0])
    return part.sort_values("session")


def _need(inp: ClaimInputs, wanted: list[tuple]) -> dict[tuple, pd.DataFrame]:
    """Rows of each wanted (agent, reward, omega); Missing naming every set-up that is absent, then those the inputs
    hold several of (ABSENT where any is absent: running it is the first step)."""
    found, absent, several = {}, [], []
    for w in wanted:
        try:
            found[w] = _rows(inp, *w)
        except Missing as err:
            (absent if err.kind == ABSENT else several).append(w if err.kind == ABSENT else str(err))
    if absent or several:
        needs = [f"needs {', '.join(_label(*w) for w in absent)}"] if absent else []
        raise Missing("; ".join(needs + several), ABSENT if absent else SEVERAL)
    return found


def _na(fn):
    """A check that raises Missing is n/a with its reason."""
    def wrapper(inp: ClaimInputs) -> Verdict:
        try:
            return fn(inp)
        except Missing as err:
            return Verdict(NA, note=str(err), missing=err.kind)
    wrapper.__name__, wrapper.__doc__ = fn.__name__, fn.__doc__
    return wrapper


def _values(rows: pd.DataFrame, column: str) -> np.ndarray:
    return rows[column].to_numpy(dtype=float)


# ---- formatting ----------------------------------------------------------------------------------
def _num(x: float) -> str:
    if x is None or not math.isfinite(x):
        return "n/a"
    if abs(x) >= 999.5:  # whole (below it, three significant digits are the integer digits of 100 to 999)
        return f"{x:.0f}"
    return f"{x:.3g}"


def _ms(x: np.ndarray) -> str:
    x = np.asarray(x, dtype=float)
    if len(x) and np.isnan(x).all():  # no session has a value (E_t or k_g never reached): censored, not "n/a ± n/a"
        return f"censored ({len(x)}/{len(x)})"
    mean, sd = stats.mean_sd(x)
    return f"{_num(mean)} ± {_num(sd)}"


# ---- comparisons with QL (Welch) -----------------------------------------------------------------
class Outcome(NamedTuple):
    verdict: str
    text: str
    p: float
    n: int
    note: str
    power: str = ""  # for a comparison that is not significant: sessions per group for 80% power
    name: str = ""  # which comparison (the set-up's short name)


def _decided(inp: ClaimInputs, rows: pd.DataFrame, base: pd.DataFrame, column: str) -> dict | None:
    """The sessions=auto decision on this comparison (set-up rows against base rows, one metric), where the run
    that made it compared the same two set-ups and these rows are the sessions it left (its last look: a comparison
    decided at an earlier look keeps its decision while the set-up grows for its other metrics); else None (more
    sessions were added since, or fewer are read)."""
    record = inp.sequential.get(rows.key.iloc[0]) if len(rows) else None
    if not record or record.get("baseline") != (base.key.iloc[0] if len(base) else None):
        return None
    decided = record.get("metrics") or {}
    d = decided.get(column)
    last = max((m.get("sessions", 0) for m in decided.values()), default=0)
    return d if d and last == len(rows) else None


def _welch_outcome(name: str, x: np.ndarray, y: np.ndarray, expect: str, base: str = "QL",
                   censored: tuple[int, int] | None = None, decision: dict | None = None) -> Outcome:
    """x (the set-up) against y (its baseline): expect 'lower', 'higher' or 'par'.

    censored (E_t only): how many sessions of x and of y are censored. They are left out of the test, and
    they are the slowest sessions; when the counts differ, leaving them out makes the group with more of
    them look faster than it is. A result stands only if that bias works against it (e.g. "x lower" holds
    when QL has the more censored sessions); otherwise the comparison is n/a.

    decision: a sessions=auto run's decision on this comparison (_decided): significance is then its group-sequential
    decision (rejected by the efficacy bound), valid over its looks, instead of a fixed-sample Welch test at the
    final count (whose p is still shown).
    """
    assert expect in DIRECTIONS
    p, why = stats.welch(x, y)
    n = int(min((~np.isnan(x)).sum(), (~np.isnan(y)).sum()))
    text = f"{name} {_ms(x)} vs {base} {_ms(y)}, p {stats.p_text(p)}"
    if decision is not None:
        what = DECISIONS.get(decision["decision"], decision["decision"])
        text += (f"; sessions=auto: {what} at look {decision['look']} of {decision['looks']} "
                 f"({decision['sessions']} sessions)")
    if why:  # nothing to test: n/a, also where a sessions=auto run stopped at its maximum without a test
        return Outcome(NA, text, p, n, f"{name}: {why}", name=name)
    significant = p < stats.ALPHA if decision is None else decision["decision"] == "rejected"
    x_higher = np.nanmean(x) > np.nanmean(y)
    right = expect == "par" or (not x_higher if expect == "lower" else x_higher)
    power = ""
    if decision is None and not significant:  # (a sequential design planned its own power: docs/sequential.md)
        need, why_not = stats.welch_power_n(x, y, POWER, stats.ALPHA)
        power = f"{name} {need}" if why_not is None else f"{name} n/a ({why_not})"
        if not right and why_not is None:  # more sessions would find the difference the claim does not expect
            power = f"{name} n/a (the observed difference is the other way)"
    if expect == "par":
        verdict, note = (FAILS if significant else HOLDS), ""
    else:
        verdict = HOLDS if significant and right else FAILS
        note = f"{name}: significant in the other direction" if significant and not right else ""
    if censored and censored[0] != censored[1]:
        favours_x = censored[0] > censored[1]  # the group left looking faster than it is
        if significant:
            stands = favours_x == x_higher  # the favoured group was found the slower one anyway
        else:
            stands = expect == "lower" and favours_x  # x not found faster even though favoured
        if not stands:
            return Outcome(NA, text, p, n, f"{name}: {censored[0]} censored sessions vs {censored[1]} for {base}: "
                           "leaving them out favours " + (name if favours_x else base) + ", so the test on the "
                           "other sessions cannot decide", power, name)
    return Outcome(verdict, text, p, n, note, power, name)


def _combine(outcomes: list[Outcome], extra_notes: Iterable[str] = ()) -> Verdict:
    """Holds when every outcome holds; does not hold when one fails; else n/a."""
    failed = [o for o in outcomes if o.verdict == FAILS]
    na = [o for o in outcomes if o.verdict == NA]
    if failed:
        verdict, decider = FAILS, failed[0]
    elif na:
        verdict, decider = NA, na[0]
    else:
        verdict = HOLDS
        finite = [o for o in outcomes if math.isfinite(o.p)]
        # the weakest: for a significance claim the largest p, for an on-par claim the smallest
        decider = max(finite, key=lambda o: o.p if o.p < stats.ALPHA else -o.p) if finite else outcomes[0]
    notes = [o.note for o in outcomes if o.note] + [t for t in extra_notes if t]
    power = [o.power for o in outcomes if o.power]
    if power:
        notes.append(f"sessions per group a Welch test needs for {POWER:.0%} power at the observed difference: "
                     + ", ".join(power))
    shown = decider.verdict != NA
    return Verdict(verdict, "; ".join(o.text for o in outcomes), decider.p if shown else math.nan,
                   min(o.n for o in outcomes), "; ".join(notes),
                   decider.name if shown and len(outcomes) > 1 else "")


def _censored(rows_by: dict[tuple, pd.DataFrame], column: str) -> list[str]:
    if column not in ("E_t", "J_avg_t"):
        return []
    out = []
    for (agent, _, omega), rows in rows_by.items():
        c = int(rows.censored.sum())
        if c:
            out.append(f"{_short(agent, omega)}: {c}/{len(rows)} sessions censored (no E_t within E episodes), "
                       "left out of the test")
    return out


def _missing_values(rows_by: dict[tuple, pd.DataFrame], column: str, why: str) -> list[str]:
    out = []
    for (agent, _, omega), rows in rows_by.items():
        k = int(rows[column].isna().sum())
        if k:
            out.append(f"{_short(agent, omega)}: {k}/{len(rows)} sessions without a value ({why})")
    return out


def _against_ql(inp: ClaimInputs, column: str, reward: str, who: list[tuple], expect: str,
                missing_why: str = "no value stored") -> Verdict:
    """Each set-up in who = [(agent, omega)] against QL with the same reward, on one metric."""
    wanted = [("ql", reward, None)] + [(a, reward, o) for a, o in who]
    rows = _need(inp, wanted)
    base = rows[("ql", reward, None)]
    y = _values(base, column)
    outcomes = [_welch_outcome(_short(a, o), _values(rows[(a, reward, o)], column), y, expect,
                               censored=(int(rows[(a, reward, o)].censored.sum()), int(base.censored.sum()))
                               if column == "E_t" else None, decision=_decided(inp, rows[(a, reward, o)], base, column))
                for a, o in who]
    notes = _censored(rows, column) if column in ("E_t", "J_avg_t") else _missing_values(rows, column, missing_why)
    return _combine(outcomes, notes)


WELCH = "Welch's t-test (unequal variances), two-sided, p < 0.05"
E_T_NOTE = (" on per-session E_t (censored sessions left out; when the set-up and QL have different numbers of "
            "them, a result that leaving them out could have produced is n/a)")
LOWEST_TEST = ("ranking of the means over sessions whose greedy policy reaches the goal (descriptive, no test): the "
               "named set-up's Welch p against the runner-up (or, when it is not first, against the first) is in "
               "the note")
PAIRED = ("paired t-test over sessions (scipy.stats.ttest_rel, two-sided, p < 0.05) of each session's mean "
          "e_g / x_max over the perturbed set-ups that reach the goal against its nominal e_g / x_max "
          "(sessions without both left out)")
TESTS = {
    "welch": Test("Welch", WELCH + " (scipy.stats.ttest_ind, equal_var=False) of the set-up's per-session values "
                  "against QL's; sessions without a value are left out. For a claim over several set-ups, each is "
                  "compared with QL and the p shown is the deciding one's: the first that fails, else the weakest "
                  "that holds"),
    "welch_e_t": Test("Welch on E_t", WELCH + E_T_NOTE),
    "signed_rank": Test("signed-rank", "Wilcoxon signed-rank test over sessions (scipy.stats.wilcoxon, two-sided, "
                        f"p < 0.05); n/a with fewer than {MIN_SIGNED_RANK} sessions with a change (it cannot reach "
                        "p < 0.05)"),
    "ranking": Test("ranking", "ranking of means over sessions (descriptive, no test); ties (means within a relative "
                    "1e-9) share a rank"),
    "lowest": Test("lowest mean", LOWEST_TEST),
    "paired_t": Test("paired t", PAIRED),
    "rollout": Test("rollout", "a deterministic greedy rollout (no exploration, no learning): no statistics"),
}
OTHER_OMEGAS = tuple(o for o in PAPER_OMEGAS if o != 0.05)
ALL_PCTQL = [("pctql", o) for o in PAPER_OMEGAS]


# ---- learning, distance reward -------------------------------------------------------------------
@claim("distance.E_t.ctql", "Sec. 7 (distance reward), Fig. 3(a)",
       "With the distance reward, CTQL reaches the terminal episode E_t sooner than QL, by a statistically "
       "significant margin.",
       "mean ± sd of E_t over sessions, CTQL and QL", "welch_e_t", "holds when significant and CTQL lower")
@_na
def distance_et_ctql(inp: ClaimInputs) -> Verdict:
    return _against_ql(inp, "E_t", "distance", [("ctql", None)], "lower")


@claim("distance.E_t.pctql_0.05", "Sec. 7 (distance reward), Fig. 3(a)",
       "With the distance reward, pCTQL with ω = 0.05 reaches E_t sooner than QL, by a statistically "
       "significant margin.",
       "mean ± sd of E_t over sessions, pCTQL ω=0.05 and QL",
       "welch_e_t", "holds when significant and pCTQL lower")
@_na
def distance_et_pctql_005(inp: ClaimInputs) -> Verdict:
    return _against_ql(inp, "E_t", "distance", [("pctql", 0.05)], "lower")


@claim("distance.E_t.pctql_other", "Sec. 7 (distance reward), Fig. 3(a)",
       "With the distance reward, pCTQL with the other ω (0.001, 0.005, 0.01, 0.1) is on par with QL in E_t.",
       "mean ± sd of E_t over sessions, each of those pCTQL and QL",
       "welch_e_t", "holds when no comparison is significant (sessions needed for 80% power in the note)")
@_na
def distance_et_pctql_other(inp: ClaimInputs) -> Verdict:
    return _against_ql(inp, "E_t", "distance", [("pctql", o) for o in OTHER_OMEGAS], "par")


@claim("distance.J_avg.ctql", "Sec. 7 (distance reward), Fig. 2(a), Fig. 3(b)",
       "With the distance reward, CTQL earns a higher average reward J_avg than QL.",
       "mean ± sd of J_avg over sessions, CTQL and QL", "welch", "holds when significant and CTQL higher")
@_na
def distance_javg_ctql(inp: ClaimInputs) -> Verdict:
    return _against_ql(inp, "J_avg", "distance", [("ctql", None)], "higher")


@claim("distance.J_avg.pctql", "Sec. 7 (distance reward), Fig. 2(a), Fig. 3(b)",
       "With the distance reward, pCTQL earns a higher average reward J_avg than QL.",
       "mean ± sd of J_avg over sessions, pCTQL with each ω in {0.001, 0.005, 0.01, 0.05, 0.1} and QL",
       "welch", "holds when every ω is significantly higher")
@_na
def distance_javg_pctql(inp: ClaimInputs) -> Verdict:
    return _against_ql(inp, "J_avg", "distance", ALL_PCTQL, "higher")


def _first_last(ep: pd.DataFrame, share: float = TREND_SHARE) -> tuple[np.ndarray, np.ndarray]:
    """Per session: mean tutor share over the first and over the last ceil(share * E) episodes."""
    first, last = [], []
    for _, e in ep.groupby("session", sort=True):
        t = e.sort_values("episode").tutor_fraction.to_numpy(dtype=float)
        w = max(1, math.ceil(share * len(t)))
        first.append(t[:w].mean())
        last.append(t[-w:].mean())
    return np.array(first), np.array(last)


@claim("distance.tutor_share.ctql", "Sec. 7 (distance reward), Fig. 2(b)",
       "With the distance reward, CTQL uses the control tutor most at the beginning of learning and "
       "progressively less as episodes go by.",
       "per session, the mean share of steps that used the tutor in the first and in the last 10% of the episodes",
       "signed_rank", "of first minus last; holds when p < 0.05 and the median difference is positive")
@_na
def distance_tutor_share_ctql(inp: ClaimInputs) -> Verdict:
    rows = _rows(inp, "ctql", "distance")
    key = rows.key.iloc[0]
    ep = inp.episodes.get(key)
    if ep is None or not len(ep):
        raise Missing("needs the episodes table of CTQL (distance)")
    first, last = _first_last(ep)
    r = stats.paired(first, last, test="wilcoxon")
    text = (f"tutor share first 10% {_ms(first)}, last 10% {_ms(last)}; median first − last "
            f"{_num(r.median_diff)}, p {stats.p_text(r.p)}")
    if r.reason:
        if r.reason.startswith("no difference"):
            never = not np.any(ep.tutor_fraction.to_numpy(dtype=float) > 0)
            return Verdict(FAILS, text, r.p, r.n, "the tutor never acted in any episode: CTQL's rule chose the RL "
                           "policy at every step, so CTQL learned as QL" if never
                           else "the share is the same at the start and at the end of every session")
        return Verdict(NA, text, r.p, r.n, r.reason)
    if r.n < MIN_SIGNED_RANK:
        return Verdict(NA, text, r.p, r.n, f"only {r.n} sessions with a change: the signed-rank test cannot reach "
                       f"p < 0.05 with fewer than {MIN_SIGNED_RANK}")
    note = ""
    ok = r.p < stats.ALPHA and r.median_diff > 0
    if r.p < stats.ALPHA and r.median_diff <= 0:
        note = "significant, but the share rises"
    return Verdict(HOLDS if ok else FAILS, text, r.p, r.n, note)


LEARNING = (("E_t", "lower"), ("J_avg", "higher"), ("J_avg_t", "higher"))
TIE = 1e-9  # relative: means closer than this are equal (a tie), so that rounding never decides a ranking


def _close(x: float, y: float) -> bool:
    return abs(x - y) <= TIE * max(abs(x), abs(y))


def _rank(means: dict, better: str) -> dict:
    """Competition ranks (1 = best; ties share the best rank); a NaN mean ranks after every number."""
    finite = {k: v for k, v in means.items() if not math.isnan(v)}
    beats = (lambda o, v: o < v) if better == "lower" else (lambda o, v: o > v)
    return {k: (1 + len(finite) if math.isnan(v) else
                1 + sum(1 for o in finite.values() if beats(o, v) and not _close(o, v)))
            for k, v in means.items()}


def _mean(rows: pd.DataFrame, column: str) -> float:
    x = stats.clean(rows[column])
    return float(x.mean()) if len(x) else math.nan


@claim("distance.best_omega", "Sec. 7 (distance reward), Fig. 2",
       "With the distance reward, ω = 0.01 gives pCTQL its best performance overall.",
       "rank of each pCTQL ω in {0.001, 0.005, 0.01, 0.05, 0.1} by mean E_t (lower better), mean J_avg and mean "
       "J_avg,t (higher better); the mean of the three ranks",
       "ranking", "holds when ω = 0.01 has the best (smallest) mean rank, ties included")
@_na
def distance_best_omega(inp: ClaimInputs) -> Verdict:
    rows = _need(inp, [("pctql", "distance", o) for o in PAPER_OMEGAS])
    means = {column: {o: _mean(rows[("pctql", "distance", o)], column) for o in PAPER_OMEGAS} for column, _ in LEARNING}
    empty = [column for column, m in means.items() if all(math.isnan(v) for v in m.values())]
    if empty:  # every ω would tie in it: a ranking by the other metrics alone is not the claim's
        return Verdict(NA, "", math.nan, 0, f"{', '.join(empty)}: no value in any session of any ω (every session "
                       "censored): nothing to rank")
    ranks = pd.DataFrame({column: _rank(means[column], better) for column, better in LEARNING})
    mean_rank = ranks.mean(axis=1)
    best = mean_rank.min()
    winners = [o for o in PAPER_OMEGAS if _close(mean_rank[o], best)]
    text = "mean rank " + ", ".join(f"ω={o:g} {mean_rank[o]:.2f}" for o in PAPER_OMEGAS)
    first_in = [c for c in ranks.columns if ranks.loc[0.01, c] == 1]
    notes = [f"ω=0.01 is first in {', '.join(first_in) if first_in else 'no metric'}"]
    if len(winners) > 1 and 0.01 in winners:
        notes.append("tied with " + ", ".join(f"ω={o:g}" for o in winners if o != 0.01))
    notes += _censored(rows, "E_t")
    n = min(int(r.E_t.notna().sum()) for r in rows.values())
    return Verdict(HOLDS if 0.01 in winners else FAILS, text, math.nan, n, "; ".join(notes))


# ---- learning, gym reward ------------------------------------------------------------------------
@claim("gym.E_t.pctql_0.01", "Sec. 7 (gym reward), Fig. 3(d)",
       "With the gym reward, pCTQL with ω = 0.01 is comparable to QL in learning time E_t.",
       "mean ± sd of E_t over sessions, pCTQL ω=0.01 and QL",
       "welch_e_t", "holds when not significant (sessions needed for 80% power in the note)")
@_na
def gym_et_pctql(inp: ClaimInputs) -> Verdict:
    return _against_ql(inp, "E_t", "gym", [("pctql", 0.01)], "par")


@claim("gym.J_avg.pctql_0.01", "Sec. 7 (gym reward), Fig. 3(e)",
       "With the gym reward, pCTQL with ω = 0.01 earns a larger average reward J_avg than QL.",
       "mean ± sd of J_avg over sessions, pCTQL ω=0.01 and QL", "welch",
       "holds when significant and pCTQL higher")
@_na
def gym_javg_pctql(inp: ClaimInputs) -> Verdict:
    return _against_ql(inp, "J_avg", "gym", [("pctql", 0.01)], "higher")


@claim("gym.J_avg_t.pctql_0.01", "Sec. 7 (gym reward), Fig. 3(f)",
       "With the gym reward, pCTQL with ω = 0.01 earns a larger average reward after the terminal episode, "
       "J_avg,t, than QL.",
       "mean ± sd of J_avg,t over sessions, pCTQL ω=0.01 and QL",
       "welch", "on sessions with an E_t; holds when significant and pCTQL higher")
@_na
def gym_javgt_pctql(inp: ClaimInputs) -> Verdict:
    return _against_ql(inp, "J_avg_t", "gym", [("pctql", 0.01)], "higher")


# ---- control, nominal ----------------------------------------------------------------------------
NO_GOAL = "the greedy policy does not reach the goal"


@claim("distance.k_g.nominal", "Sec. 8 (nominal conditions), Fig. 4(a)",
       "With the distance reward, the settling times k_g of CTQL and pCTQL do not differ significantly from QL's.",
       "mean ± sd of the nominal k_g over sessions, CTQL, pCTQL with each ω and QL",
       "welch", "on sessions whose greedy policy reaches the goal; holds when no comparison is significant")
@_na
def distance_kg(inp: ClaimInputs) -> Verdict:
    return _against_ql(inp, "k_g", "distance", [("ctql", None)] + ALL_PCTQL, "par", NO_GOAL)


@claim("gym.k_g.nominal", "Sec. 8 (nominal conditions), Fig. 4(c)",
       "With the gym reward, the settling times k_g of pCTQL do not differ significantly from QL's.",
       "mean ± sd of the nominal k_g over sessions, pCTQL with each ω and QL",
       "welch", "on sessions whose greedy policy reaches the goal; holds when no comparison is significant")
@_na
def gym_kg(inp: ClaimInputs) -> Verdict:
    return _against_ql(inp, "k_g", "gym", ALL_PCTQL, "par", NO_GOAL)


def _lowest(inp: ClaimInputs, reward: str, column: str, who: list[tuple], expected: tuple) -> Verdict:
    """Is `expected` = (agent, omega) the set-up of `who` with the lowest mean `column`?"""
    wanted = [(a, reward, o) for a, o in who]
    rows = _need(inp, wanted)
    means = {w: _mean(rows[w], column) for w in wanted}
    ranked = sorted(wanted, key=lambda w: (math.isnan(means[w]), means[w]))
    target = (expected[0], reward, expected[1])
    name = _short(expected[0], expected[1])
    label = "e_g / x_max" if column == "e_g" else column
    text = f"mean {label}, lowest first: " + ", ".join(f"{_short(a, o)} {_num(means[(a, r, o)])}"
                                                     for a, r, o in ranked)
    if math.isnan(means[target]):
        return Verdict(NA, text, math.nan, 0, f"{name}: no session with a value ({NO_GOAL})")
    holds = _rank(means, "lower")[target] == 1
    # the closest rival: the runner-up when the named set-up is first, else the first
    rival = next(w for w in ranked if w != target) if holds else ranked[0]
    p, why = stats.welch(_values(rows[target], column), _values(rows[rival], column))
    notes = [f"{name} vs {'the runner-up' if holds else 'the lowest'}, {_short(rival[0], rival[2])}: Welch p "
             + stats.p_text(p) + (f" ({why})" if why else "")]
    tied = [w for w in wanted if w != target and not math.isnan(means[w]) and _close(means[w], means[target])]
    if tied:
        notes.append("tied with " + ", ".join(_short(a, o) for a, _, o in tied))
    notes += _missing_values(rows, column, NO_GOAL)
    n = min(int(r[column].notna().sum()) for r in rows.values())
    return Verdict(HOLDS if holds else FAILS, text, math.nan, n, "; ".join(notes))


@claim("distance.e_g.lowest", "Sec. 8 (nominal conditions), Fig. 4(b)",
       "With the distance reward, CTQL achieves the lowest steady-state error e_g.",
       "mean nominal e_g (e_g / x_max) over sessions, QL, CTQL and pCTQL with each ω", "lowest",
       "holds when CTQL's mean is the lowest, ties included")
@_na
def distance_eg_lowest(inp: ClaimInputs) -> Verdict:
    return _lowest(inp, "distance", "e_g", [("ql", None), ("ctql", None)] + ALL_PCTQL, ("ctql", None))


@claim("gym.e_g.lowest", "Sec. 8 (nominal conditions), Fig. 4(d)",
       "With the gym reward, pCTQL with ω = 0.01 achieves the lowest steady-state error e_g.",
       "mean nominal e_g (e_g / x_max) over sessions, QL and pCTQL with each ω", "lowest",
       "holds when pCTQL ω=0.01's mean is the lowest, ties included")
@_na
def gym_eg_lowest(inp: ClaimInputs) -> Verdict:
    return _lowest(inp, "gym", "e_g", [("ql", None)] + ALL_PCTQL, ("pctql", 0.01))


# ---- control under perturbation ------------------------------------------------------------------
NO_ROB = "no robustness set-up reaches the goal"


def _need_robustness(rows_by: dict[tuple, pd.DataFrame]) -> None:
    absent = [_short(a, o) for (a, _, o), r in rows_by.items() if r.rob_goal.isna().all()]
    if absent:
        raise Missing(f"needs the robustness evaluation (robustness.setups > 0) of {', '.join(absent)}")


@claim("distance.rob_k_g", "Sec. 8 (perturbed conditions; results not shown in the paper)",
       "With the distance reward, the settling times over the 1000 perturbed set-ups are similar for all the "
       "algorithms.",
       "per session, the mean k_g over the perturbed set-ups that reach the goal; mean ± sd over sessions, "
       "CTQL, pCTQL with each ω and QL",
       "welch", "holds when no set-up differs significantly from QL")
@_na
def distance_rob_kg(inp: ClaimInputs) -> Verdict:
    who = [("ctql", None)] + ALL_PCTQL
    _need_robustness(_need(inp, [("ql", "distance", None)] + [(a, "distance", o) for a, o in who]))
    return _against_ql(inp, "rob_k_g", "distance", who, "par", NO_ROB)


@claim("gym.rob_k_g", "Sec. 8 (perturbed conditions; results not shown in the paper)",
       "With the gym reward, the settling times over the 1000 perturbed set-ups are similar for all the algorithms.",
       "per session, the mean k_g over the perturbed set-ups that reach the goal; mean ± sd over sessions, "
       "pCTQL with each ω and QL",
       "welch", "holds when no set-up differs significantly from QL")
@_na
def gym_rob_kg(inp: ClaimInputs) -> Verdict:
    _need_robustness(_need(inp, [("ql", "gym", None)] + [(a, "gym", o) for a, o in ALL_PCTQL]))
    return _against_ql(inp, "rob_k_g", "gym", ALL_PCTQL, "par", NO_ROB)


def _paired_outcome(name: str, rows: pd.DataFrame, expect: str) -> Outcome:
    """rob_e_g against e_g of the same sessions: expect 'par' (no significant change) or 'higher'."""
    r = stats.paired(_values(rows, "rob_e_g"), _values(rows, "e_g"), test="t")
    text = f"{name} perturbed − nominal {_num(r.mean_diff)} (mean over {r.n} sessions), p {stats.p_text(r.p)}"
    if r.reason:
        return Outcome(NA, text, r.p, r.n, f"{name}: {r.reason}", name=name)
    significant = r.p < stats.ALPHA
    if expect == "par":
        return Outcome(FAILS if significant else HOLDS, text, r.p, r.n, "", name=name)
    ok = significant and r.mean_diff > 0
    note = f"{name}: significant, but smaller under perturbation" if significant and not ok else ""
    return Outcome(HOLDS if ok else FAILS, text, r.p, r.n, note, name=name)


@claim("distance.rob_e_g.centred", "Sec. 8 (perturbed conditions; results not shown in the paper)",
       "With the distance reward, every algorithm's steady-state error under perturbation stays centred on the "
       "one it obtains under nominal conditions.",
       "per session, perturbed minus nominal e_g / x_max; its mean over sessions, for QL, CTQL and pCTQL with "
       "each ω", "paired_t", "holds when no algorithm's difference is significant")
@_na
def distance_rob_eg(inp: ClaimInputs) -> Verdict:
    who = [("ql", None), ("ctql", None)] + ALL_PCTQL
    rows = _need(inp, [(a, "distance", o) for a, o in who])
    _need_robustness(rows)
    return _combine([_paired_outcome(_short(a, o), rows[(a, "distance", o)], "par") for a, o in who])


@claim("gym.rob_e_g.pctql_larger", "Sec. 8 (perturbed conditions; results not shown in the paper)",
       "With the gym reward, pCTQL's steady-state error is larger under perturbation than under nominal "
       "conditions, whereas QL's keeps the same mean.",
       "per session, perturbed minus nominal e_g / x_max; its mean over sessions, for QL and pCTQL with each ω",
       "paired_t", "holds when every pCTQL's difference is significant and positive and QL's is not significant")
@_na
def gym_rob_eg(inp: ClaimInputs) -> Verdict:
    rows = _need(inp, [("ql", "gym", None)] + [(a, "gym", o) for a, o in ALL_PCTQL])
    _need_robustness(rows)
    outcomes = [_paired_outcome("QL", rows[("ql", "gym", None)], "par")]
    outcomes += [_paired_outcome(_short(a, o), rows[(a, "gym", o)], "higher") for a, o in ALL_PCTQL]
    return _combine(outcomes)


# ---- the tutor alone -----------------------------------------------------------------------------
@dataclass(frozen=True)
class TutorRollout:
    """norms: ||x_k|| (theta wrapped) for k = 0 ... steps; k_g: the settling step (None: goal not reached)."""

    norms: np.ndarray
    torques: np.ndarray
    k_g: int | None
    eta: float

    @property
    def goal(self) -> bool:
        return self.k_g is not None


def tutor_rollout(plant: Pendulum, k, actions=None, x0=(math.pi, 0.0), steps: int = ROLLOUT_STEPS,
                  n_minus: int = ROLLOUT_N_MINUS, eta_fraction: float = ROLLOUT_ETA_FRACTION) -> TutorRollout:
    """The tutor policy alone, greedy (no exploration, eps_c = 0), in plain Python: at each step the grid
    torque nearest to v(x) = -K x on the wrapped state (ties to the lower torque), for `steps` steps from
    x0 on `plant`; the goal is the paper's: ||x_k|| <= eta_fraction * x_max for all k >= some k_bar <= n_minus."""
    actions = Grid.paper().actions if actions is None else np.asarray(actions, dtype=float)
    theta, theta_dot = float(x0[0]), float(x0[1])
    th = wrap_angle(theta)
    norms, torques = [math.hypot(th, theta_dot)], []
    for _ in range(steps):
        u = float(actions[nearest_index(actions, -(k[0] * th + k[1] * theta_dot))])
        theta, theta_dot = plant.step(theta, theta_dot, u)
        th = wrap_angle(theta)
        norms.append(math.hypot(th, theta_dot))
        torques.append(u)
    eta = eta_fraction * plant.x_max
    norms = np.array(norms)
    return TutorRollout(norms, np.array(torques), settling_step(norms, eta, n_minus), eta)


@claim("tutor.no_swing_up", "Sec. 6.1 (feedback control law); Sec. 2",
       "The linear feedback tutor used on its own cannot swing the pendulum up from its downward position "
       "[π, 0].",
       "a greedy rollout of the tutor alone (the grid torque nearest to −Kx, no exploration) of the paper's 400 "
       "steps from [π, 0] on the set-ups' plant, whatever the store's N and n_minus (the page's table of the tutor "
       "alone uses the store's): its settling step k_g and its smallest ||x_k|| after step 300",
       "rollout", "holds when the goal condition (||x_k|| <= 0.05 x_max for every k from some k_bar <= 300 on) is "
       "not met")
def tutor_no_swing_up(inp: ClaimInputs) -> Verdict:
    if inp.plant is None or inp.tutor_k is None:
        why = [inp.problems[p] for p in ("plant", "tutor") if p in inp.problems] or [
            Missing("needs the plant and the tutor gain K of the set-ups")]
        # as _need: running one is the first step; a tutor of another kind is no set-up to add
        kind = next((k for k in (ABSENT, OTHER) if any(w.kind == k for w in why)), SEVERAL)
        return Verdict(NA, note="; ".join(map(str, why)), missing=kind)
    inp.read.update(inp.tutored)  # their tutor, on their plant
    r = tutor_rollout(inp.plant, inp.tutor_k, inp.actions)
    tail = float(r.norms[ROLLOUT_N_MINUS:].min())
    # the paper's horizon, whatever the store's N and n_minus (the page's "tutor alone" table uses the store's)
    text = (f"K = [{inp.tutor_k[0]:.4g}, {inp.tutor_k[1]:.4g}], integrator {inp.plant.integrator}, the paper's "
            f"{ROLLOUT_STEPS} steps: " + (f"settles at k_g = {r.k_g}" if r.goal else "goal not reached")
            + f"; min ||x_k|| for k >= {ROLLOUT_N_MINUS}: {_num(tail)} (eta {_num(r.eta)})")
    return Verdict(FAILS if r.goal else HOLDS, text, math.nan, 1,
                   "the tutor alone swings the pendulum up" if r.goal else "")


# ---- paired robustness comparisons (for the full statistics) --------------------------------------
def robustness_pairs(control_a: pd.DataFrame, control_b: pd.DataFrame, column: str = "k_g",
                     by: str = "setup") -> tuple[np.ndarray, np.ndarray]:
    """Aligned values of two set-ups' robustness rollouts, for ``stats.paired``: the design (and each
    session's random stream) is shared, so design row i (by="setup") or session s (by="session") of one
    set-up faces the same of the other. Each value is the mean of `column` ('k_g' or 'e_g_over_xmax') over
    the rollouts of that row / session that reach the goal (NaN when none does: stats.paired drops it)."""
    assert by in ("setup", "session"), by
    means = []
    for ctl in (control_a, control_b):
        rob = ctl[ctl.setup != "nominal"]
        reached = rob[rob.goal.astype(bool)]
        index = sorted(set(rob[by]), key=lambda v: int(v))
        means.append(reached.groupby(by)[column].mean().reindex(index))
    a, b = means
    common = sorted(set(a.index) & set(b.index), key=lambda v: int(v))
    return a.reindex(common).to_numpy(dtype=float), b.reindex(common).to_numpy(dtype=float)
