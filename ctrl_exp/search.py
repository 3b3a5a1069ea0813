"""Search a set-up's parameters with Optuna instead of gridding them (docs/search.md).

A job with ``search.trials`` > 0 is a search. Optuna's sampler, seeded with ``search.seed``, asks for values of the
keys of ``search.space`` (each a range in Hydra's sweep grammar); a trial is the job's set-up with those values, a
set-up of its own in the store, computed with its S sessions as any set-up (or served stored), and Optuna is told its
objectives as read back from the store. The values told are the stored bits, so the same search asks the same trials
again: a rerun after an interruption serves every finished trial stored and goes on from there.

After the last trial, the best set-up (with two objectives, every set-up of the Pareto front) is measured on fresh
sessions S ... S + confirm - 1: its interval does not come from the draw that picked it.

The objectives, per session and then averaged over the sessions:
- ``E_t`` (minimised): the learning episode E_t, a censored session (never settled) counted as E + 1;
- ``goal_share`` (maximised): the share of the robustness design's greedy rollouts that reach the goal.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa

from . import identity, spec, store
from .errors import ConfigError, check, integer

OBJECTIVES = {"E_t": "minimize", "goal_share": "maximize"}
# settings that change the numbers but not the set-up an objective is about: its seed, its sizes, how it is measured
NOT_SEARCHED = ("seed", "episodes", "steps", "robustness.setups", "robustness.seed", "robustness.perturbation",
                "metrics.eta_fraction", "metrics.n_minus")
SAMPLERS = ("tpe", "random", "nsga2")


@dataclass(frozen=True)
class Dimension:
    """One searched key: its Optuna distribution's kind and bounds, as written in search.space."""
    key: str  # the dotted config key (tutor.k.0: the list's first item)
    written: str  # as in search.space (Hydra's sweep grammar)
    kind: str  # float, int, choice
    low: float | None = None
    high: float | None = None
    log: bool = False
    step: int | None = None
    choices: tuple = ()

    def distribution(self):
        import optuna

        if self.kind == "choice":
            return optuna.distributions.CategoricalDistribution(list(self.choices))
        if self.kind == "int":
            return optuna.distributions.IntDistribution(int(self.low), int(self.high), log=self.log,
                                                        step=self.step or 1)
        return optuna.distributions.FloatDistribution(float(self.low), float(self.high), log=self.log)

    def extremes(self) -> list:
        """The values the checks try before anything runs: a range's ends, every choice (the allowed ranges of the
        settings are intervals, so a range whose ends are allowed is allowed throughout)."""
        return list(self.choices) if self.kind == "choice" else [self.low, self.high]


@dataclass(frozen=True)
class Search:
    trials: int
    space: tuple[Dimension, ...]
    objectives: tuple[str, ...]
    sampler: str
    sampler_options: dict = field(default_factory=dict)
    seed: int = 0
    confirm: int = 10

    @property
    def directions(self) -> list[str]:
        return [OBJECTIVES[o] for o in self.objectives]

    def make_sampler(self):
        """Optuna's sampler with search.sampler_options; an option Optuna refuses is one line naming it."""
        import optuna

        cls = {"tpe": optuna.samplers.TPESampler, "random": optuna.samplers.RandomSampler,
               "nsga2": optuna.samplers.NSGAIISampler}[self.sampler]
        try:
            return cls(seed=self.seed, **self.sampler_options)
        except (TypeError, ValueError) as err:
            what = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise ConfigError("search.sampler_options", self.sampler_options, "", message=(
                f"search.sampler_options={json.dumps(self.sampler_options)} is not allowed: Optuna's "
                f"{cls.__name__} refuses it ({what})")) from None

    def described(self) -> dict:
        return {"trials": self.trials, "space": {d.key: d.written for d in self.space},
                "objectives": list(self.objectives), "sampler": self.sampler,
                "sampler_options": self.sampler_options, "seed": self.seed, "confirm": self.confirm}


