"""The report's figures: set-ups and tidy frames in, a PNG (as a data URL) out.

A new figure is one function here and one line in ``FIGURES`` (ctrl_exp/report/__init__.py), under the name
the report's ``figures`` option knows it by.
"""

from __future__ import annotations

import base64
import io
import re

import numpy as np
import pandas as pd

from ..agents import NAMES
from .analysis import METRIC, learner_of
from .load import REWARD_ORDER

WINDOW = 100  # trailing moving average of the learning curves
MAX_CURVES = 8  # curves in one axes; beyond, small multiples (one per learner, then by scheme and tutor)
LEGEND = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "fontsize": 7, "frameon": False}
LAYOUT = "constrained"  # matplotlib keeps titles, labels and legends apart (a suptitle over a panel's title, ...)
SIGNIFICANT = "filled: Welch p < 0.05 against the untutored baseline; hollow: not"
INTEGRATORS = {"semi_implicit": "Gym's semi-implicit Euler", "euler": "forward Euler"}


def png(fig) -> str:
    import matplotlib.pyplot as plt
    buf = io.BytesIO()
    # no timestamps in the file: the same store gives the same bytes
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def family(label: str) -> str:
    """A set-up's label without its omega: the learner, scheme and tutor (one hue on the page)."""
    return re.sub(r" ω=\S+", "", label)


def colors(setups) -> dict:
    """One colour per set-up, the same in every panel and figure of the page and for its label in every reward:
    a hue per family (learner, scheme and tutor: QL, CTQL, pCTQL, CT-SARSA, ...), never shared by two families;
    within a family, shades from light (the smallest omega) to dark."""
    import colorsys

    import seaborn as sns
    omega = {sd.label: sd.meta.get("omega") or 0.0 for sd in setups}  # None but for pCTQL, whose label shows it
    labels = list(omega)
    families = list(dict.fromkeys(family(lb) for lb in labels))
    hues = sns.color_palette("tab10", 10) if len(families) <= 10 else sns.color_palette("husl", len(families))
    by_label = {}
    for f, hue in zip(families, hues):
        members = sorted((lb for lb in labels if family(lb) == f), key=omega.get)
        h, light, sat = colorsys.rgb_to_hls(*hue)
        for i, lb in enumerate(members):
            shade = light if len(members) == 1 else 0.75 - 0.45 * i / (len(members) - 1)
            by_label[lb] = colorsys.hls_to_rgb(h, shade, sat)
    return {sd.key: by_label[sd.label] for sd in setups}


def rewards(setups) -> list[str]:
    return sorted({sd.reward for sd in setups}, key=lambda r: REWARD_ORDER.get(r, 9))


def _packed(setups) -> list[list]:
    """At most MAX_CURVES set-ups per axes: a family stays in one axes where it fits."""
    groups = [[sd for sd in setups if family(sd.label) == f] for f in dict.fromkeys(family(sd.label) for sd in setups)]
    panels, current = [], []
    for group in groups:
        for i in range(0, len(group), MAX_CURVES):
            chunk = group[i:i + MAX_CURVES]
            if current and len(current) + len(chunk) > MAX_CURVES:
                panels.append(current)
                current = []
            current += chunk
    return panels + ([current] if current else [])


