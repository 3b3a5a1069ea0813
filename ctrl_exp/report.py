"""``python -m ctrl_exp.report``: the results store -> one self-contained statistical HTML report.

Reads set-ups from the store, computes per-session metrics (SPEC 6), compares every set-up with QL
on the same reward (Welch's t-test, bold where p < 0.05, as in the paper; Holm-adjusted p, Hedges' g
and bootstrap intervals beside it), draws the paper's figures and writes
``<report_dir>/<name>.html`` (figures embedded), ``<report_dir>/<name>/`` (the tables as CSV and
Parquet, and report.json) and ``<report_dir>/index.html`` (every report built there).
"""

from __future__ import annotations

import base64
import fnmatch
import io
import json
import math
import os
import sys
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import jinja2
import numpy as np
import pandas as pd

from . import metrics, stats, store
from .deviations import DEVIATIONS
from .errors import ConfigError, check

REWARD_ORDER = {"distance": 0, "gym": 1}
AGENT_ORDER = {"ql": 0, "ctql": 1, "pctql": 2}
WINDOW = 100  # trailing moving average of the learning curves


@dataclass(frozen=True)
class Metric:
    column: str
    label: str
    better: str  # "lower" or "higher"
    missing: str  # why a session has no value
    headline: bool = True  # shown in the summary table at the top


NO_ROB = "no robustness set-up reaches the goal"
METRICS = [
    Metric("E_t", "E_t", "lower", "censored: the goal never held 31 episodes in a row"),
    Metric("J_avg", "J_avg", "higher", ""),
    Metric("J_avg_t", "J_avg,t", "higher", "no E_t (censored)"),
    Metric("k_g", "k_g nominal", "lower", "greedy policy does not reach the goal"),
    Metric("e_g", "e_g / x_max nominal", "lower", "greedy policy does not reach the goal"),
    Metric("rob_goal", "robustness: share of set-ups reaching the goal", "higher", ""),
    Metric("rob_k_g", "robustness: mean k_g", "lower", NO_ROB),
    Metric("rob_e_g", "robustness: mean e_g / x_max", "lower", NO_ROB),
    Metric("rob_k_g_sd", "robustness: sd of k_g across set-ups", "lower", "fewer than 2 robustness set-ups "
           "reach the goal", headline=False),
    Metric("rob_e_g_sd", "robustness: sd of e_g / x_max across set-ups", "lower", "fewer than 2 robustness "
           "set-ups reach the goal", headline=False),
]


@dataclass
class SetupData:
    key: str
    meta: dict
    episodes: pd.DataFrame
    control: pd.DataFrame
    trajectories: pd.DataFrame

    @property
    def label(self) -> str:
        return self.meta["label"]

    @property
    def reward(self) -> str:
        return self.meta["reward"]

    @property
    def comparable(self) -> str:
        """Identity without what distinguishes agents: set-ups with equal values can be compared."""
        ident = {k: v for k, v in self.meta["identity"].items() if k not in ("agent", "tutor", "omega")}
        return json.dumps(ident, sort_keys=True)

    def order(self):
        return (REWARD_ORDER.get(self.reward, 9), AGENT_ORDER.get(self.meta["agent"], 9),
                self.meta.get("omega") or 0.0, self.key)


# ---- loading ------------------------------------------------------------------------------------
def _patterns(patterns) -> list[str]:
    return [patterns] if isinstance(patterns, str) else list(patterns)


def _matches(name: str, patterns) -> bool:
    """Does a set-up folder name match one of the glob patterns (a string or a list)?"""
    return any(fnmatch.fnmatch(name, p) for p in _patterns(patterns))


def load(results_dir, select=None) -> list[SetupData]:
    dirs = store.list_setups(results_dir)
    if select:
        dirs = [d for d in dirs if _matches(d.name, select)]
        check(bool(dirs), "select", _patterns(select), f"patterns matching set-up folders in {results_dir}")
    check(bool(dirs), "results_dir", str(results_dir), "a results store holding at least one complete set-up")
    out = [SetupData(d.name, store.read_meta(d), store.read_table(d, "episodes").to_pandas(),
                     store.read_table(d, "control").to_pandas(), store.read_table(d, "trajectories").to_pandas())
           for d in dirs]
    return sorted(out, key=SetupData.order)


