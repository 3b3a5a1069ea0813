"""``python -m ctrl_exp.report``: the results store -> one self-contained statistical HTML report.

load (store -> set-ups) -> analysis (per-session metrics, comparisons with QL; DataFrames) -> figures
(frames -> PNG) -> html (the page, its tables, the index). The page's bytes depend on the store and the
code only: no build time, no absolute timestamps in the figures.
"""

from __future__ import annotations

import json
import logging
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from .. import CONF_DIR, hydra_compat, stats, store
from .. import claims as cl
from ..deviations import for_plants
from ..errors import ConfigError, check
from ..grid import Grid
from ..labels import from_paper, tutor_name
from ..metrics import GOAL_WINDOW
from ..sequential import DECISIONS
from ..spec import dotted
from . import exports
from . import figures as fg
from .analysis import METRICS, baseline_word, learner_of, session_metrics, summarise, tutor_competence, tutor_effects
from .html import atomic_write, check_dir, env, fmt, prepare_dir, write_index
from .load import SetupData, load, matches, patterns, plant_of

MAX_NAME = 200  # the page's temporary file adds ~20 characters; a file name may have 255

_fmt = fmt  # the name the tests and older callers use

# name (the report's figures option), caption, function of (shown set-ups for curves, all set-ups, summary,
# tutor effects); None: the figure does not apply. In the page's order.
FIGURES = [
    ("tutor_effects", "What the tutor changes: each tutored set-up minus its untutored baseline",
     lambda shown, s, summ, eff: fg.effects_forest(eff) if len(eff) else None),
    ("tutor_study", "Tutor study: what a tutor changes against how good it is alone",
     lambda shown, s, summ, eff: fg.tutor_study(eff) if len(eff) else None),
    ("curves", "Cumulative reward per episode J_e",
     lambda shown, s, summ, eff: fg.curves(shown, s, "J", "J_e [reward per episode]")),
    ("tutor_used", "Steps that used the control tutor",
     lambda shown, s, summ, eff: fg.curves(shown, s, "tutor_fraction", "tutor used [% of steps]", 100)),
    ("learning", "Learning metrics", lambda shown, s, summ, eff: fg.points(s, summ, ["E_t", "J_avg", "J_avg_t"])),
    ("control", "Control metrics, nominal set-up", lambda shown, s, summ, eff: fg.points(s, summ, ["k_g", "e_g"])),
    ("robustness", "Control metrics over the robustness set-ups", lambda shown, s, summ, eff: fg.robustness(s)),
    ("trajectories", "Nominal trajectories", lambda shown, s, summ, eff: fg.trajectories(s)),
]
FIGURE_NAMES = [f[0] for f in FIGURES]
FOLDED = {"trajectories"}  # a row per set-up: folded under its caption (a click shows it), the page stays short


def _norms(setups) -> list[dict]:
    """The goal's scales as the set-ups store them, one entry per distinct (plant, x_max, eta, n_minus, N): a store
    of both plants (or of several episode lengths) states each, never the first set-up's for all."""
    seen = {}
    for sd in setups:
        m = sd.meta
        entry = {"plant": plant_of(sd).name, "x_max": m["x_max"], "eta": m["eta"],
                 "n_minus": m["identity"]["n_minus"], "steps": m["steps"]}
        seen.setdefault(json.dumps(entry, sort_keys=True), entry)
    return list(seen.values())


def _plants(setups) -> list[str]:
    """The plants of the report, one line each, from the set-ups' identities."""
    lines = {}
    for sd in setups:
        plant = plant_of(sd)
        grid = Grid.of(plant, {n: np.asarray(v) for n, v in sd.meta["identity"]["grid"].items()})
        if learner_of(sd) == "dqn":  # a network of the continuous state: only the grid's actions are read
            text = (f"{plant.name}: {plant.describe()}; {len(grid.actions)} actions"
                    + (" (the default)" if np.array_equal(grid.actions, Grid.of(plant).actions) else " (custom)")
                    + ", the state unquantised (DQN)")
        else:
            text = (f"{plant.name}: {plant.describe()}; grid {' × '.join(map(str, grid.shape))}"
                    + (" (the default)" if grid.named() == Grid.of(plant).named() else " (custom)"))
        lines.setdefault(text, []).append(f"{sd.label} ({sd.reward})")
    if len(lines) == 1:
        return [next(iter(lines))]
    # which set-ups: by name when a few, else by count (the table above has each one's integrator and sizes)
    return [f"{text}: {', '.join(who)}" if len(who) <= LISTED else f"{text} ({len(who)} set-ups)"
            for text, who in lines.items()]