def _dimension(key: str, written) -> Dimension:
    """search.space.<key>: Hydra's interval(a, b) (floats), tag(log, interval(a, b)), tag(int, interval(a, b)),
    range(a, b[, step]) (integers a ... b - 1, as Hydra lists them) or choice(x, y, ...)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import ChoiceSweep, IntervalSweep, RangeSweep
    from hydra.errors import HydraException

    name = f"search.space.{key}"
    allowed = ("interval(a, b), tag(log, interval(a, b)), tag(int, interval(a, b)), range(a, b[, step]) or "
               "choice(x, y, ...), in Hydra's sweep grammar")
    check(isinstance(written, str), name, written, allowed)
    try:
        (o,) = OverridesParser.create().parse_overrides([f"{key}={written}"])
    except HydraException:
        raise ConfigError(name, written, allowed) from None
    v = o.value()
    if isinstance(v, IntervalSweep):
        tags = set(v.tags)
        check(tags <= {"log", "int"}, name, written, f"{allowed} (tags: log, int)")
        lo, hi = v.start, v.end
        check(all(isinstance(x, int | float) and math.isfinite(x) for x in (lo, hi)) and lo < hi, name, written,
              "an interval(a, b) of finite numbers with a < b")
        check("log" not in tags or lo > 0, name, written, "a log interval of numbers > 0")
        if "int" in tags:
            check(float(lo).is_integer() and float(hi).is_integer(), name, written, "tag(int, interval(a, b)) "
                  "with integer ends")
            return Dimension(key, written, "int", int(lo), int(hi), log="log" in tags)
        return Dimension(key, written, "float", float(lo), float(hi), log="log" in tags)
    if isinstance(v, RangeSweep):
        ints = all(isinstance(x, int) or float(x).is_integer() for x in (v.start, v.stop, v.step))
        check(ints and v.step > 0 and v.start < v.stop, name, written, "range(a, b[, step]) of integers with a < b "
              "and step > 0 (for numbers between, interval(a, b))")
        last = int(v.start) + (int(v.stop) - int(v.start) - 1) // int(v.step) * int(v.step)
        return Dimension(key, written, "int", int(v.start), last, step=int(v.step))
    if isinstance(v, ChoiceSweep):
        values = tuple(v.list)
        check(len(values) >= 1 and all(isinstance(x, bool | int | float | str) or x is None for x in values), name,
              written, "choice(x, y, ...) of numbers, strings, true/false or null")
        check(len(set(map(repr, values))) == len(values), name, written, "choice(...) of distinct values")
        return Dimension(key, written, "choice", choices=values)
    raise ConfigError(name, written, allowed)


def settings(c: dict) -> Search | None:
    """The search section of config c, checked (every key, also with search.trials = 0); None with search.trials = 0
    (no search)."""
    from .config import _section

    q = _section(c, "search")
    trials = spec.checked("search.trials", q.get("trials"))
    space = q.get("space")
    check(isinstance(space, dict), "search.space", space, "a mapping of config keys to ranges, e.g. "
          "++search.space.omega='tag(log, interval(0.001, 0.2))'")
    check(trials > 0 or not space, "search.trials", trials, "an integer >= 1 with search.space set (the search's "
          "trials; with hydra/sweeper=optuna, hydra.sweeper.n_trials): a space without trials searches nothing")
    check(bool(space) or trials == 0, "search.space", space, "at least one range with search.trials > 0, e.g. "
          "++search.space.omega='tag(log, interval(0.001, 0.2))'")
    dims = tuple(_dimension(k, v) for k, v in spec.dotted(space).items())
    objectives = q.get("objectives")
    check(isinstance(objectives, list) and 1 <= len(objectives) <= 2 and len(set(objectives)) == len(objectives)
          and all(o in OBJECTIVES for o in objectives), "search.objectives", objectives,
          f"a list of one or two of {list(OBJECTIVES)}")
    sampler = q.get("sampler")
    check(sampler in SAMPLERS, "search.sampler", sampler, f"one of {list(SAMPLERS)}")
    options = q.get("sampler_options")
    check(isinstance(options, dict), "search.sampler_options", options, "a mapping of Optuna sampler arguments")
    check("seed" not in options, "search.sampler_options.seed", options.get("seed"), "no value here: the sampler's "
          "seed is search.seed")
    confirm = spec.checked("search.confirm", q.get("confirm"))
    check(confirm != 1, "search.confirm", confirm, "0 (no re-measurement) or an integer in [2, 10000] (fresh "
          "sessions for the best set-up's interval)")
    sampler_seed = spec.checked("search.seed", q.get("seed"))
    if trials == 0:
        return None
    check("goal_share" not in objectives or integer("robustness.setups", c["robustness"]["setups"], 0) > 0,
          "search.objectives", objectives, "E_t alone with robustness.setups=0 (goal_share is the robustness "
          "design's share of rollouts that reach the goal)")
    s = Search(trials=trials, space=dims, objectives=tuple(objectives), sampler=sampler,
               sampler_options=dict(options), seed=sampler_seed, confirm=confirm)
    s.make_sampler()  # a sampler setting Optuna refuses: here, before anything runs
    check_space(c, s)
    return s


def check_one_set_up(configs: list[dict]) -> None:
    """A search varies one set-up: a job of several (a grid) with search.trials > 0 is one line."""
    trials = (configs[0].get("search") or {}).get("trials")
    check(not (trials and len(configs) > 1), "search.trials", trials, "0 in a job of several set-ups (a grid): a "
          "search varies one set-up; pick one with cell=<index>, or leave the grid out")


def _step(node, part: str):
    """One part of a dotted key into a config node: a section's key, or a list's index (tutor.k.0)."""
    return node[int(part)] if isinstance(node, list) else node[part]


def with_values(c: dict, values: dict) -> dict:
    """Config c with the searched keys set (tutor.k.0: the first item of tutor.k's list)."""
    out = copy.deepcopy(c)
    for key, v in values.items():
        *path, last = key.split(".")
        node = out
        for part in path:
            node = _step(node, part)
        node[int(last) if isinstance(node, list) else last] = v
    return out


def check_space(c: dict, search: Search) -> None:
    """Every searched key is a setting of the set-up that it reads and that changes its numbers, and every value the
    range may give is allowed: one line naming search.space.<key> otherwise, before anything runs."""
    from .config import build_setup, unread

    build_setup(c)  # the set-up's own mistakes first, as themselves
    for d in search.space:
        name = f"search.space.{d.key}"
        node = c
        try:
            for part in d.key.split("."):
                node = _step(node, part)
        except (KeyError, IndexError, ValueError, TypeError):
            raise ConfigError(name, d.written, "", message=(
                f"{name}={d.written} is not allowed: expected a key of the set-up's config ({d.key} is not one; "
                "a list's item is key.<index>, e.g. tutor.k.0)")) from None
        check(not isinstance(node, dict | list), name, d.written, f"a key with one value ({d.key} is a "
              f"{'section' if isinstance(node, dict) else 'list'}: search one of its items)")
        setting = spec.find(_spec_key(d.key))
        check(setting is not None and setting.identity != spec.RUN and setting.key not in NOT_SEARCHED, name,
              d.written, "a setting of the set-up's learner, tutor, reward or plant (seeds, sizes, the robustness "
              "design and run flags are not searched: they change what the objectives measure)")
        why = unread(c, d.key)
        check(why is None, name, d.written, f"a key this set-up reads (it needs {why})")
        for v in d.extremes():
            try:
                build_setup(with_values(c, {d.key: v}))
            except ConfigError as err:
                raise ConfigError(name, d.written, "", message=(
                    f"{name}={d.written} is not allowed: {d.key}={v!r} is inside it, and there {err}")) from None


def _spec_key(key: str) -> str:
    """The declared setting of a dotted key: tutor.k.0 is tutor.k's item."""
    parts = key.split(".")
    while parts and parts[-1].isdigit():
        parts.pop()
    return ".".join(parts)


def name_of(base_key: str, search: Search) -> str:
    """The search's record name: its set-up's key and what it searches (another space, sampler or seed: another
    record). Not its trials or fresh sessions: the sampler asks the same first trials whatever their number, so a
    search run again with more trials extends the same search, and its record replaces the shorter one's."""
    described = {k: v for k, v in search.described().items() if k not in ("trials", "confirm")}
    text = json.dumps(described, sort_keys=True)
    return f"{base_key}-{hashlib.sha256(text.encode()).hexdigest()[:10]}"


def per_session(setup_dir, sessions: list[int], episodes: int, robustness_setups: int) -> dict[str, np.ndarray]:
    """Each session's objectives, read back from the store: E_t (censored: E + 1) and the robustness goal share
    (NaN without a robustness design)."""
    from .runner import session_metrics

    rows = session_metrics(setup_dir, sessions, episodes)
    e_t = np.array([episodes + 1.0 if r["censored"] else r["E_t"] for r in rows])
    share = np.full(len(sessions), math.nan)
    if robustness_setups:
        per = 1 + robustness_setups  # the nominal start, then the design's rows, session after session
        control = store.read_session_columns(setup_dir, "control", {"session": pa.int32(), "goal": pa.bool_()},
                                             sessions)
        if len(control["goal"]) != per * len(sessions):
            raise store.StoreError(setup_dir, f"its control tables are not {per} rows a session; {store._DAMAGED}")
        share = control["goal"].reshape(len(sessions), per)[:, 1:].mean(axis=1)
    return {"E_t": e_t, "goal_share": share}


def _text(values: dict) -> str:
    return ", ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}" for k, v in values.items())


