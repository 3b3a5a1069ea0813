"""Per-session metrics and the comparison with QL: DataFrame in, DataFrame out.

A new metric is one entry of METRICS and one column of ``session_metrics``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .. import metrics, stats
from ..agents import NAMES
from ..labels import tutor_name
from .load import SetupData, plant_of


@dataclass(frozen=True)
class Metric:
    column: str
    label: str
    better: str  # "lower" or "higher"
    missing: str  # why a session has no value
    headline: bool = True  # shown in the summary table at the top
    unit: str = ""  # for axis labels


NO_ROB = "no robustness set-up reaches the goal"
METRICS = [
    Metric("E_t", "E_t", "lower", "censored: the goal never held 31 episodes in a row", unit="episode"),
    Metric("J_avg", "J_avg", "higher", "", unit="reward per episode"),
    Metric("J_avg_t", "J_avg,t", "higher", "no E_t (censored)", unit="reward per episode"),
    Metric("k_g", "k_g nominal", "lower", "greedy policy does not reach the goal", unit="steps"),
    Metric("e_g", "e_g / x_max nominal", "lower", "greedy policy does not reach the goal", unit="fraction of x_max"),
    Metric("rob_goal", "robustness: share of set-ups reaching the goal", "higher", "", unit="share"),
    Metric("rob_k_g", "robustness: mean k_g", "lower", NO_ROB, unit="steps"),
    Metric("rob_e_g", "robustness: mean e_g / x_max", "lower", NO_ROB, unit="fraction of x_max"),
    Metric("rob_k_g_sd", "robustness: sd of k_g across set-ups", "lower", "fewer than 2 robustness set-ups "
           "reach the goal", headline=False, unit="steps"),
    Metric("rob_e_g_sd", "robustness: sd of e_g / x_max across set-ups", "lower", "fewer than 2 robustness "
           "set-ups reach the goal", headline=False, unit="fraction of x_max"),
]
METRIC = {m.column: m for m in METRICS}


def session_metrics(sd: SetupData) -> pd.DataFrame:
    rows = []
    ctl = sd.control
    for s, ep in sd.episodes.groupby("session", sort=True):
        lm = metrics.learning_metrics(ep["J"].to_numpy(), ep["goal"].to_numpy())
        c = ctl[ctl.session == s]
        nominal = c[c.setup == "nominal"].iloc[0]
        rob = c[c.setup != "nominal"]
        reached = rob[rob.goal]
        rows.append({
            "key": sd.key, "label": sd.label, "agent": sd.meta["agent"], "reward": sd.reward,
            "omega": sd.meta.get("omega"), "session": int(s), "J_avg": lm["J_avg"], "E_t": lm["E_t"],
            "censored": lm["censored"], "J_avg_t": lm["J_avg_t"],
            "k_g": float(nominal.k_g) if nominal.goal else math.nan,
            "e_g": float(nominal.e_g_over_xmax) if nominal.goal else math.nan,
            "rob_goal": float(rob.goal.mean()) if len(rob) else math.nan,
            "rob_k_g": float(reached.k_g.mean()) if len(reached) else math.nan,
            "rob_e_g": float(reached.e_g_over_xmax.mean()) if len(reached) else math.nan,
            "rob_k_g_sd": float(reached.k_g.std(ddof=1)) if len(reached) > 1 else math.nan,
            "rob_e_g_sd": float(reached.e_g_over_xmax.std(ddof=1)) if len(reached) > 1 else math.nan,
        })
    return pd.DataFrame(rows)


def learner_of(sd: SetupData) -> str:
    return sd.meta["identity"].get("learner", "q")


def baseline_name(sd: SetupData) -> str:
    """What a set-up is compared with: its learner without a tutor (QL, SARSA, Expected SARSA, DQN)."""
    return NAMES[learner_of(sd)][0]


def baseline_word(setups: list[SetupData]) -> str:
    """The baseline as a page names it: QL, or DQN, ... where every set-up has one learner, else a description."""
    names = {baseline_name(sd) for sd in setups}
    return names.pop() if len(names) == 1 else "the untutored baseline"


def baseline_of(sd: SetupData, setups: list[SetupData]) -> SetupData | None:
    for other in setups:
        if other.meta["agent"] == "ql" and other.reward == sd.reward and other.comparable == sd.comparable:
            return other
    return None


ROW_COLUMNS = {"rob_goal": "goal", "rob_k_g": "k_g", "rob_e_g": "e_g_over_xmax"}


def _per_row(sd: SetupData, column: str) -> pd.Series:
    """A robustness metric per design row, averaged over sessions (goal as a share; k_g, e_g where reached)."""
    c = sd.control[sd.control.setup != "nominal"]
    values = c[column].astype(float) if column == "goal" else c[column].where(c.goal).astype(float)
    return values.groupby(c.setup).mean()


def _beside_welch(m, x, y, p, sd: SetupData, base: SetupData) -> dict:
    """The sharper statistics beside the paper's rule: sessions a Welch test would need for 80% power at the
    observed effect (when not significant), the probability of improvement over QL with its stratified
    bootstrap interval, and paired tests where the comparison is paired (robustness metrics: session i of
    both faces the same design, and design row j is the same start and plant)."""
    out = {}
    if not (p < stats.ALPHA):
        out["n_for_power"] = stats.welch_power_n(x, y)[0]
    better, worse = (x, y) if m.better == "higher" else (y, x)
    out["p_improvement"] = stats.probability_of_improvement(better, worse)
    lo, hi, _ = stats.bootstrap_interval(stats.probability_of_improvement, better, worse, n_resamples=2000,
                                         vectorized=True)
    out["poi_low"], out["poi_high"] = lo, hi
    if m.column.startswith("rob_"):
        out["p_paired"] = stats.paired(x, y).p
        if m.column in ROW_COLUMNS:
            a, b = _per_row(sd, ROW_COLUMNS[m.column]), _per_row(base, ROW_COLUMNS[m.column])
            a, b = a.align(b, join="inner")
            out["p_paired_rows"] = stats.paired(a.to_numpy(), b.to_numpy()).p
    return out


def summarise(setups: list[SetupData], per_session: pd.DataFrame) -> pd.DataFrame:
    """One row per (set-up, metric): mean, sd, 95% bootstrap CI, Welch p against QL, Holm p, Hedges' g."""
    rows = []
    has_rob = any(sd.meta.get("robustness_setups", 0) > 0 for sd in setups)
    for sd in setups:
        mine = per_session[per_session.key == sd.key]
        base = baseline_of(sd, setups)
        theirs = per_session[per_session.key == base.key] if base is not None else None
        for m in METRICS:
            if m.column.startswith("rob_") and not has_rob:
                continue
            x = mine[m.column].to_numpy(dtype=float)
            mean, sd_ = stats.mean_sd(x)
            lo, hi = stats.bootstrap_ci(x)
            n_value, n = int((~np.isnan(x)).sum()), len(x)
            notes = []
            if n_value < n and m.missing:
                notes.append(f"{n - n_value}/{n} sessions without a value ({m.missing})")
            if n == 1:
                notes.append("single session: no variance")
            p, g = math.nan, math.nan
            extra = {"n_for_power": math.nan, "p_improvement": math.nan, "poi_low": math.nan, "poi_high": math.nan,
                     "p_paired": math.nan, "p_paired_rows": math.nan}
            iqm_lo, iqm_hi, _ = stats.bootstrap_interval(stats.iqm, x, n_resamples=2000, vectorized=True)
            if sd.meta["agent"] == "ql" and base is sd:
                comparison = "baseline"
            elif base is None:
                comparison = f"no {baseline_name(sd)} baseline with this reward and otherwise the same configuration"
            else:
                y = theirs[m.column].to_numpy(dtype=float)
                p, why = stats.welch(x, y)
                g = stats.hedges_g(x, y)
                comparison = why or ""
                extra.update(_beside_welch(m, x, y, p, sd, base))
            rows.append({"key": sd.key, "label": sd.label, "reward": sd.reward, "metric": m.column,
                         "metric_label": m.label, "n": n, "n_value": n_value, "mean": mean, "sd": sd_,
                         "ci_low": lo, "ci_high": hi, "p_welch": p, "hedges_g": g, "comparison": comparison,
                         "iqm": stats.iqm(x), "iqm_low": iqm_lo, "iqm_high": iqm_hi, **extra,
                         "note": "; ".join(notes)})
    out = pd.DataFrame(rows)
    out["p_holm"] = np.nan
    for _, idx in out.groupby("metric").groups.items():
        out.loc[idx, "p_holm"] = stats.holm(out.loc[idx, "p_welch"].to_numpy())
    out["significant"] = out["p_welch"] < stats.ALPHA
    return out


