"""What a report gives to tools other than a browser: its headline numbers and curves as small files.

Beside ``<report_dir>/<name>.html`` (frames in, files out; each written whole through a temporary file):

- ``<name>.metrics.json``: per set-up, the mean over sessions of E_t, J_avg and J_avg,t (as in the report's
  summary: censored sessions have no E_t or J_avg,t and are counted, never averaged), the number of
  censored sessions and of sessions. ``dvc metrics show`` / ``dvc metrics diff`` / ``dvc exp show`` read it.
- ``<name>.curves.csv``: the learning curves, tidy (reward, setup, label, episode, J): the trailing moving average
  over ``figures.WINDOW`` episodes of the mean J_e over sessions, as in the report's figure, thinned to at
  most ``CURVE_POINTS`` episodes per set-up. ``dvc plots`` draws it with ``.dvc/plots/ctrl_exp_curves.json``.
- ``<name>.setups.csv``: E_t, J_avg and J_avg,t per set-up, tidy (reward, setup, key, label, metric, mean, ci_low,
  ci_high, n_value, n), from the summary; drawn with ``.dvc/plots/ctrl_exp_setups.json``.

A set-up is named by its store folder without the hash (``pctql-distance-w0.01``), so that the same set-up
of two revisions or experiments (other sizes: another hash) lines up in ``dvc metrics diff``; two set-ups of
one report that share that name keep their whole folder name. setups.csv also carries the whole folder name
(``key``, as summary.csv and the other tables of ``<name>/`` have it, so that they join; curves.csv, thousands of
rows committed with dvc.lock, joins through setups.csv). Both carry the page's label of each set-up
("CTQL (tutor=cartpole_lqr)", "pCTQL ω=0.01"), as the report names it.

The bytes are a function of the frames: no time, host or path is written.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from .figures import WINDOW
from .html import atomic_write

HEADLINE = ("E_t", "J_avg", "J_avg_t")
CURVE_POINTS = 500  # per set-up: enough for a moving average over 100 episodes, small enough for git
FLOAT = "%.6g"
SUFFIXES = (".metrics.json", ".curves.csv", ".setups.csv")


def names(setups) -> dict[str, str]:
    """Store folder -> the name the exports use: the folder without its hash, unless two set-ups share it."""
    short = {sd.key: sd.key.rsplit("-", 1)[0] for sd in setups}
    counts = pd.Series(list(short.values())).value_counts()
    return {k: (s if counts[s] == 1 else k) for k, s in short.items()}


def _number(x):
    if x is None:
        return None
    x = float(x)
    return None if math.isnan(x) else x


def metrics(setups, per_session: pd.DataFrame, summary: pd.DataFrame) -> dict:
    """{set-up: {E_t, J_avg, J_avg_t, censored, sessions}}; a mean without any value (every session censored)
    is null."""
    name = names(setups)
    out = {}
    for sd in setups:
        rows = summary[summary.key == sd.key].set_index("metric")
        mine = per_session[per_session.key == sd.key]
        entry = {m: _number(rows.loc[m, "mean"]) if m in rows.index else None for m in HEADLINE}
        entry["censored"] = int(mine.censored.sum())
        entry["sessions"] = int(len(mine))
        out[name[sd.key]] = entry
    return out


def curves(setups, column: str = "J", points: int = CURVE_POINTS) -> pd.DataFrame:
    """Tidy learning curves: one row per (set-up, kept episode), the moving average of the mean over sessions."""
    name = names(setups)
    frames = []
    for sd in setups:
        wide = sd.episodes.pivot(index="episode", columns="session", values=column)
        mean = wide.mean(axis=1).rolling(WINDOW, min_periods=1).mean()
        episodes = mean.index.to_numpy()
        step = max(1, math.ceil(len(episodes) / points))
        keep = (episodes % step == 0) | (episodes == episodes[0]) | (episodes == episodes[-1])
        frames.append(pd.DataFrame({"reward": sd.reward, "setup": name[sd.key], "label": sd.label,
                                    "episode": episodes[keep], column: mean.to_numpy()[keep]}))
    return pd.concat(frames, ignore_index=True)


def setup_metrics(setups, summary: pd.DataFrame) -> pd.DataFrame:
    """Tidy headline metrics per set-up: mean over sessions and its 95% bootstrap interval, from the summary."""
    name = names(setups)
    order = {sd.key: i for i, sd in enumerate(setups)}
    part = summary[summary.metric.isin(HEADLINE) & summary.key.isin(order)].copy()
    part["setup"] = part.key.map(name)
    part["label"] = part.key.map({sd.key: sd.label for sd in setups})
    part["_order"] = part.key.map(order) * len(HEADLINE) + part.metric.map(HEADLINE.index)
    part = part.sort_values("_order")
    return part[["reward", "setup", "key", "label", "metric", "mean", "ci_low", "ci_high", "n_value", "n"]
                ].reset_index(drop=True)


def paths(report_dir, name: str) -> list[Path]:
    return [Path(report_dir) / f"{name}{suffix}" for suffix in SUFFIXES]


def write(report_dir, name: str, setups, per_session: pd.DataFrame, summary: pd.DataFrame) -> list[Path]:
    """Write the three files beside the report's page; returns their paths."""
    m_path, c_path, s_path = paths(report_dir, name)
    text = json.dumps(metrics(setups, per_session, summary), indent=2, allow_nan=False) + "\n"
    atomic_write(m_path, text)
    frame = curves(setups)
    atomic_write(c_path, lambda f: frame.to_csv(f, index=False, float_format=FLOAT))
    table = setup_metrics(setups, summary)
    atomic_write(s_path, lambda f: table.to_csv(f, index=False, float_format=FLOAT))
    return [m_path, c_path, s_path]


__all__ = ["write", "metrics", "curves", "setup_metrics", "names", "paths", "HEADLINE", "CURVE_POINTS"]