def _summary(objectives: tuple[str, ...], obj: dict[str, np.ndarray], episodes: int) -> str:
    parts = []
    for o in objectives:
        if o == "E_t":
            censored = int((obj["E_t"] > episodes).sum())
            counted = f" ({censored}/{len(obj['E_t'])} censored, counted {episodes + 1})" if censored else ""
            parts.append(f"E_t {obj['E_t'].mean():.1f}{counted}")
        else:
            parts.append(f"goal share {obj['goal_share'].mean():.3f}")
    return ", ".join(parts)


def run(p, configs: list[dict], multirun: bool, job: int | None) -> list:
    """Run the search of plan p (its job's one set-up, configs[0], with search.space's keys set by each trial); write
    its record to <results_dir>/.search/<name>.json; return the trials' set-up folders."""
    import dataclasses

    import optuna

    from .config import build_setup
    from .runner import _compute, _result_lines, _say
    from .stats import bootstrap_ci

    search: Search = p.opts.search
    check_one_set_up(configs)
    c = configs[0]
    n, total = p.opts.sessions, search.trials
    base_key = next(k for k in p.setups if k not in p.baselines)
    base = p.setups[base_key]
    label = base.label.split(" ω=")[0] if any(d.key == "omega" for d in search.space) else base.label  # omega: not run
    # which search a line is of (a preset runs several: experiment=omega_search, per reward and integrator)
    of = f"{label} ({base.reward.name}, {base.plant.integrator})"
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(directions=search.directions, sampler=search.make_sampler())
    distributions = {d.key: d.distribution() for d in search.space}
    baselines = {k: p.setups[k] for k in p.baselines}  # computed with the first trial, then stored
    forced: set[str] = set()  # force=true recomputes a trial's set-up once, not each time it is asked again
    trials, keys = [], {}
    for i in range(total):
        trial = study.ask(distributions)
        values = dict(trial.params)
        setup = build_setup(with_values(c, values))
        k = identity.key(setup, identity.of(setup, p.opts.seed, p.opts.robustness))
        keys[k] = setup
        tp = dataclasses.replace(p, setups={k: setup, **(baselines if i == 0 else {})},
                                 baselines=set(baselines) if i == 0 else set(), force=p.force and k not in forced)
        store.check_slot(p.results_dir, k, tp.force)
        tp.check_stored()
        computed = _compute(tp, multirun, job)
        forced.add(k)
        if i == 0:
            _result_lines(dataclasses.replace(tp, setups=dict(baselines)), computed, job)
        obj = per_session(p.results_dir / k, list(range(n)), setup.episodes, p.opts.robustness_setups)
        told = [float(obj[o].mean()) for o in search.objectives]
        study.tell(trial, told)
        origin = "computed" if computed.get(k) else "stored  "
        _say(f"trial {i + 1}/{total} of {of} {origin} {_text(values)}: "
             f"{_summary(search.objectives, obj, setup.episodes)}"
             f"  [{p.results_dir / k}]")
        trials.append({"number": i, "params": values, "key": k, "values": dict(zip(search.objectives, told))})
    best = [study.best_trial] if len(search.objectives) == 1 else sorted(study.best_trials, key=lambda t: t.number)
    best_keys = list(dict.fromkeys(trials[t.number]["key"] for t in best))
    # every trial scored the same (at small sizes: every session censored, E_t counted E + 1 in each): Optuna's
    # best is then its first trial, not a winner, and nothing says so but this
    tied = len(trials) > 1 and len({tuple(t["values"].values()) for t in trials}) == 1
    confirmed = {}
    if search.confirm:
        fresh = list(range(n, n + search.confirm))
        for k in best_keys:
            tp = dataclasses.replace(p, setups={k: keys[k]}, baselines=set(), force=False,
                                     opts=dataclasses.replace(p.opts, sessions=n + search.confirm))
            tp.check_stored()
            _compute(tp, multirun, job)
            obj = per_session(p.results_dir / k, fresh, keys[k].episodes, p.opts.robustness_setups)
            row = {}
            for o in search.objectives:
                lo, hi = bootstrap_ci(obj[o])
                row[o] = {"mean": float(obj[o].mean()), "ci95": [lo, hi], "values": obj[o].tolist()}
            confirmed[k] = row
            seen = next(t for t in trials if t["key"] == k)
            censored = int((obj["E_t"] > keys[k].episodes).sum()) if "E_t" in obj else 0
            counted = f" ({censored}/{len(fresh)} censored, counted {keys[k].episodes + 1})" if censored else ""
            what = ", ".join(f"{o} {row[o]['mean']:.4g} [95% CI {row[o]['ci95'][0]:.4g}, {row[o]['ci95'][1]:.4g}]"
                             + (counted if o == "E_t" else "") for o in search.objectives)
            saw = ", ".join(f"{o} {v:.4g}" for o, v in seen["values"].items())
            if len(search.objectives) == 1:
                which = f"every trial tied ({saw}): no best; the first," if tied else "best"
            else:  # tied, every trial is on the front, none better than another
                which = f"on the front (every trial tied: {saw})" if tied else "on the front"
            _say(f"{which} {_text(seen['params'])}: {what} on "
                 f"fresh sessions {store.ranges(fresh)} (the search saw {saw} on sessions "
                 f"{store.ranges(list(range(n)))})  [{p.results_dir / k}]")
    record = {"name": name_of(base_key, search), "base": base_key, "label": label,
              "sessions": n, "episodes": p.setups[base_key].episodes, "settings": search.described(),
              "directions": search.directions, "trials": trials, "best": best_keys, "tied": tied,
              "confirmed": confirmed,
              "baselines": sorted(baselines)}
    store.write_json(p.results_dir / SEARCH / f"{record['name']}.json", record)
    return [p.results_dir / k for k in keys]