# ---- metrics ------------------------------------------------------------------------------------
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


def baseline_of(sd: SetupData, setups: list[SetupData]) -> SetupData | None:
    for other in setups:
        if other.meta["agent"] == "ql" and other.reward == sd.reward and other.comparable == sd.comparable:
            return other
    return None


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
            if sd.meta["agent"] == "ql" and base is sd:
                comparison = "baseline"
            elif base is None:
                comparison = "no QL baseline with this reward and otherwise the same configuration"
            else:
                y = theirs[m.column].to_numpy(dtype=float)
                p, why = stats.welch(x, y)
                g = stats.hedges_g(x, y)
                comparison = why or ""
            rows.append({"key": sd.key, "label": sd.label, "reward": sd.reward, "metric": m.column,
                         "metric_label": m.label, "n": n, "n_value": n_value, "mean": mean, "sd": sd_,
                         "ci_low": lo, "ci_high": hi, "p_welch": p, "hedges_g": g, "comparison": comparison,
                         "note": "; ".join(notes)})
    out = pd.DataFrame(rows)
    out["p_holm"] = np.nan
    for _, idx in out.groupby("metric").groups.items():
        out.loc[idx, "p_holm"] = stats.holm(out.loc[idx, "p_welch"].to_numpy())
    out["significant"] = out["p_welch"] < stats.ALPHA
    return out


# ---- figures ------------------------------------------------------------------------------------
def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    import matplotlib.pyplot as plt
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def _colors(setups):
    """One colour per set-up label, the same in every panel and figure."""
    import seaborn as sns
    labels = list(dict.fromkeys(sd.label for sd in setups))
    palette = sns.color_palette("tab10", n_colors=max(10, len(labels)))
    by_label = {lab: palette[i % len(palette)] for i, lab in enumerate(labels)}
    return {sd.key: by_label[sd.label] for sd in setups}


def _rewards(setups):
    return sorted({sd.reward for sd in setups}, key=lambda r: REWARD_ORDER.get(r, 9))


def fig_curves(setups, column: str, ylabel: str, scale: float = 1.0) -> str:
    import matplotlib.pyplot as plt
    rewards = _rewards(setups)
    colors = _colors(setups)
    fig, axes = plt.subplots(1, len(rewards), figsize=(6.5 * len(rewards), 3.8), squeeze=False)
    for ax, reward in zip(axes[0], rewards):
        for sd in (s for s in setups if s.reward == reward):
            wide = sd.episodes.pivot(index="episode", columns="session", values=column) * scale
            mean = wide.mean(axis=1).rolling(WINDOW, min_periods=1).mean()
            spread = wide.std(axis=1, ddof=1).fillna(0).rolling(WINDOW, min_periods=1).mean()
            ax.plot(mean.index, mean, color=colors[sd.key], lw=1.2, label=sd.label)
            lo, hi = mean - spread, mean + spread
            if column == "tutor_fraction":  # a share (times scale) cannot leave [0, scale]
                lo, hi = lo.clip(0, scale), hi.clip(0, scale)
            ax.fill_between(mean.index, lo, hi, color=colors[sd.key], alpha=0.18, lw=0)
        ax.set_title(f"reward: {reward}")
        ax.set_xlabel("episode")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7, ncol=2)
    fig.suptitle(f"{ylabel}: moving average over {WINDOW} episodes of the mean over sessions, ± 1 sd", fontsize=10)
    return _png(fig)