def _panels(setups) -> list[tuple[str, list]]:
    """(what the axes holds, its set-ups): one axes where MAX_CURVES set-ups fit; beyond, one per learner (its
    untutored baseline beside the tutored set-ups compared with it); a learner's beyond that, one per tutor (the
    baseline drawn again beside each); split by family only where even that does not fit."""
    from ..labels import stored_tutor, tutor_name
    from .analysis import tutor_description

    if len(setups) <= MAX_CURVES:
        return [("", list(setups))]
    out = []
    for learner in sorted({learner_of(sd) for sd in setups}, key=list(NAMES).index):  # QL first, as the paper
        mine = [sd for sd in setups if learner_of(sd) == learner]
        base = f"baseline {NAMES[learner][0]}"
        plain = [sd for sd in mine if sd.meta["agent"] == "ql"]
        tutors = {}  # a tutor as stored -> its set-ups
        for sd in mine:
            if sd.meta["agent"] != "ql":
                tutors.setdefault(stored_tutor(sd), []).append(sd)
        groups = [(base, mine)] if len(mine) <= MAX_CURVES or len(tutors) < 2 else \
            [(f"{base}, tutor {tutor_name(group[0]) or tutor_description(group[0])}", plain + group)
             for group in tutors.values()]
        for name, group in groups:
            chunks = _packed(group)
            out += [(name + (f" ({i + 1} of {len(chunks)})" if len(chunks) > 1 else ""), c)
                    for i, c in enumerate(chunks)]
    return out


COLUMNS = 2  # panels side by side in one row, at most: wider would shrink the legends' text on the page