def marked_best(record: dict) -> set[str]:
    """The keys a search's page and figure mark best (the Pareto front): none where every trial tied, whose "best"
    is Optuna's first trial, not a winner."""
    return set() if record.get("tied") else set(record["best"])


SEARCH = ".search"  # <results_dir>/.search/<name>.json: a search's trials, best set-ups and their re-measurement


def read_searches(results_dir) -> list[dict]:
    """The search records of a store, by name; a record that is not readable JSON is left out with a warning."""
    import logging
    from pathlib import Path

    out = []
    for path in sorted((Path(results_dir) / SEARCH).glob("*.json")):
        try:
            out.append(json.loads(path.read_text()))
        except (OSError, ValueError) as err:
            logging.getLogger(__name__).warning("skipped the search record %s: %s", path, err)
    return out


_SWEEPER_KEYS = {"n_trials": "trials", "objectives": "objectives", "sampler": "sampler", "seed": "seed",
                 "confirm": "confirm"}


def sweeper_job(arguments: list[str], sweeper: dict) -> list[str]:
    """The one job of ``hydra/sweeper=optuna``: the command line's plain overrides, each swept key as a range of
    search.space (an interval, a choice, a range; ``a,b`` is choice(a, b)), hydra.sweeper.params' ranges for the keys
    it does not sweep, and the sweeper's non-null settings as search.* (n_trials is search.trials). The preflight
    checks this job, and the sweeper launches it: one translation."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parsed = OverridesParser.create().parse_overrides(arguments)
    plain, space = [], {}
    for o in parsed:
        key = o.get_key_element().lstrip("+~")
        if o.is_sweep_override():
            value = o.input_line.split("=", 1)[1]
            space[key] = f"choice({value})" if o.is_choice_sweep() and not value.startswith("choice(") else value
        else:
            plain.append(o.input_line)
    for key, value in (sweeper.get("params") or {}).items():
        space.setdefault(key, str(value))
    from .pipeline import value as written  # a value as Hydra's override grammar reads it back

    job = list(plain)
    for name, setting in _SWEEPER_KEYS.items():
        value = sweeper.get(name)
        if value is not None:
            job = [line for line in job if line.split("=", 1)[0].lstrip("+~") != f"search.{setting}"]
            job.append(f"search.{setting}={written(value)}")
    for key, value in space.items():
        job.append(f"++search.space.{key}={written(value)}")
    return job