def fig_bars(setups, summary: pd.DataFrame, columns: list[str]) -> str:
    import matplotlib.pyplot as plt
    rewards = _rewards(setups)
    colors = _colors(setups)
    fig, axes = plt.subplots(len(rewards), len(columns), figsize=(4.2 * len(columns), 3.3 * len(rewards)),
                             squeeze=False)
    for r, reward in enumerate(rewards):
        for c, col in enumerate(columns):
            ax = axes[r][c]
            part = summary[(summary.reward == reward) & (summary.metric == col)]
            xs = np.arange(len(part))
            ax.bar(xs, part["mean"].fillna(0), yerr=part["sd"].fillna(0), capsize=3,
                   color=[colors[k] for k in part.key])
            for x, (_, row) in zip(xs, part.iterrows()):
                if np.isnan(row["mean"]):
                    ax.text(x, 0, "n/a", ha="center", va="bottom", fontsize=8)
                elif row["n_value"] < row["n"]:  # e.g. censored E_t: the bar is over fewer sessions
                    ax.text(x, row["mean"], f"{row['n_value']}/{row['n']}", ha="center", va="bottom", fontsize=7,
                            color="#8a4b00")
            ax.set_xticks(xs)
            ax.set_xticklabels(part.label, rotation=40, ha="right", fontsize=8)
            for tick, sig in zip(ax.get_xticklabels(), part.significant):
                if sig:
                    tick.set_fontweight("bold")
            ax.set_title(f"{part.metric_label.iloc[0] if len(part) else col} ({reward})", fontsize=9)
    fig.suptitle("mean ± sd over sessions; bold label: Welch p < 0.05 against QL with the same reward; "
                 "k/n: only k of n sessions have a value", fontsize=10)
    fig.tight_layout()
    return _png(fig)


def fig_robustness(setups) -> str | None:
    import matplotlib.pyplot as plt
    frames = []
    for sd in setups:
        rob = sd.control[sd.control.setup != "nominal"]
        if len(rob):
            frames.append(rob.assign(label=sd.label, reward=sd.reward))
    if not frames:
        return None
    df = pd.concat(frames)
    rewards = _rewards(setups)
    colors = _colors(setups)
    fig, axes = plt.subplots(len(rewards), 3, figsize=(15, 3.5 * len(rewards)), squeeze=False)
    for r, reward in enumerate(rewards):
        part = df[df.reward == reward]
        labels = [sd.label for sd in setups if sd.reward == reward]
        share = part.groupby("label", sort=False).goal.mean().reindex(labels) * 100
        by_label = {sd.label: colors[sd.key] for sd in setups if sd.reward == reward}
        axes[r][0].bar(range(len(share)), share.values, color=[by_label[lab] for lab in labels])
        axes[r][0].set_xticks(range(len(share)))
        axes[r][0].set_xticklabels(labels, rotation=40, ha="right", fontsize=8)
        axes[r][0].set_ylabel("% of (set-up, session) reaching the goal")
        axes[r][0].set_title(f"robustness: goal reached ({reward})", fontsize=9)
        for ax, col, name in ((axes[r][1], "k_g", "k_g"), (axes[r][2], "e_g_over_xmax", "e_g / x_max")):
            data = [part[(part.label == lab) & part.goal][col].dropna().to_numpy(dtype=float) for lab in labels]
            shown = [d if len(d) else np.array([np.nan]) for d in data]
            ax.boxplot(shown, tick_labels=labels, showfliers=False)
            ax.tick_params(axis="x", rotation=40, labelsize=8)
            ax.set_title(f"robustness: {name} where the goal is reached ({reward})", fontsize=9)
    fig.tight_layout()
    return _png(fig)


def fig_trajectories(setups) -> str:
    import matplotlib.pyplot as plt
    rewards = _rewards(setups)
    colors = _colors(setups)
    fig, axes = plt.subplots(3, len(rewards), figsize=(6.5 * len(rewards), 7), squeeze=False, sharex=True)
    for c, reward in enumerate(rewards):
        for sd in (s for s in setups if s.reward == reward):
            tr = sd.trajectories[sd.trajectories.session == 0]
            for r, (col, name) in enumerate((("theta", "θ [rad]"), ("theta_dot", "θ̇ [rad/s]"), ("u", "u [N m]"))):
                axes[r][c].plot(tr.k, tr[col], color=colors[sd.key], lw=1, label=sd.label)
                axes[r][c].set_ylabel(name)
        axes[0][c].set_title(f"nominal greedy rollout, session 0 ({reward})", fontsize=9)
        axes[2][c].set_xlabel("k")
        axes[0][c].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return _png(fig)