def tutor_description(sd: SetupData) -> str:
    t = sd.meta["identity"].get("tutor") or {}
    kind = t.get("kind", "linear")
    text = f"{kind}, K = [{', '.join(f'{v:.3g}' for v in t.get('k', []))}]"
    if kind != "linear":
        text += f", switch {t.get('switch_angle'):g} rad"
    if kind == "energy":
        plant = sd.meta["identity"]["plant"]
        wrong = [f"{n} = {b:g}" for n, b in zip("mlg", t.get("model", [])) if b != plant[n]]
        text += f", pumping {'bang-bang' if not t.get('pump_gain') else 'gain ' + format(t['pump_gain'], 'g')}"
        text += f", believes {', '.join(wrong)}" if wrong else ""
    # one form in every row: the conf/tutor option that sets it, or "custom" (a tutor overridden or of one's own)
    return f"{tutor_name(sd) or 'custom'} ({text})"


def tutor_competence(setups: list[SetupData]) -> pd.DataFrame:
    """Per tutored set-up: how often the tutor alone reaches the goal (nominal start; all rows: nominal and
    the robustness design) and its k_g, e_g from the nominal start."""
    rows = []
    for sd in setups:
        if sd.tutor is None or sd.meta["agent"] == "ql":
            continue
        t = sd.tutor
        nominal = t[t.setup == "nominal"].iloc[0]
        rows.append({"key": sd.key, "label": sd.label, "reward": sd.reward, "integrator": sd.meta["integrator"],
                     "tutor": tutor_description(sd), "nominal_goal": bool(nominal.goal),
                     "competence": float(t.goal.mean()), "rows": len(t),
                     "k_g": float(nominal.k_g) if nominal.goal else math.nan,
                     "e_g": float(nominal.e_g_over_xmax) if nominal.goal else math.nan})
    if not rows:
        return pd.DataFrame(rows)
    # by tutor, then integrator and reward (a tutor study reads tutor by tutor); the set-ups' order within
    return pd.DataFrame(rows).sort_values(["tutor", "integrator", "reward"], kind="stable", ignore_index=True)