def curves(setups, all_setups, column: str, ylabel: str, scale: float = 1.0) -> str:
    import matplotlib.pyplot as plt
    rw = rewards(setups)
    col = colors(all_setups)
    panels = {reward: _panels([s for s in setups if s.reward == reward]) for reward in rw}
    wide = max(len(p) for p in panels.values())
    if wide == 1:  # one axes per reward, side by side
        shape, cells = (1, len(rw)), [(reward, 0, 0, i) for i, reward in enumerate(rw)]
    else:  # rows of at most COLUMNS panels per reward, a reward's first panel starting a row
        cols, cells, row = min(wide, COLUMNS), [], 0
        for reward in rw:
            n = -(-len(panels[reward]) // cols) * cols  # its rows' cells, the last row's empty ones switched off
            cells += [(reward, i, row + i // cols, i % cols) for i in range(n)]
            row += n // cols
        shape = (row, cols)
    fig, axes = plt.subplots(*shape, figsize=(7.5 * shape[1], 3.8 * shape[0]), squeeze=False, layout=LAYOUT)
    for reward, i, r, c in cells:
        ax = axes[r][c]
        if i >= len(panels[reward]):
            ax.set_axis_off()
            continue
        name, mine = panels[reward][i]
        both = len({sd.meta["integrator"] for sd in mine}) > 1  # then forward Euler's curves dashed
        for sd in mine:
            table = sd.episodes.pivot(index="episode", columns="session", values=column) * scale
            mean = table.mean(axis=1).rolling(WINDOW, min_periods=1).mean()
            spread = table.std(axis=1, ddof=1).fillna(0).rolling(WINDOW, min_periods=1).mean()
            ax.plot(mean.index, mean, color=col[sd.key], lw=1.2, label=sd.label,
                    ls="--" if both and sd.meta["integrator"] == "euler" else "-")
            lo, hi = mean - spread, mean + spread
            if column == "tutor_fraction":  # a share (times scale) cannot leave [0, scale]
                lo, hi = lo.clip(0, scale), hi.clip(0, scale)
            ax.fill_between(mean.index, lo, hi, color=col[sd.key], alpha=0.15, lw=0)
        lengths = sorted({sd.meta["episodes"] for sd in mine})
        title = f"reward: {reward}" + (f" · {name}" if name else "")
        if len(lengths) > 1:
            title += f"  (warning: set-ups of different lengths E = {', '.join(map(str, lengths))})"
        ax.set_title(title, fontsize=9, color="#8a4b00" if len(lengths) > 1 else "black")
        ax.set_xlabel("episode")
        ax.set_ylabel(ylabel)
        ax.legend(**LEGEND)
    fig.suptitle(f"{ylabel}: moving average over {WINDOW} episodes of the mean over sessions, ± 1 sd across "
                 "sessions", fontsize=10)
    return png(fig)


def _rows_heights(setups, rw) -> list[float]:
    """Inches of each row of panels of a figure with one row per reward, each listing that reward's set-ups down its
    y axis (a reward of few set-ups gets a short row: the same space per set-up in every row)."""
    return [0.26 * len([sd for sd in setups if sd.reward == reward]) + 1.3 for reward in rw]


def _filled(integrator: str) -> bool:
    """The tutor study's marker fill: filled for Gym's semi-implicit integrator, hollow for the others."""
    return integrator == "semi_implicit"


def _rows_axis(ax, labels: list[str], show: bool) -> None:
    """Set-ups down the y axis, the first at the top."""
    ax.set_yticks(range(len(labels)))
    ax.set_yticklabels(labels if show else [], fontsize=8)
    ax.set_ylim(len(labels) - 0.5, -0.5)


def points(setups, summary: pd.DataFrame, columns: list[str]) -> str:
    """Mean over sessions with its 95% bootstrap interval, one row per set-up (names never overlap), on an axis
    fitted to the data (metrics can be negative: bars from 0 would hide every difference); the baseline's mean as a
    dashed line; filled where Welch's test finds a difference."""
    import matplotlib.pyplot as plt
    from matplotlib.transforms import blended_transform_factory
    rw = rewards(setups)
    col = colors(setups)
    rows = _rows_heights(setups, rw)
    fig, axes = plt.subplots(len(rw), len(columns), figsize=(3.6 * len(columns) + 1.8, sum(rows)), squeeze=False,
                             layout=LAYOUT, height_ratios=rows)
    for r, reward in enumerate(rw):
        for c, metric in enumerate(columns):
            ax = axes[r][c]
            m = METRIC[metric]
            part = summary[(summary.reward == reward) & (summary.metric == metric)].reset_index(drop=True)
            ax.set_title(f"{m.label} ({reward}), {m.better} is better", fontsize=9)
            if part["mean"].isna().all():
                ax.text(0.5, 0.5, f"no session has a value\n({m.missing or 'n/a'})", ha="center", va="center",
                        transform=ax.transAxes, fontsize=8, color="#8a4b00")
                ax.set_axis_off()
                continue
            side = blended_transform_factory(ax.transAxes, ax.transData)
            for y, row in part.iterrows():
                if np.isnan(row["mean"]):
                    ax.text(0.02, y, "no value", transform=side, va="center", fontsize=7, color="#8a4b00")
                    continue
                lo = row["ci_low"] if not np.isnan(row["ci_low"]) else row["mean"]
                hi = row["ci_high"] if not np.isnan(row["ci_high"]) else row["mean"]
                colour = col[row["key"]]
                ax.errorbar([row["mean"]], [y], xerr=[[row["mean"] - lo], [hi - row["mean"]]], fmt="o",
                            color=colour, mfc=colour if row["significant"] else "white", capsize=3, ms=5)
                if row["n_value"] < row["n"]:
                    ax.text(1.0, y, f" {row['n_value']}/{row['n']}", transform=side, va="center", fontsize=7,
                            color="#8a4b00")
                if row["comparison"] == "baseline":
                    ax.axvline(row["mean"], color="#999", ls="--", lw=0.8, zorder=0)
            _rows_axis(ax, list(part.label), c == 0)
            ax.tick_params(axis="x", labelsize=7)
            ax.set_xlabel(f"{m.label} [{m.unit}]" if m.unit else m.label, fontsize=8)
            ax.margins(x=0.15)
    fig.suptitle("mean over sessions with its 95% bootstrap interval; dashed: the untutored baseline; " + SIGNIFICANT
                 + "; k/n at the right: only k of n sessions have a value", fontsize=9)
    return png(fig)


def robustness(setups) -> str | None:
    """Per reward: the share of (set-up, session) pairs reaching the goal, and k_g and e_g where they do, one row per
    set-up (names never overlap)."""
    import matplotlib.pyplot as plt
    frames = []
    for sd in setups:
        rob = sd.control[sd.control.setup != "nominal"]
        if len(rob):
            frames.append(rob.assign(label=sd.label, reward=sd.reward, key=sd.key))
    if not frames:
        return None
    df = pd.concat(frames)
    rw = rewards(setups)
    col = colors(setups)
    rows = _rows_heights(setups, rw)
    fig, axes = plt.subplots(len(rw), 3, figsize=(14, sum(rows)), squeeze=False, layout=LAYOUT, height_ratios=rows)
    for r, reward in enumerate(rw):
        part = df[df.reward == reward]
        mine = [sd for sd in setups if sd.reward == reward]
        labels = [sd.label for sd in mine]
        share = part.groupby("key", sort=False).goal.mean().reindex([sd.key for sd in mine]) * 100
        ax = axes[r][0]
        ax.barh(range(len(share)), share.values, color=[col[sd.key] for sd in mine])
        _rows_axis(ax, labels, True)
        ax.set_xlim(0, 100)
        ax.set_xlabel("(set-up, session) pairs reaching the goal [%]", fontsize=8)
        ax.set_title(f"robustness: goal reached ({reward})", fontsize=9)
        for ax, column, name in ((axes[r][1], "k_g", "k_g [steps]"),
                                 (axes[r][2], "e_g_over_xmax", "e_g / x_max [fraction of x_max]")):
            data = [part[(part.key == sd.key) & part.goal][column].dropna().to_numpy(dtype=float) for sd in mine]
            ax.set_title(f"{name.split(' [')[0]} where the goal is reached ({reward})", fontsize=9)
            if not any(len(d) for d in data):
                ax.text(0.5, 0.5, "no robustness set-up reaches the goal", ha="center", va="center",
                        transform=ax.transAxes, fontsize=8, color="#8a4b00")
                ax.set_axis_off()
                continue
            shown = [d if len(d) else np.array([np.nan]) for d in data]
            ax.boxplot(shown, positions=range(len(shown)), orientation="horizontal", showfliers=False, widths=0.6)
            _rows_axis(ax, labels, False)
            ax.tick_params(axis="x", labelsize=7)
            ax.set_xlabel(name, fontsize=8)
    return png(fig)


def trajectories(setups, state: list[str] | None = None) -> str:
    """Small multiples: one row per set-up, one column per state variable and the input."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    from .load import plant_of
    plants = [plant_of(sd) for sd in setups]
    labels = {k: v for p in plants for k, v in p.labels.items()}  # the plants' names and units
    columns = list(dict.fromkeys([*(state or [n for p in plants for n in p.state]), "u"]))
    col = colors(setups)
    fig, axes = plt.subplots(len(setups), len(columns), figsize=(4.2 * len(columns), 1.5 * len(setups) + 1.0),
                             squeeze=False, sharex=True, layout=LAYOUT)
    for r, sd in enumerate(setups):
        tr = sd.trajectories[sd.trajectories.session == 0]
        for c, name in enumerate(columns):
            ax = axes[r][c]
            if name in tr:  # a plant without this state variable: the panel stays empty
                ax.plot(tr.k, tr[name], color=col[sd.key], lw=1)
            ax.tick_params(labelsize=7)
            ax.yaxis.set_major_locator(MaxNLocator(3))
            if r == 0:
                ax.set_title(labels.get(name, name), fontsize=9)
        axes[r][0].set_ylabel(f"{sd.label}\n({sd.reward})", fontsize=7, rotation=0, ha="right", va="center")
    for c in range(len(columns)):
        axes[-1][c].set_xlabel("step k")
    fig.suptitle("nominal greedy rollout of session 0's learned policy", fontsize=10)
    return png(fig)


def tutor_study(effects: pd.DataFrame) -> str | None:
    """Set-up minus its untutored baseline against how often the tutor alone reaches the goal: one panel per metric;
    colour: the scheme (and omega); marker: the tutor; filled: Gym's integrator, hollow: forward Euler."""
    import matplotlib.pyplot as plt
    import seaborn as sns
    if effects.empty or effects.tutor.nunique() < 2:
        return None
    metrics_ = list(dict.fromkeys(effects.metric))
    fig, axes = plt.subplots(1, len(metrics_), figsize=(6.5 * len(metrics_), 4.4), squeeze=False, layout=LAYOUT)
    schemes = list(dict.fromkeys(sorted(effects.scheme)))
    palette = dict(zip(schemes, sns.color_palette("tab10", max(3, len(schemes)))))
    tutors = list(dict.fromkeys(effects.tutor))
    marks = dict(zip(tutors, "osD^vP*X"))
    for ax, metric in zip(axes[0], metrics_):
        part = effects[effects.metric == metric]
        m = METRIC[metric]
        if part["diff"].isna().all():  # e.g. every session censored: no E_t to compare
            ax.text(0.5, 0.5, f"no set-up and baseline both have values\n({m.missing or 'n/a'})", ha="center",
                    va="center", transform=ax.transAxes, fontsize=8, color="#8a4b00")
            ax.set_title(f"{m.label}: set-up minus its baseline", fontsize=9)
            ax.set_axis_off()
            continue
        for r in part.itertuples():
            if np.isnan(r.diff):
                continue
            lo = r.diff - (r.ci_low if not np.isnan(r.ci_low) else r.diff)
            hi = (r.ci_high if not np.isnan(r.ci_high) else r.diff) - r.diff
            colour = palette[r.scheme]
            # a small offset per scheme keeps points of one competence apart
            x = 100 * r.competence + (schemes.index(r.scheme) - (len(schemes) - 1) / 2) * 0.8
            ax.errorbar([x], [r.diff], yerr=[[lo], [hi]], fmt=marks[r.tutor], color=colour, capsize=2, ms=6,
                        mfc=colour if _filled(r.integrator) else "white", alpha=0.9)
        ax.axhline(0, color="#999", lw=0.8, ls="--")
        # the whole range of a share, whatever the tutors reach: no tick past 100% for the offsets' sake
        ax.set_xlim(-5 - 0.4 * len(schemes), 105 + 0.4 * len(schemes))
        ax.set_xticks(range(0, 101, 20))
        ax.set_xlabel("tutor alone reaches the goal [% of nominal + design starts]; the schemes side by side")
        ax.set_ylabel(f"{m.label} minus baseline [{m.unit}]")
        ax.set_title(f"{m.label}: set-up minus its baseline ({m.better} is better)\n95% bootstrap interval",
                     fontsize=9)
    handles = [plt.Line2D([], [], color=c, marker="o", ls="", label=n) for n, c in palette.items()]
    # a tutor by its name (its description is the tutor-alone table's)
    handles += [plt.Line2D([], [], color="#555", marker=mk, ls="", label=f"tutor {t.split(' (')[0]}")
                for t, mk in marks.items()]
    for (plant, integrator), _ in effects.groupby(["plant", "integrator"], sort=True):  # the marker fill, as drawn
        filled = _filled(integrator)
        handles.append(plt.Line2D([], [], color="#555", marker="o", mfc="#555" if filled else "white", ls="",
                                  label=f"{plant}: {INTEGRATORS.get(integrator, integrator)} "
                                        f"({'filled' if filled else 'hollow'})"))
    # below the panels, so that long names take no width from them
    fig.legend(handles=handles, loc="outside lower center", ncol=min(4, len(handles)), fontsize=7, frameon=False)
    return png(fig)


def effects_forest(effects: pd.DataFrame) -> str | None:
    """Each tutored set-up minus its untutored baseline (the same learner alone), with the 95% stratified bootstrap
    interval: which configuration makes the tutor help (left of 0 for E_t, right of 0 for J_avg) and which hurt."""
    import matplotlib.pyplot as plt
    if effects.empty:
        return None
    metrics_ = list(dict.fromkeys(effects.metric))
    labels = list(dict.fromkeys(f"{r.label} ({r.reward})" for r in effects.itertuples()))
    fig, axes = plt.subplots(1, len(metrics_), figsize=(6.2 * len(metrics_), 0.32 * len(labels) + 1.6),
                             squeeze=False, sharey=True, layout=LAYOUT)
    for ax, metric in zip(axes[0], metrics_):
        part = effects[effects.metric == metric]
        for r in part.itertuples():
            y = labels.index(f"{r.label} ({r.reward})")
            if np.isnan(r.diff):
                ax.text(0, y, "n/a", va="center", fontsize=7, color="#8a4b00")
                continue
            lo = r.diff - (r.ci_low if not np.isnan(r.ci_low) else r.diff)
            hi = (r.ci_high if not np.isnan(r.ci_high) else r.diff) - r.diff
            significant = not np.isnan(r.ci_low) and (r.ci_low > 0 or r.ci_high < 0)
            ax.errorbar([r.diff], [y], xerr=[[lo], [hi]], fmt="o", capsize=2, ms=4,
                        color="#1f77b4" if significant else "#999")
        ax.axvline(0, color="#555", lw=0.8, ls="--")
        m = METRIC[metric]
        ax.set_xlabel(f"{m.label} minus baseline [{m.unit}] ({m.better} is better)", fontsize=8)
        ax.set_yticks(range(len(labels)))
        ax.set_yticklabels(labels, fontsize=7)
        ax.invert_yaxis()
    fig.suptitle("set-up minus its untutored baseline of the same configuration: mean difference over sessions, 95% "
                 "stratified bootstrap interval (blue: the interval excludes 0)", fontsize=9)
    return png(fig)


def search(record: dict) -> str:
    """A search's trials: with one objective, its value against each searched key (log axis for a log range), the
    best trial marked; with two, E_t against the goal share, the Pareto front joined and marked."""
    import matplotlib.pyplot as plt

    from ..search import marked_best

    trials, objectives, best = record["trials"], list(record["settings"]["objectives"]), marked_best(record)
    on_front = [t["key"] in best for t in trials]
    if len(objectives) == 2:
        fig, ax = plt.subplots(figsize=(5.2, 3.6), layout=LAYOUT)
        x = np.array([t["values"]["E_t"] for t in trials])
        y = np.array([t["values"]["goal_share"] for t in trials])
        front = np.array(on_front)
        ax.scatter(x[~front], y[~front], s=18, color="0.6", label="trial")
        order = np.argsort(x[front])
        ax.plot(x[front][order], y[front][order], "o-", color="C3", ms=6, label="Pareto front")
        ax.set_xlabel("E_t (episodes; lower is better)")
        ax.set_ylabel("goal share of the robustness rollouts")
        ax.legend(**LEGEND)
    else:
        o = objectives[0]
        keys = list(record["settings"]["space"])
        fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.4), squeeze=False, layout=LAYOUT)
        for ax, k in zip(axes[0], keys):
            v = [t["params"][k] for t in trials]
            numeric = all(isinstance(a, int | float) and not isinstance(a, bool) for a in v)
            xs = np.array(v, dtype=float) if numeric else np.array([str(a) for a in v])
            ys = np.array([t["values"][o] for t in trials])
            mark = np.array(on_front)
            ax.scatter(xs[~mark], ys[~mark], s=18, color="0.6", label="trial")
            ax.scatter(xs[mark], ys[mark], s=50, color="C3", marker="*", label="best")
            if "log" in record["settings"]["space"][k] and numeric:
                ax.set_xscale("log")
            ax.set_xlabel(k)
            ax.set_ylabel(o + (" (episodes; lower is better)" if o == "E_t" else ""))
        axes[0][-1].legend(**LEGEND)
    fig.suptitle(f"{record['label']} ({record['reward']}, {record['integrator']}): {len(trials)} trials of "
                 f"{record['sessions']} sessions", fontsize=9)
    return png(fig)