LISTED = 4  # set-ups named after a plant line; more are counted


def _setup_rows(setups):
    """What was run, a row per set-up; an untutored set-up lists no tutor (its stored K is never read)."""
    rows = []
    for sd in setups:
        m = sd.meta
        tutored = m["agent"] != "ql"
        gains = "K = [" + ", ".join(f"{v:.4g}" for v in m["tutor_k"]) + "]"
        name = tutor_name(sd) if tutored else None
        rows.append({"label": sd.label, "reward": sd.reward, "key": sd.key, "sessions": m["sessions"],
                     "episodes": m["episodes"], "steps": m["steps"], "seed": m["seed"],
                     "integrator": m["integrator"],
                     "k": (f"{name} ({gains})" if name else gains) if tutored else "none (untutored)",
                     "beta": ("n/a (state rule)" if m["beta"] is None else fmt(m["beta"], 4)) if tutored else "",
                     "robustness": m["robustness_setups"]})
    return rows


def _probabilistic(setups) -> str:
    """The probabilistic scheme by the names of the page's learners: pCTQL, pCT-DQN, "pCTQL and pCT-DQN"."""
    from ..agents import NAMES
    names = [NAMES[learner][2] for learner in NAMES if learner in {learner_of(sd) for sd in setups}]
    return " and ".join(names)


def deviations(setups) -> list[str]:
    """The deviations block, its numbers taken from this report's runs."""
    # one design per plant and robustness settings (a store of both plants has both designs)
    plant = {sd.key: plant_of(sd) for sd in setups}
    plants = {p.name: p for p in plant.values()}
    rob = sorted({(plant[sd.key].name, json.dumps(sd.meta["identity"].get("robustness", {}), sort_keys=True))
                  for sd in setups})
    out = []
    for d in for_plants(set(plants), any(learner_of(sd) != "dqn" for sd in setups)):
        if d.startswith("Robustness:"):
            parts = []
            for name, r in ((n, json.loads(r)) for n, r in rob):
                which = f"the {name}: " if len(plants) > 1 else ""
                if r.get("setups", 0) == 0:
                    parts.append(f"{which}no robustness evaluation (robustness.setups = 0)")
                    continue
                plant = plants[name]
                lo, hi = plant.design_bounds(r["perturbation"])
                box = [f"{n} in [{a:.4g}, {b:.4g}]" for n, a, b in zip(plant.design_names, lo, hi)]
                parts.append(f"{which}{r['setups']} Latin-hypercube set-ups (seed {r['seed']}), one fixed design "
                             f"shared by every set-up and session; {', '.join(box)} ({', '.join(plant.perturbed)} "
                             f"within ±{100 * r['perturbation']:g}% of nominal)")
            d = "Robustness: " + "; ".join(parts) + "."
        out.append(d)
    if any(learner_of(sd) == "dqn" for sd in setups):
        out.append("DQN, CT-DQN, pCT-DQN (not in the paper; docs/dqn.md): an MLP Q-network over the plant's "
                   "observation with a replay buffer, a target network, the Huber loss and Adam; the exploration "
                   "decays linearly from learner.eps_start to agent.eps_rl; the paper's schemes and tutors as for "
                   "the tabular learners. A session's first axis is its episodes, each of N step slots (a cart-pole "
                   "episode that terminates idles to its end).")
    return out


def _sequential_rows(results_dir, setups) -> list[dict]:
    """The decisions a sessions=auto run recorded for this report's set-ups (store.read_sequential)."""
    rows = []
    for sd in setups:
        kept = store.read_sequential(results_dir, sd.key)
        if not kept:
            continue
        d = kept["design"]
        design = (f"batch {d['batch']}, maximum {d['maximum']}, alpha {d['alpha']:g}, futility for g = "
                  f"{d['effect']:g} at power {1 - d['beta']:g}")
        for metric, r in kept["metrics"].items():
            rows.append({"label": sd.label, "reward": sd.reward, "metric": metric,
                         "decision": DECISIONS.get(r["decision"], r["decision"]), "look": r["look"],
                         "looks": r["looks"], "sessions": r["sessions"],
                         "z": math.nan if r["z"] is None else r["z"], "efficacy_bound": r["efficacy_bound"],
                         "futility_bound": math.nan if r["futility_bound"] is None else r["futility_bound"],
                         "design": design})
    return rows