def tutor_effects(setups: list[SetupData], per_session: pd.DataFrame, competence: pd.DataFrame,
                  columns=("E_t", "J_avg")) -> pd.DataFrame:
    """Set-up minus its QL baseline (named by its label and key) in each metric (mean difference over sessions, 95%
    stratified bootstrap interval), beside the tutor's competence: the table behind the tutor-study figure."""
    rows = []
    by_key = {sd.key: sd for sd in setups}
    for c in competence.itertuples():
        sd = by_key[c.key]
        base = baseline_of(sd, setups)
        if base is None:
            continue
        mine, theirs = per_session[per_session.key == sd.key], per_session[per_session.key == base.key]
        for col in columns:
            x, y = mine[col].to_numpy(float), theirs[col].to_numpy(float)
            xc, yc = stats.clean(x), stats.clean(y)
            diff = float(xc.mean() - yc.mean()) if len(xc) and len(yc) else math.nan
            lo, hi, why = stats.bootstrap_interval(lambda a, b, axis=-1: a.mean(axis=axis) - b.mean(axis=axis),
                                                   x, y, n_resamples=2000, vectorized=True)
            short = [who for who, values in ((sd.label, xc), (base.label, yc)) if len(values) < 2]
            if short:  # which set-up lacks the values, by its label (the interval's own words number its samples)
                why = f"fewer than 2 sessions with a value of {col}: {' and '.join(short)}"
            omega = sd.meta.get("omega")
            names = NAMES[learner_of(sd)]  # CTQL, CT-SARSA, CT-DQN, ...
            scheme = {"ctql": names[1], "pctql": f"{names[2]} ω={omega:g}" if omega is not None else names[2]}.get(
                sd.meta["agent"], sd.meta["agent"])
            rows.append({"key": sd.key, "label": sd.label, "baseline": base.label, "baseline_key": base.key,
                         "agent": sd.meta["agent"], "scheme": scheme,
                         "reward": sd.reward, "plant": plant_of(sd).name, "integrator": c.integrator, "tutor": c.tutor,
                         "competence": c.competence,
                         "nominal_goal": c.nominal_goal, "metric": col, "diff": diff, "ci_low": lo, "ci_high": hi,
                         "n": len(xc), "n_ql": len(yc), "censored": int(np.isnan(x).sum()),
                         "censored_ql": int(np.isnan(y).sum()), "note": why or ""})
    return pd.DataFrame(rows)