# ---- the report ---------------------------------------------------------------------------------
def _fmt(x, digits=3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if abs(x) >= 1000 or x == int(x) and abs(x) >= 100:
        return f"{x:.0f}"
    return f"{x:.{digits}g}"


def _p(p) -> str:
    if p is None or math.isnan(p):
        return "n/a"
    return "< 1e-4" if p < 1e-4 else f"{p:.4f}"


def _env():
    env = jinja2.Environment(loader=jinja2.PackageLoader("ctrl_exp", "templates"),
                             autoescape=jinja2.select_autoescape(["html"]), undefined=jinja2.StrictUndefined)
    env.filters["fmt"] = _fmt
    env.filters["p"] = _p
    env.filters["peq"] = lambda p: _p(p) if _p(p).startswith(("<", "n/a")) else "= " + _p(p)
    return env


def _plants(setups) -> list[str]:
    """The plants of the report, one line each, from the set-ups' identities."""
    lines = {}
    for sd in setups:
        p = sd.meta["identity"]["plant"]
        g = sd.meta["identity"]["grid"]
        paper = (len(g["angles"]) - 1, len(g["velocities"]), len(g["actions"])) == (38, 37, 25)
        text = (f"m = {p['m']:g} kg, l = {p['l']:g} m, g = {p['g']:g} m/s², T = {p['dt']:g} s, "
                f"|u| ≤ {p['max_torque']:g}, |θ̇| ≤ {p['max_speed']:g}, x0 = [{p['theta0']:.4g}, {p['theta_dot0']:g}], "
                f"integrator {p['integrator']}; grid {len(g['angles']) - 1} × {len(g['velocities'])} × "
                f"{len(g['actions'])}" + (" (the paper's sizes)" if paper else " (custom)"))
        lines.setdefault(text, []).append(f"{sd.label} ({sd.reward})")
    if len(lines) == 1:
        return [next(iter(lines))]
    return [f"{text}: {', '.join(who)}" for text, who in lines.items()]


def _setup_rows(setups):
    rows = []
    for sd in setups:
        m = sd.meta
        rows.append({"label": sd.label, "reward": sd.reward, "key": sd.key, "sessions": m["sessions"],
                     "episodes": m["episodes"], "steps": m["steps"], "seed": m["seed"],
                     "integrator": m["integrator"], "k": ", ".join(f"{v:.4g}" for v in m["tutor_k"]),
                     "beta": _fmt(m["beta"], 4) if m["beta"] is not None else "n/a (state rule)",
                     "robustness": m["robustness_setups"], "wall": m["wall_seconds"],
                     "commit": m["git_commit"][:12]})
    return rows


def build(results_dir, report_dir, name: str | None = None, select=None, title: str | None = None,
          curves=None) -> Path:
    """curves: glob patterns on set-up folder names for the learning-curve figures (None: every set-up;
    the paper shows QL, CTQL and pCTQL with omega = 0.01 only, for readability)."""
    import matplotlib
    matplotlib.use("Agg")  # files only: no display needed, none looked for
    results_dir, report_dir = Path(results_dir), Path(report_dir)
    name = name or results_dir.name
    check(bool(name) and all(ch.isalnum() or ch in "-_." for ch in name) and name != "index", "name", name,
          "letters, digits, '-', '_' or '.', and not 'index'")
    setups = load(results_dir, select)
    per_session = pd.concat([session_metrics(sd) for sd in setups], ignore_index=True)
    summary = summarise(setups, per_session)
    rob = any(sd.meta.get("robustness_setups", 0) > 0 for sd in setups)
    shown = setups
    if curves:
        shown = [sd for sd in setups if _matches(sd.key, curves)]
        check(bool(shown), "curves", _patterns(curves), "patterns matching at least one selected set-up folder")
    figures = [
        ("Cumulative reward per episode J_e", fig_curves(shown, "J", "J_e")),
        ("Steps that used the control tutor", fig_curves(shown, "tutor_fraction", "tutor used [% of steps]", 100)),
        ("Learning metrics (Definition learning_metrics)", fig_bars(setups, summary, ["E_t", "J_avg", "J_avg_t"])),
        ("Control metrics, nominal set-up", fig_bars(setups, summary, ["k_g", "e_g"])),
    ]
    if rob:
        figures.append(("Control metrics over the robustness set-ups", fig_robustness(setups)))
    figures.append(("Nominal trajectories", fig_trajectories(setups)))
    headline = []
    for reward in _rewards(setups):
        part = summary[summary.reward == reward]
        shown = [m for m in METRICS if m.headline and m.column in set(part.metric)]
        rows = []
        for sd in (x for x in setups if x.reward == reward):
            cells = part[part.key == sd.key].set_index("metric")
            rows.append({"label": sd.label, "cells": [cells.loc[m.column].to_dict() for m in shown]})
        headline.append({"reward": reward, "metrics": shown, "rows": rows})
    tables = []
    for reward in _rewards(setups):
        for m in METRICS:
            part = summary[(summary.reward == reward) & (summary.metric == m.column)]
            if len(part):
                tables.append({"reward": reward, "metric": m, "rows": part.to_dict("records")})
    versions = setups[0].meta["versions"]
    mixed = sorted({k for sd in setups for k, v in sd.meta["versions"].items() if versions.get(k) != v})
    built = datetime.now(UTC).isoformat(timespec="seconds")
    censored = {sd.label + f" ({sd.reward})": int(per_session[per_session.key == sd.key].censored.sum())
                for sd in setups}
    html = _env().get_template("report.html").render(
        title=title or f"ctrl-exp report: {name}", name=name, built=built, results_dir=str(results_dir),
        setups=_setup_rows(setups), plants=_plants(setups), versions=versions, mixed_versions=mixed,
        deviations=DEVIATIONS,
        headline=headline, tables=tables, figures=figures, censored=censored, alpha=stats.ALPHA,
        x_max=setups[0].meta["x_max"], eta=setups[0].meta["eta"],
        commits=sorted({sd.meta["git_commit"] for sd in setups}))
    out_dir = report_dir / name
    out_dir.mkdir(parents=True, exist_ok=True)
    for table, stem in ((summary, "summary"), (per_session, "session_metrics")):
        _atomic_write(out_dir / f"{stem}.csv", lambda f, t=table: t.to_csv(f, index=False))
        _atomic_write(out_dir / f"{stem}.parquet", lambda f, t=table: t.to_parquet(f, index=False))
    page = report_dir / f"{name}.html"
    _atomic_write(page, html)
    info = {"name": name, "built_utc": built, "html": page.name, "results_dir": str(results_dir),
            "setups": [sd.label + f" ({sd.reward})" for sd in setups],
            "sizes": sorted({f"S={sd.meta['sessions']} E={sd.meta['episodes']} N={sd.meta['steps']}"
                             for sd in setups})}
    _atomic_write(out_dir / "report.json", json.dumps(info, indent=2))
    write_index(report_dir)
    return page


def _atomic_write(path: Path, content) -> None:
    """Write text, or call content(tmp_path), then rename into place: a reader never sees half a file."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    if callable(content):
        content(tmp)
    else:
        tmp.write_text(content, encoding="utf-8")
    os.replace(tmp, path)


def write_index(report_dir: Path) -> Path:
    reports = []
    for f in sorted(Path(report_dir).glob("*/report.json")):
        try:
            info = json.loads(f.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if (Path(report_dir) / info.get("html", "")).is_file():
            reports.append(info)
    reports.sort(key=lambda r: r["built_utc"], reverse=True)
    page = Path(report_dir) / "index.html"
    _atomic_write(page, _env().get_template("index.html").render(reports=reports))
    return page


def _main():
    import hydra
    from omegaconf import OmegaConf

    # an absolute path: run as a console script, Hydra would read a relative one as a package
    @hydra.main(version_base="1.3", config_path=str(Path(__file__).resolve().parents[1] / "conf"), config_name="report")
    def app(cfg) -> None:
        c = OmegaConf.to_container(cfg, resolve=True)
        try:
            page = build(c["results_dir"], c["report_dir"], c.get("name"), c.get("select"), c.get("title"),
                         c.get("curves"))
        except ConfigError as err:
            print(f"error: {err}", file=sys.stderr, flush=True)
            raise SystemExit(2) from None
        print(f"report: {page}\nindex:  {page.parent / 'index.html'}")

    from .preflight import preflight
    preflight(sys.argv[1:], "report", validate=None)
    app()


main = _main  # the ctrl-exp-report console script

if __name__ == "__main__":
    _main()