def _searches(results_dir, setups) -> list[dict]:
    """The searches (search.trials > 0) recorded in the store whose trials this report shows, each with its trials,
    its best set-ups (the Pareto front with two objectives) re-measured on fresh sessions, and its figure."""
    from ..search import marked_best, read_searches

    keys = {sd.key: sd for sd in setups}
    out = []
    for record in read_searches(results_dir):
        if not any(t["key"] in keys for t in record["trials"]):
            continue
        meta = keys.get(record["best"][0]) or next(keys[t["key"]] for t in record["trials"] if t["key"] in keys)
        record = {**record, "reward": meta.reward, "integrator": meta.meta.get("integrator", "")}
        s = record["settings"]
        objectives = s["objectives"]
        best = marked_best(record)
        trials = [{"number": t["number"] + 1,
                   "params": ", ".join(f"{k}={fmt_value(v)}" for k, v in t["params"].items()),
                   "scores": [t["values"][o] for o in objectives], "best": t["key"] in best,
                   "label": keys[t["key"]].label if t["key"] in keys else t["key"]} for t in record["trials"]]
        confirmed = []
        for k in record["best"]:
            c = record["confirmed"].get(k)
            params = next(t["params"] for t in record["trials"] if t["key"] == k)
            seen = next(t["values"] for t in record["trials"] if t["key"] == k)
            confirmed.append({"params": ", ".join(f"{a}={fmt_value(v)}" for a, v in params.items()),
                              "seen": [seen[o] for o in objectives],
                              "fresh": [c[o] for o in objectives] if c else None,
                              "n": len(c[objectives[0]]["values"]) if c else 0})
        n, conf = record["sessions"], s["confirm"]
        out.append({"label": record["label"], "reward": record["reward"], "integrator": record["integrator"],
                    "objectives": objectives, "trials": trials, "confirmed": confirmed, "name": record["name"],
                    "space": ", ".join(f"{k} in {v}" for k, v in s["space"].items()),
                    "settings": f"{s['trials']} trials of {n} sessions, Optuna's {s['sampler']} sampler "
                                f"(seed {s['seed']}{', ' + str(s['sampler_options']) if s['sampler_options'] else ''})",
                    "fresh": f"sessions {n} to {n + conf - 1}" if conf else "",
                    "figure": fg.search(record), "trial_keys": [t["key"] for t in record["trials"]],
                    "best_keys": list(record["best"]), "tied": bool(record.get("tied"))})
    return out


def fmt_value(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _notices(setups, summary, skipped) -> list[str]:
    """What a reader must know before the tables, said once at the top."""
    out = []
    for name, why in skipped:
        out.append(f"Skipped store entry {name}: {why}.")
    short = [sd for sd in setups if sd.meta["episodes"] < GOAL_WINDOW]
    if short:  # every session of these is censored by construction, not for what it learned
        values = ", ".join(map(str, sorted({sd.meta["episodes"] for sd in short})))
        out.append(f"E = {values} is below the {GOAL_WINDOW} goal episodes in a row that E_t needs: no session of "
                   f"{'that set-up' if len(short) == 1 else f'those {len(short)} set-ups'} can have an E_t or a "
                   f"J_avg,t (each is censored); run episodes={GOAL_WINDOW} or more for them.")
    for reward in fg.rewards(setups):
        mine = [sd for sd in setups if sd.reward == reward]
        name = baseline_word(mine)
        untested = summary.comparison.str.startswith("no ") & summary.comparison.str.contains(" baseline with ")
        if not any(sd.meta["agent"] == "ql" for sd in mine):
            out.append(f"No {name} baseline with the {reward} reward in this store, so no set-up of it is tested. Add "
                       f"it with the same overrides as the others plus agent=ql reward={reward}, e.g. "
                       f"python -m ctrl_exp agent=ql reward={reward} results_dir=<this store>.")
        elif summary[(summary.reward == reward) & untested].shape[0]:
            who = sorted({r.label for r in summary[(summary.reward == reward) & untested].itertuples()})
            out.append(f"Not tested ({reward}): {', '.join(who)}: no {name} set-up shares their configuration "
                       "(sizes, seed, plant, grid, learning constants).")
        # E and N are in a set-up's configuration (another value: not compared); S is not (each set-up is
        # summarised over its own sessions: a search's best has its fresh ones too)
        sizes = sorted({(sd.meta["episodes"], sd.meta["steps"]) for sd in mine})
        if len(sizes) > 1:
            text = "; ".join(f"E={e} N={n}" for e, n in sizes)
            lengths = ", and learning curves of different lengths share an axis" if len({e for e, _ in sizes}) > 1 \
                else ""
            out.append(f"Set-ups with the {reward} reward differ in sizes ({text}): only set-ups of identical "
                       f"configuration are compared{lengths}.")
        counts = sorted({sd.meta["sessions"] for sd in mine})
        if len(counts) > 1:
            out.append(f"Set-ups with the {reward} reward have {', '.join(map(str, counts))} sessions: each is "
                       "summarised and tested over its own (a search's best set-up also has its fresh sessions).")
    return out


PAPER_GRID = {("ql", "distance", None), ("ctql", "distance", None), ("ql", "gym", None),
              *{("pctql", r, w) for r in ("distance", "gym") for w in cl.PAPER_OMEGAS}}


FOLD = 160  # characters: a longer statistic or note shows its first part, the whole folded under it


def _folded(row: dict) -> dict:
    """A claims row with short forms of its statistic (the deciding comparison's, where the claim has several) and
    its note (its first part), shown on the page above the whole text folded in <details>."""
    parts = str(row["statistic"]).split("; ")
    first = next((t for t in parts if row["p_of"] and t.startswith(row["p_of"] + " ")), parts[0])
    notes = str(row["note"]).split("; ")
    return {**row, "statistic_short": first if len(row["statistic"]) > FOLD else "",
            "more_statistics": len(parts) - 1, "note_short": notes[0] if len(row["note"]) > FOLD else "",
            # n/a for set-ups the store does not have: folded together below the claims that were checked
            "needs": row["missing"] == cl.ABSENT}


def _group_settings(group) -> dict:
    """A claims group's settings as one dotted identity: what its set-ups share, each reward's parameters, the tutor
    and CTQL's threshold; not agent, omega and reward name, the claims' roles (the set-ups agree wherever two read
    one setting: claims.comparable_groups)."""
    flat = {}
    for sd in group:
        flat.update({k: v for k, v in dotted(sd.meta["identity"]).items()
                     if k not in ("agent", "omega", "reward.name")})
    return flat


def _group_names(groups) -> dict[int, list[str]]:
    """Each claims group by where its settings depart from the paper's (labels.from_paper): ["reward.prize=0.0"],
    ["env.integrator=euler", "tutor.action=continuous"], ["tutor=energy"], [] for the paper's own."""
    out = {}
    for i, g in enumerate(groups):
        tutored = [sd for sd in g if sd.meta["agent"] != "ql"]
        out[i] = from_paper(_group_settings(g), g[0].meta.get("plant", "pendulum"),
                            tutor_name(tutored[0]) if tutored else None)
    return out


PAPERS = "the paper's settings"


def _alone(group, results_dir, report_dir, integrator: str, settings: str, number: int) -> str:
    """The report command of one claims group on its own page beside this one (its set-ups selected by folder
    name), named by its settings, or by its number on the page where they are long (a name of its own either way:
    two groups' pages never overwrite each other)."""
    slug = "paper-settings" if settings == PAPERS else "".join(ch if ch.isalnum() or ch in "._" else "-"
                                                               for ch in settings.replace("=", "-"))
    store_name = Path(str(results_dir)).name or "store"
    page = "-".join([store_name, integrator, slug])
    page = page if len(page) <= 80 else "-".join([store_name, integrator, f"group{number}"])
    return (f"python -m ctrl_exp.report results_dir={results_dir} report_dir={report_dir} name={page} "
            f"select=[{','.join(sd.key for sd in group)}]")


def claim_tables(setups, per_session, results_dir=".", report_dir="reports") -> tuple[list[dict], pd.DataFrame]:
    """The paper's claims checked on each comparable group of set-ups that holds a QL baseline (claims.
    comparable_groups: one per integrator and sizes for the paper's grid; an ablation's or a tutor study's one per
    configuration), each named by where its settings depart from the paper's (``_group_names``), the fewest first; of
    each integrator and sizes the first is shown open, the others folded."""
    groups = [g for g in cl.comparable_groups(setups)
              if any(sd.meta["agent"] == "ql" for sd in g) and plant_of(g[0]).name == "pendulum"
              and learner_of(g[0]) == "q"]  # the paper's claims are about tabular Q-learning on its pendulum
    departs = _group_names(groups)
    names = {i: ", ".join(d) or PAPERS for i, d in departs.items()}
    # the paper's settings first, then the fewest departures; of each integrator and sizes the first is shown open
    order = sorted(range(len(groups)), key=lambda i: (len(departs[i]), i))
    out, frames, seen = [], [], set()
    first = {}  # (claim, the set-ups it read) -> the page's group that checked it first: a later one's is that verdict
    for i in order:
        group = groups[i]
        have = {(sd.meta["agent"], sd.reward, sd.meta.get("omega")) for sd in group}
        table = cl.check_all(cl.ClaimInputs.from_setups(group, per_session))
        integrator, sizes = group[0].meta["integrator"], group[0].sizes
        table.insert(0, "group", len(out))
        table.insert(1, "integrator", integrator)
        table.insert(2, "sizes", sizes)
        table.insert(3, "settings", names[i])
        # a claim checked on only set-ups an earlier group's was (the gym reward's, which read no prize, in a
        # reward.prize group): that group's verdict, said once there and pointed to here (not a claim n/a for a
        # set-up it lacks: what it lacks is this group's own)
        earlier = [first.setdefault((c, r), len(out)) if r and not m else len(out)
                   for c, r, m in zip(table.id, table.setups, table.missing)]
        table["same_as"] = [out[e]["settings"] if e < len(out) else "" for e in earlier]
        frames.append(table)
        verdicts = table[table.same_as == ""].verdict.value_counts()
        out.append({"integrator": integrator, "sizes": sizes, "settings": names[i], "present": len(have & PAPER_GRID),
                    "total": len(PAPER_GRID), "rows": [_folded(r) for r in table.to_dict("records")],
                    "open": (integrator, sizes) not in seen,
                    "counts": {**{v: int(verdicts.get(v, 0)) for v in (cl.HOLDS, cl.FAILS)},
                               "same": int((table.same_as != "").sum())},
                    "alone": _alone(group, results_dir, report_dir, integrator, names[i], len(out)) if len(groups) > 1
                    else ""})
        seen.add((integrator, sizes))
    return out, (pd.concat(frames, ignore_index=True) if frames else pd.DataFrame())


def build(results_dir, report_dir, name: str | None = None, select=None, title: str | None = None,
          curves=None, figures=None, sessions=None) -> Path:
    """curves: glob patterns on set-up folder names for the learning-curve figures (None: every set-up;
    the paper shows QL, CTQL and pCTQL with omega = 0.01 only, for readability). figures: the names of the
    figures to draw (FIGURE_NAMES; None: every one): drawing is most of a build's time, and the page says
    which were left out. sessions: how many of each set-up's stored sessions to use (None: all; the page says how
    many it used)."""
    import matplotlib
    matplotlib.use("Agg")  # files only: no display needed, none looked for
    results_dir, report_dir = Path(results_dir), Path(report_dir)
    if name is None:
        name = results_dir.resolve().name
        check(bool(name) and name[0] != "." and all(ch.isalnum() or ch in "-_." for ch in name) and name != "index",
              "name", None, f"a report name: none was given and the store folder's name {name!r} cannot be one")
    check(isinstance(name, str) and bool(name) and name[0] != "." and name != "index" and len(name) <= MAX_NAME
          and all(ch.isalnum() or ch in "-_." for ch in name), "name", name,
          f"letters, digits, '-', '_' or '.', not starting with '.', not 'index', at most {MAX_NAME} characters")
    check(title is None or isinstance(title, str), "title", title, "null or a text")
    for key, value in (("curves", curves),):
        check(value is None or isinstance(value, str) or (isinstance(value, list)
                                                          and all(isinstance(v, str) for v in value)),
              key, value, "null, a glob pattern or a list of glob patterns")
    given = figures  # echoed as the user wrote it
    if isinstance(figures, str):  # one name, as curves and select take one pattern
        figures = [figures]
    check(figures is None or (isinstance(figures, list) and all(isinstance(f, str) for f in figures)
                              and set(figures) <= set(FIGURE_NAMES)), "figures", given,
          f"null (every figure), a name or a list of names among {FIGURE_NAMES}")
    drawn = FIGURE_NAMES if figures is None else [n for n in FIGURE_NAMES if n in figures]
    check_dir(report_dir, name, results_dir)
    setups, skipped = load(results_dir, select, sessions)
    for entry, why in skipped:
        logging.getLogger(__name__).warning("skipped %s: %s", results_dir / entry, why)
    per_session = pd.concat([session_metrics(sd) for sd in setups], ignore_index=True)
    summary = summarise(setups, per_session)
    shown = setups
    searches = _searches(results_dir, setups)
    trial_keys = {t for s in searches for t in s["trial_keys"]} - {k for s in searches for k in s["best_keys"]}
    if curves:
        shown = [sd for sd in setups if matches(sd.key, curves)]
        check(bool(shown), "curves", patterns(curves), "patterns matching at least one selected set-up folder")
    elif trial_keys:  # dozens of trials in one axes say nothing: their own figure is the search's
        shown = [sd for sd in setups if sd.key not in trial_keys]
    claims, claims_frame = claim_tables(setups, per_session, results_dir, report_dir)
    competence = tutor_competence(setups)
    effects = tutor_effects(setups, per_session, competence) if len(competence) else pd.DataFrame()
    pictures, inapplicable = [], []
    for n, caption, f in FIGURES:
        if n in drawn:
            src = f(shown, setups, summary, effects)
            pictures.append((caption, src, n in FOLDED)) if src is not None else inapplicable.append(n)
    left_out = []  # what the figures option leaves out (the default report draws every figure that applies)
    if trial_keys:
        n = len(trial_keys & {sd.key for sd in setups})
        left_out.append(f"The tables{' and figures' if not curves else ''} leave out the {n} trials of the searches "
                        f"that are not their best (the Searches section lists them all; {name}/summary.csv has every "
                        "set-up)" + ("; curves=[...] selects set-ups to draw." if not curves else "."))
    if figures is not None:
        left_out += [f"Not drawn (the figures option): {', '.join(n for n in FIGURE_NAMES if n not in drawn)}."
                     ] if len(drawn) < len(FIGURE_NAMES) else []
        if inapplicable:
            left_out.append(f"Asked for, but not drawn: they do not apply to these set-ups: {', '.join(inapplicable)}.")
        if curves and not {"curves", "tutor_used"} & set(drawn):
            left_out.append("curves= has no effect here: it selects the set-ups of the learning-curve figures "
                            "(curves, tutor_used), and neither is drawn.")
    # the tables too list each search's best set-ups and the others, not every trial (the searches' section has them
    # all; summary.csv every set-up)
    listed = [sd for sd in setups if sd.key not in trial_keys]
    headline = []
    for reward in fg.rewards(listed):
        part = summary[summary.reward == reward]
        metrics_ = [m for m in METRICS if m.headline and m.column in set(part.metric)]
        rows = []
        for sd in (x for x in listed if x.reward == reward):
            cells = part[part.key == sd.key].set_index("metric")
            rows.append({"label": sd.label, "cells": [{**cells.loc[m.column].to_dict(), "metric": m.column}
                                                      for m in metrics_]})
        headline.append({"reward": reward, "metrics": metrics_, "rows": rows})
    tables = []
    for reward in fg.rewards(listed):
        for m in METRICS:
            part = summary[(summary.reward == reward) & (summary.metric == m.column)
                           & summary.key.isin([sd.key for sd in listed])]
            if len(part):
                tables.append({"reward": reward, "metric": m, "rows": part.to_dict("records")})
    versions = setups[0].meta["versions"]
    mixed = sorted({k for sd in setups for k, v in sd.meta["versions"].items() if versions.get(k) != v})
    counts = per_session.groupby("key").censored.agg(["sum", "size"])
    # the set-ups with a censored session: (censored, sessions); the page says "none" without one
    censored = {f"{sd.label} ({sd.reward})": (int(counts.at[sd.key, "sum"]), int(counts.at[sd.key, "size"]))
                for sd in listed if counts.at[sd.key, "sum"]}  # the searches' other trials: in their own section
    html = env().get_template("report.html").render(
        title=title or f"ctrl-exp report: {name}", name=name, results_dir=str(results_dir),
        setups=_setup_rows(listed), plants=_plants(listed), versions=versions, mixed_versions=mixed,
        deviations=deviations(setups), notices=_notices(setups, summary, skipped),
        headline=headline, tables=tables, claims=claims, claim_tests=cl.TESTS, baseline=baseline_word(setups),
        probabilistic=_probabilistic(setups),
        sequential=_sequential_rows(results_dir, setups), searches=searches,
        competence=competence.to_dict("records"),
        effects=effects.to_dict("records"), figures=pictures, left_out=left_out, censored=censored, alpha=stats.ALPHA,
        norms=_norms(setups),
        # the package version, not the git commit: a commit cannot name itself in the store it hashes (DVC)
        code=sorted({str(sd.meta["versions"].get("ctrl-exp", "unknown")) for sd in setups}))
    prepare_dir(report_dir)
    out_dir = prepare_dir(report_dir / name)
    for table, stem in ((summary, "summary"), (per_session, "session_metrics"), (claims_frame, "claims"),
                         (competence, "tutor_competence"), (effects, "tutor_effects")):
        atomic_write(out_dir / f"{stem}.csv", lambda f, t=table: t.to_csv(f, index=False))
        atomic_write(out_dir / f"{stem}.parquet", lambda f, t=table: t.to_parquet(f, index=False))
    exports.write(report_dir, name, setups, per_session, summary)  # <name>.metrics.json, .curves.csv, .setups.csv
    page = report_dir / f"{name}.html"
    atomic_write(page, html)
    info = {"name": name, "html": page.name, "results_dir": str(results_dir),
            "setups": [sd.label + f" ({sd.reward})" for sd in setups],
            "sizes": sorted({sd.sizes for sd in setups})}
    atomic_write(out_dir / "report.json", json.dumps(info, indent=2))
    write_index(report_dir)
    return page


# conf/report.yaml's keys
OPTIONS = ("results_dir", "report_dir", "name", "select", "title", "curves", "figures", "sessions")


def main():
    import hydra
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from ..preflight import preflight

    conf = str(CONF_DIR)

    @hydra.main(**hydra_compat.version_base(), config_path=conf, config_name="report")
    def app(cfg) -> None:
        try:
            try:
                c = OmegaConf.to_container(cfg, resolve=True)
            except OmegaConfBaseException as err:  # an interpolation that does not resolve
                key = err.full_key or "config"
                raise ConfigError(key, None, "", message=f"{key}: {str(err).splitlines()[0]}") from None
            unknown = sorted(set(c) - set(OPTIONS))
            check(not unknown, unknown[0] if unknown else "", c.get(unknown[0]) if unknown else None,
                  f"a key of the report's config ({', '.join(OPTIONS)})")
            check(isinstance(c.get("results_dir"), str) and c["results_dir"] != "", "results_dir",
                  c.get("results_dir"), "a results store folder")
            check(isinstance(c.get("report_dir"), str) and c["report_dir"] != "", "report_dir",
                  c.get("report_dir"), "a folder for the reports")
            page = build(c["results_dir"], c["report_dir"], c.get("name"), c.get("select"), c.get("title"),
                         c.get("curves"), c.get("figures"), c.get("sessions"))
        except ConfigError as err:
            print(f"error: {err}", file=sys.stderr, flush=True)
            raise SystemExit(2) from None
        print(f"report: {page}\nindex:  {page.parent / 'index.html'}")

    preflight(sys.argv[1:], "report", validate=None)
    try:
        app()
    except KeyboardInterrupt:
        print("interrupted: nothing half-written is left (files are renamed into place when whole)",
              file=sys.stderr)
        raise SystemExit(130) from None


__all__ = ["build", "main", "load", "SetupData", "ConfigError", "write_index"]
