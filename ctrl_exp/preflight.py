"""Check every job of a command line before Hydra launches anything.

A user mistake must end in one line naming the parameter, not in a traceback from a launcher's
worker after other jobs have started. So the command line's sweeps (and the sweeps an experiment
preset sets in ``hydra.sweeper.params``) are expanded here, and each distinct configuration is
composed with Hydra's compose API and validated in the parent process. Keys that cannot interact with
others (seeds, run flags) are checked value by value, so that a long seed sweep costs nothing.
A multirun through the cores launcher has its pool's workers started here once the first job has passed
(``warm_pool``), and its sessions queued once every job has (``start_pool``): they compute while Hydra composes
the jobs again.
"""

from __future__ import annotations

import functools
import itertools
import json
import logging
import os
import re
import sys
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException, MissingConfigException, OverrideParseException
from hydra.types import RunMode
from omegaconf import open_dict
from omegaconf.errors import OmegaConfBaseException

from . import CONF_DIR, hydra_compat, pool
from .errors import ConfigError, check
from .spec import checked
from .spec import flags as run_flags

# flags after which Hydra does not run the app: leave those to Hydra
_HANDS_OFF = {"-h", "--help", "--hydra-help", "-c", "--cfg", "-i", "--info", "-p", "--package", "-sc",
              "--shell-completion", "--resolve", "--version", "--experimental-rerun"}
# Hydra's flags that take a value among choices ((choices, whether the value may be left out)), as its argparse has
_MODES = {"-c", "--cfg", "-i", "--info", "-sc", "--shell-completion"}  # with -m/--multirun and -r/--run
_CFG, _INFO = ("job", "hydra", "all"), ("all", "config", "defaults", "defaults-tree", "plugins", "searchpath")
_CHOICES = {"-c": (_CFG, False), "--cfg": (_CFG, False), "-i": (_INFO, True), "--info": (_INFO, True)}
_WITH_VALUE = {"-cp", "--config-path", "-cn", "--config-name", "-cd", "--config-dir"}
MAX_CONFIGS = 400  # distinct configurations composed and checked; a larger sweep is refused, not half-checked
CHECKED = False  # set when a preflight composed every job of this process's command line (see __main__.cli)
MODE_KNOWN, MODE = False, None  # hydra.mode as the command line's composition sets it (see __main__.cli)
# the command line's config as Hydra composes it for a run or a multirun's sweep (hydra_compat.run_config_known):
# (search path, config name, overrides, frozen config, Hydra's run mode)
RUN_CONFIG = None
# every set-up the command's jobs compute (with the baselines they add), checked by this process's preflight: key ->
# what its meta.json will say of it (identity, label, plant, reward). A job's result lines tell its set-ups apart
# from the command's others as the report would (runner._labels): "DQN (learner.tau=0.5)" and "DQN
# (learner.tau=1.0)" of two jobs, not "DQN" twice. Empty where the jobs run in other processes (joblib, Slurm)
COMMAND_SETUPS: dict[str, dict] = {}


def _bool(name, value):
    check(isinstance(value, bool), name, value, "true or false")


# keys whose values are valid or not on their own: checked per value, not per job of the product
INDEPENDENT = {**{name: functools.partial(checked, name) for name in ("seed", "robustness.seed")},
               **{name: functools.partial(_bool, name) for name in run_flags()}}

MAX_STEPS_PER_SETUP = 10**11


class Args:
    """The command line split into Hydra's flags and the overrides."""

    def __init__(self, args: list[str]):
        self.hands_off = False
        self.multirun = False
        self.config_name = None
        self.config_dir = None
        self.config_path = None
        self.unknown = None  # the first flag that is not Hydra's
        self.choices = None  # (flag, value, choices) of a flag given a value it does not take
        self.modes: list[str] = []  # Hydra takes one of --run, --multirun, --cfg, --info, --shell-completion
        self.overrides: list[str] = []
        rest = list(args)
        while rest:
            a, rest = rest[0], rest[1:]
            flag, eq, value = a.partition("=")
            if flag in _MODES:
                self.modes.append(flag)
            if flag in _CHOICES:  # argparse refuses another value with its usage: 8 lines
                choices, optional = _CHOICES[flag]
                if not eq:  # argparse takes the next word, also an override; a flag it leaves (optional value)
                    value = rest[0] if rest and not (optional and rest[0].startswith("-")) else ""
                    rest = rest[1:] if value else rest
                if value not in choices and (value or not optional):
                    self.choices = (flag, value, choices)
                self.hands_off = True
            elif flag in _HANDS_OFF:
                self.hands_off = True
            elif flag in ("-m", "--multirun"):
                self.multirun = True
                self.modes.append(flag)
            elif flag in ("-r", "--run"):  # a single run, as without -m
                self.modes.append(flag)
            elif flag in _WITH_VALUE:
                value, rest = (value, rest) if eq else (rest[0] if rest else "", rest[1:])
                if flag in ("-cn", "--config-name"):
                    self.config_name = value
                elif flag in ("-cd", "--config-dir"):
                    self.config_dir = value
                else:  # --config-path replaces conf/: a different app, leave it to Hydra
                    self.config_path, self.hands_off = value, True
            elif a.startswith("-"):
                self.unknown = a  # argparse would print its usage and the error: 8 lines
            else:
                self.overrides.append(a)


def _parser() -> OverridesParser:
    """Hydra's override parser, with its config loader where Hydra is initialised: ``glob()`` of a config group
    lists the group's options through it (as Hydra's basic sweeper's parser does)."""
    from hydra.core.global_hydra import GlobalHydra

    hydra = GlobalHydra.instance()
    return OverridesParser.create(config_loader=hydra.config_loader() if hydra.is_initialized() else None)


def _values(o) -> list[str]:
    """A sweep's values as override strings; an empty or unreadable sweep refused in one line (Hydra: an IndexError
    or ValueError traceback, or "Can only enumerate CHOICE and RANGE sweeps")."""
    def refused(allowed: str) -> ConfigError:  # the sweep echoed as written
        return ConfigError(o.get_key_element(), o.input_line.split("=", 1)[1], allowed,
                           message=f"{o.input_line} is not allowed: expected {allowed}")

    if o.get_key_element().lstrip("+~").startswith("search.space."):
        raise _search_range_unquoted(o)
    if o.is_interval_sweep():
        raise refused("choice(...), range(...), glob(...) or a,b,c: an interval is sampled by a search, not listed "
                      "by the basic sweeper: add hydra/sweeper=optuna (docs/search.md)")
    try:
        values = list(o.sweep_string_iterator())
    except (ValueError, HydraException) as err:
        raise refused(f"a sweep Hydra can list ({_one_line(err)})") from None
    if not values:
        raise refused("a sweep of at least one value")
    return values


def _search_range_unquoted(o) -> ConfigError:
    """search.space.<key>=interval(...) unquoted: Hydra reads it as a sweep of the key, not as the search's range."""
    key, value = o.input_line.split("=", 1)
    return ConfigError(o.get_key_element(), value, "", message=(
        f"{o.input_line} is not allowed: Hydra reads an unquoted range as a sweep; a search's range is a string, "
        f"quoted inside the shell's quotes: \"{key}='{value}'\""))


def _axes(overrides: list[str], sweeper_params: dict) -> list[tuple[str, list[str]]]:
    """(key, [override per value]) for every key, sweeps expanded; the command line wins over the preset's
    sweeper params (as in Hydra's basic sweeper)."""
    parser = _parser()
    parsed = parser.parse_overrides(overrides)
    seen: dict[str, str] = {}
    for o in parsed:
        k = o.get_key_element()
        if k in seen:
            raise ConfigError(k, o.input_line, "one value", message=(
                f"{k.lstrip('+~')} is given twice on the command line ({seen[k]}, {o.input_line}): give it once "
                "(Hydra would silently keep the later)"))
        seen[k] = o.input_line
        if k.startswith("hydra.sweeper.params.") and o.is_choice_sweep():  # Hydra fails on it with an assert
            inner = k[len("hydra.sweeper.params."):]
            raise ConfigError(k, o.input_line.split("=", 1)[1],
                              f"a quoted sweep, e.g. '{k}=\"{o.input_line.split('=', 1)[1]}\"', "
                              f"or the sweep itself: {inner}={o.input_line.split('=', 1)[1]}")
    params = dict(sweeper_params or {})
    axes = []
    for o in parsed:
        k = o.get_key_element()
        if k.startswith("hydra.sweeper.params."):
            params[k[len("hydra.sweeper.params."):]] = o.input_line.split("=", 1)[1].strip("'\"")
            continue
        if o.is_sweep_override():
            axes.append((k, [f"{k}={v}" for v in _values(o)]))
        else:
            axes.append((k, [o.input_line]))
    given = {k for k, _ in axes}
    for key, spec in params.items():
        if key in given:
            continue
        (o,) = parser.parse_overrides([f"{key}={spec}"])
        values = _values(o) if o.is_sweep_override() else [str(o.value())]
        axes.append((key, [f"{key}={v}" for v in values]))
    return axes


def job_overrides(args: list[str], sweeper_params: dict | None = None) -> list[list[str]] | None:
    """The override list of each distinct configuration the command line asks for (independent keys at
    their first value); None when Hydra must handle the command line alone."""
    a = Args(args)
    if a.hands_off:
        return None
    axes = _axes(a.overrides, sweeper_params or {})
    dependent = [(k, v) for k, v in axes if k not in INDEPENDENT]
    n = 1
    for _, values in dependent:
        n *= len(values)
    check(n <= MAX_CONFIGS, "sweep", f"{n} distinct configurations",
          f"at most {MAX_CONFIGS} to check before launching; split the sweep into several commands")
    first = [v[:1] for k, v in axes if k in INDEPENDENT]
    return [list(c) + [x[0] for x in first] for c in itertools.product(*(v for _, v in dependent))]


def copies(args: list[str], sweeper_params: dict | None = None) -> int:
    """How many jobs Hydra launches for each one job_overrides lists: the product of the independent keys' values
    (a seed sweep's jobs are one configuration to check, and as many jobs to compute)."""
    n = 1
    for key, values in _axes(Args(args).overrides, sweeper_params or {}):
        if key in INDEPENDENT:
            n *= len(values)
    return n


def _check_independent(args: list[str], sweeper_params: dict) -> None:
    parser = _parser()
    for key, values in _axes(Args(args).overrides, sweeper_params):
        if key in INDEPENDENT:
            for v in values:
                (o,) = parser.parse_overrides([v])
                INDEPENDENT[key](o.value())


def _one_line(err: Exception) -> str:
    if isinstance(err, OverrideParseException):  # its message: ANTLR's why (or a caret under the character), a link
        lines = err.message.splitlines()
        why = next((line for line in lines if line.strip() and not line.startswith(
            ("See https", "Error parsing override", "LexerNoViableAltException", "Error when parsing index"))
            and "^" not in line), None)  # (hydra-core 1.4 puts the line's place among the overrides first)
        caret = next((line.index("^") - len("LexerNoViableAltException: ") for line in lines if line.endswith("^")),
                     None)
        if why is None and caret is not None and 0 <= caret < len(err.override):
            why = f"it does not read {err.override[caret]!r} at position {caret + 1}"
        why = why or "it does not read this line"
        return (f"{err.override} is not allowed: expected key=value in Hydra's override grammar ({why}; "
                "https://hydra.cc/docs/1.2/advanced/override_grammar/basic)")
    if isinstance(err, MissingConfigException) and err.missing_cfg_file and "/" not in err.missing_cfg_file:
        configs = sorted(p.stem for p in CONF_DIR.glob("*.yaml"))  # the primary configs (-cn)
        return f"--config-name={err.missing_cfg_file} is not allowed: expected one of {configs}"
    if isinstance(err, MissingConfigException) and err.missing_cfg_file:
        group, _, name = err.missing_cfg_file.rpartition("/")
        # Hydra lists the options it knows (plugins' included) after "Available options in ..."
        lines = str(err).split("Available options", 1)[-1].splitlines()[1:]
        options_ = [line.strip() for line in itertools.takewhile(lambda x: x.startswith("\t"), lines)]
        return f"{group}={name} is not allowed: expected one of {options_}"
    text = [line.strip() for line in str(err).strip().splitlines() if line.strip()]
    if not text:
        return type(err).__name__
    # Hydra's messages put the what first and the why last ("Could not override 'x'. ... not in struct")
    return text[0] if len(text) == 1 else f"{text[0]} {text[-1]}"


def _as_written(err: ConfigError, args: list[str]) -> str:
    """The refusal with the value as the command line wrote it (omega=5, not omega=5.0; omega=true, not True;
    ++learner.tau=2, not learner.tau=2.0): where one override sets that key, on the command line or, for a job of a
    sweep, in that job's own overrides (learner.tau=2 of learner.tau=0.5,2), and the message begins with the parsed
    value."""
    from .config import key_of, parse_overrides

    parsed = f"{err.parameter}={err.value!r} "
    try:  # a sweep's refused value is its job's: not the line
        lines = [o.input_line for o in parse_overrides(getattr(err, "job", None) or Args(args).overrides)
                 if not o.is_delete() and not o.is_sweep_override() and key_of(o.input_line) == err.parameter]
    except Exception:  # noqa: BLE001 - the refusal as it is
        lines = []
    text = str(err)
    if len(lines) == 1 and text.startswith(parsed):
        return f"{lines[0]} {text[len(parsed):]}"
    return text


def _explained(err: Exception, args: list[str], config_name: str) -> str:
    """The one line for a failure of Hydra's or OmegaConf's: what the override met (_into_value), the keys there
    are (_not_in_config), else Hydra's own message in one line. The explanations compose the config again: where
    that fails too (another override Hydra cannot parse), Hydra's line stands."""
    a = Args(args)
    full_key = getattr(err, "full_key", None)
    if isinstance(err, OmegaConfBaseException) and full_key and "interpolation" in str(err).lower():
        from .config import key_of
        line = next((o for o in a.overrides if key_of(o) == full_key), None)
        why = str(err).strip().splitlines()[0]
        return f"{line} is not allowed: expected an interpolation that resolves ({why})" if line else \
            f"{full_key}: {why}"
    multiple = re.match(r"Multiple values for (\S+)\. To override", str(err))
    if multiple:
        line = next((o for o in a.overrides if o.startswith(f"+{multiple[1]}=")), f"+{multiple[1]}=...")
        return (f"{line} is not allowed: {multiple[1]} has an option already; expected another option with "
                f"{line.lstrip('+')}")
    if not isinstance(err, OverrideParseException):
        for explain in (lambda: _into_value(args, config_name), lambda: _not_in_config(err, args, config_name)):
            try:
                line = explain()
            except Exception:  # noqa: BLE001 - an explanation never hides the error it explains
                line = None
            if line:
                return line
    return _one_line(err)


def _search_path(a: Args) -> list[str]:
    """The override that puts a ``--config-dir`` other than conf/ on Hydra's search path (none for conf/ itself)."""
    if a.config_dir and Path(a.config_dir).resolve() != CONF_DIR.resolve():
        return [f"hydra.searchpath=[file://{Path(a.config_dir).resolve()}]"]
    return []


def _not_in_config(err: Exception, args: list[str], config_name: str) -> str | None:
    """Hydra's "Could not override 'x.y'" (a key the config does not have) as one line with the keys there are: the
    nearest one where it looks like a typo, else how to add it (a plus). None where it is another error, or where
    the config cannot be composed without that override either."""
    import difflib

    from omegaconf import DictConfig, OmegaConf

    from .config import GRID_KEYS, GROUPS, NOT_IN_STRUCT, SECTIONS, is_group_override, key_of

    found = NOT_IN_STRUCT.search(str(err))
    if not found or " not in " not in f"{err} {err.__cause__}":  # "not in struct", "not in 'JobConf'"
        return None
    key = found.group(1)
    a = Args(args)
    line = next((o for o in a.overrides if not o.startswith(("+", "~")) and key_of(o) == key), None)
    if line is None:
        return None
    extra = _search_path(a)
    parser = OverridesParser.create()
    rest = _others(a, line)

    def composed(overrides):
        return _composed(a, config_name, overrides, key)

    cfg = composed(rest)
    if cfg is None:
        return None
    parts, node, depth = key.split("."), cfg, 0
    while depth < len(parts) - 1 and isinstance(node.get(parts[depth]), DictConfig):
        node, depth = node[parts[depth]], depth + 1
    where = ".".join(parts[:depth])
    keys = set(node)
    # a swept config group's other options have keys too (-m tutor=paper,energy tutor.swich_angle=0.3)
    swept = [o for o in map(parser.parse_override, a.overrides) if o.is_sweep_override() and o.input_line != line
             and is_group_override(o.input_line) and where.split(".")[0] == o.key_or_group.split("/")[0]]
    choices = [f"{o.key_or_group}={v}" for o in swept for v in o.sweep_string_iterator()]
    # ... and so do the options a grid's cells choose (grid=[{agent: ql, learner: dqn}] learner.tau=0.5)
    group = where.split(".")[0]
    cells = cfg.get("grid") if group in set(GRID_KEYS) & set(GROUPS) else None
    choices += [f"{group}={cell[group]}" for cell in cells or () if isinstance(cell, DictConfig)
                and isinstance(cell.get(group), str)]
    for choice in dict.fromkeys(choices):
        other = composed([*rest, choice])
        picked = (OmegaConf.select(other, where) if where else other) if other is not None else None
        keys |= set(picked) if isinstance(picked, DictConfig) else set()
    keys = sorted(k for k in keys if where or k != "hydra")
    close = difflib.get_close_matches(parts[depth], keys, n=1)
    value = line.split("=", 1)[1]
    # ++ adds a key the chosen option of a group lacks (agent.state_threshold beside agent=pctql), and overrides it
    # in a grid's cells that have it (a plus there fails): where ctrl-exp knows the key, or in Hydra's own config
    known = (key.startswith("hydra.") and OmegaConf.get_type(node) is dict) or (  # not a structured config node
        config_name == "config" and len(parts) == 2 and parts[1] in SECTIONS.get(parts[0], ((), ()))[0])
    if known and not close and config_name == "config" and not parser.parse_override(line).is_sweep_override():
        refused = _added_refused(a.config_name or config_name, extra + rest, line)
        if refused:  # ++ would be refused too: that line at once (the key the set-up does not read, the plant's)
            return refused
    if parts[depth] in keys:  # another option of a swept group or grid cell has it: ++ adds it where it is missing
        among = "sweep" if swept else "grid's cells"
        hint = f"another option of the {among} has it: ++{key}={value} sets it there and adds it to the others"
    else:
        hint = f"is it a typo of {'.'.join([*parts[:depth], close[0]])}?" if close else \
            f"a key it does not have is added with ++ (add or override, also in a grid): ++{key}={value}" if known \
            else "is it a typo?"
    return f"{key}={value} is not allowed: expected a key of {where or 'the config'}: {keys} ({hint})"


def _composed(a: Args, config_name: str, overrides: list[str], key: str):
    """The command's config composed with these overrides (Hydra's own where ``key`` is one of its keys), or None
    where that fails too: then Hydra's own line (or that option's) stands."""
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), **hydra_compat.version_base(), job_name="preflight"):
            return compose(config_name=a.config_name or config_name, overrides=_search_path(a) + overrides,
                           return_hydra_config=key.startswith("hydra."))
    except Exception:  # noqa: BLE001
        return None


def _others(a: Args, line: str) -> list[str]:
    """The command's overrides but ``line`` and the sweeps (one job of the command, as far as composing goes)."""
    from .config import parse_overrides

    return [o.input_line for o in parse_overrides(a.overrides) if o.input_line != line and not o.is_sweep_override()]


def _into_value(args: list[str], config_name: str) -> str | None:
    """An override whose dotted key goes on into a list by a name or past its end (``tutor.k.foo=1``,
    ``tutor.k.5=1``) or into a single value as if it were a section (``learning.gamma.x=1``), as one line saying
    what is there and how to set it. Hydra says only "Error merging override", an int() message, or its
    "To append use +key" hint, which the checks then refuse. None where no override does that."""
    from omegaconf import OmegaConf

    from .config import is_group_override, key_of

    a = Args(args)
    for line in a.overrides:
        key = key_of(line)
        if line.startswith(("+", "~")) or "=" not in line or is_group_override(line) or "." not in key:
            continue
        parts = key.split(".")
        cfg = _composed(a, config_name, _others(a, line), key)
        if cfg is None:
            continue
        # plain dicts and lists, interpolations as written ("${...}") and "???" where a value is missing
        node, value = OmegaConf.to_container(cfg, resolve=False), line.split("=", 1)[1]
        for depth, part in enumerate(parts):
            where = ".".join(parts[:depth])
            if isinstance(node, list):
                if not (part.isdigit() and int(part) < len(node)):
                    whole = f"the whole list as {where}={json.dumps(node, default=str)}"
                    items = f"set one of them as {where}.0 to {where}.{len(node) - 1}, or {whole}" if node \
                        else f"set {whole.replace('[]', '[...]')}"
                    return f"{line} is not allowed: {where} is a list of {len(node)} item(s): {items}"
                node = node[int(part)]
            elif isinstance(node, dict):
                if part not in node:  # a key the config lacks: _not_in_config's case, or the checks'
                    break
                node = node[part]
            else:
                # Hydra's own values differ between this composition and the job's (hydra.job.name)
                shown = "" if key.startswith("hydra.") else f" ({json.dumps(node, default=str)})"
                return (f"{line} is not allowed: {where} is a single value{shown}, not a section: "
                        f"set it as {where}={value}")
    return None


def _added_refused(config_name: str, overrides: list[str], line: str) -> str | None:
    """What the checks would say of the command with ``++line`` in place of ``line``, where they refuse that key:
    None where they would take it (or refuse something else, which the command's own check then names)."""
    from .config import build_setup, key_of, reaches, setup_configs

    key = key_of(line)
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), **hydra_compat.version_base(), job_name="preflight"):
            added = [*overrides, f"++{line}"]
            configs = setup_configs(compose(config_name=config_name, overrides=added), added)
            for c in configs:
                build_setup(c)
    except ConfigError as err:
        return str(err) if err.parameter == key else None
    except Exception:  # noqa: BLE001 - another failure: the ++ hint stands
        return None
    whys = [reaches(c, line) for c in configs]
    return f"{line} is not allowed: it reaches no set-up of this command; expected {whys[0]}" if all(whys) else None


def check_sizes(c: dict, n_setups: int) -> str | None:
    """Refuse sizes that are surely typos; return an estimate line for long runs."""
    for name in ("sessions", "episodes", "steps"):  # bounded as declared (a larger value is surely a typo)
        value = c.get(name)
        if isinstance(value, int) and not isinstance(value, bool):
            checked(name, value)
    sessions = c["sessions"] if c["sessions"] != "auto" else (c.get("sequential") or {}).get("maximum", 0)
    steps = sessions * c["episodes"] * c["steps"]
    check(steps <= MAX_STEPS_PER_SETUP, "sessions x episodes x steps", steps,
          f"at most {MAX_STEPS_PER_SETUP:.0e} learning steps per set-up (days of computing)")
    per_step = pool.NS_PER_STEP_DQN if (c.get("learner") or {}).get("name") == "dqn" else pool.NS_PER_STEP
    seconds = steps * n_setups * per_step * 1e-9 / max(1, os.cpu_count() or 1)
    if seconds > 600:
        return (f"note: about {steps * n_setups:.2e} learning steps in {n_setups} set-up(s): "
                f"roughly {seconds / 3600:.1f} h on 2 cores of the reference machine")
    return None


class Validator:
    """What the runner would reject, checked without running anything; each distinct config once."""

    def __init__(self, command_line: list[str] | None = None):
        self.seen: set[str] = set()
        self.results_dirs: set[str] = set()
        self.notes: list[str] = []
        # the user's overrides by key (the command line's, a sweep's values included; not a preset's sweeper
        # params): each must reach a set-up of the command; key -> (the override as written, why not yet | None)
        from .config import key_of
        self.user = {key_of(o).removeprefix("hydra.sweeper.params."): o for o in command_line or []}
        self.reached: set[str] = set()
        self.unread: dict[str, str] = {}  # key -> why its first set-up does not read it
        self.grid = False
        self.setups: list[tuple] = []  # (set-up, its config): every distinct one, for the resources' estimate

    def __call__(self, cfg, overrides: list[str]) -> None:
        from .config import build_setup, key_of, options, reaches, setup_configs  # the engine, with a job to check
        from .search import check_one_set_up

        configs = setup_configs(cfg, overrides)
        check_one_set_up(configs)  # before the first set-up's checks, which would name a key a grid cell lacks
        options(configs[0])
        self.grid = self.grid or cfg.get("grid") is not None
        for o in overrides:
            k = key_of(o)
            if k in self.user and k not in self.reached:
                whys = [reaches(c, o) for c in configs]
                if all(whys):
                    self.unread.setdefault(k, whys[0])
                else:
                    self.reached.add(k)
        for c in configs:
            text = json.dumps({k: v for k, v in c.items() if k not in ("results_dir",)}, sort_keys=True,
                              default=str)
            if text in self.seen:
                continue
            self.seen.add(text)
            self.setups.append((build_setup(c), c))
            _note_setup(self.setups[-1][0], options(c), c.get("baseline", True))
        note = check_sizes(configs[0], len(configs))
        if note:
            self.notes.append(note)
        self.results_dirs.add(configs[0]["results_dir"])

    def resources(self) -> None:
        """The command's memory, estimated before anything is allocated: refused above memory_fraction of the
        machine's (one line with the estimate), a note above a gigabyte. Every distinct set-up's sessions count as
        held at once (a cores multirun queues all of them in one pool)."""
        from .config import options
        from .resources import check_memory, estimate

        if not self.setups:
            return
        total = estimate([], 0, 0, workers=0)
        for s, c in self.setups:
            o = options(c)
            total += estimate([s], o.sessions, o.robustness_setups, workers=0)
        note = check_memory(total.with_workers(min(os.cpu_count() or 1, total.sessions)),
                            self.setups[0][1].get("memory_fraction", 0.5))
        if note:
            self.notes.append(note)

    def finish(self) -> None:
        self.resources()
        # an override that no set-up of the command reads (in a grid or a sweep, one set-up that reads it is enough:
        # it reaches every set-up it applies to)
        for key, why in self.unread.items():
            if key not in self.reached:
                o = self.user[key]
                where = " (its grid sets each set-up's agent, reward and omega)" if self.grid else ""
                raise ConfigError(key, o.split("=", 1)[-1], why, message=(
                    f"{o} is not allowed: it reaches no set-up of this command{where}; expected {why}"))
        # last: a command refused for another reason must not create the results folder
        for d in sorted(self.results_dirs):
            path = Path(d)
            check(not path.exists() or path.is_dir(), "results_dir", d, "a folder (this is a file)")
            from .store import prepare
            prepare(d)
        for note in dict.fromkeys(self.notes):  # before Hydra configures logging: Python's last resort prints it
            logging.getLogger(__name__).warning(note)


def _note_setup(s, opts, baseline: bool) -> None:
    """A set-up of the command (and its untutored baseline, where the job adds it) in COMMAND_SETUPS."""
    from . import identity
    from .runner import baseline_key

    for setup in (s, baseline_key(s, opts)[0]) if baseline and s.agent != "ql" else (s,):
        ident = identity.of(setup, opts.seed, opts.robustness)
        COMMAND_SETUPS[identity.key(setup, ident)] = {"identity": ident, "label": setup.label,
                                                      "plant": setup.plant.name, "reward": setup.reward.name}


def _check_output_dir(cfg, multirun: bool) -> None:
    """Hydra writes its logs and the job's config to its output folder before the app runs: a folder that
    cannot be written would end in Hydra's own multi-line error."""
    from omegaconf import OmegaConf
    key = "hydra.sweep.dir" if multirun else "hydra.run.dir"
    value = OmegaConf.select(cfg, key, throw_on_missing=False)
    check(value != "", key, value, "a folder (Hydra writes the job's config and log there; '' is the working folder)")
    if not isinstance(value, str):
        return
    path = Path(value).absolute()
    existing = next((p for p in (path, *path.parents) if p.exists()), None)
    writable = existing is not None and existing.is_dir() and os.access(existing, os.W_OK)
    check(writable, key, value, f"a folder Hydra can write to ({existing} is read-only or not a folder): run from a "
          f"writable folder or set {key}=...")


CORES = "hydra_plugins.ctrl_exp_launcher.cores_launcher.CoresLauncher"
OPTUNA_SWEEPER = "hydra_plugins.ctrl_exp_launcher.search_sweeper.SearchSweeper"  # conf/hydra/sweeper/optuna.yaml


def _cores_workers(base, parsed: list, params: dict) -> tuple[int, bool] | None:
    """A multirun through hydra/launcher=cores: its most workers, its ``n_jobs`` checked as the launcher checks it,
    and whether the work decides how many (null n_jobs). None for another launcher, or when a sweep touches Hydra's
    own settings (the launcher may then differ between jobs, and checks its own)."""
    launcher = base.hydra.launcher
    swept = [o.key_or_group for o in parsed if o.is_sweep_override()] + list(params)
    if launcher.get("_target_") != CORES or any(k.startswith("hydra") for k in swept):
        return None
    return pool.checked_workers(launcher.get("n_jobs")), launcher.get("n_jobs") is None


def _resolves_here(cfg) -> bool:
    """A job whose set-ups resolve here as in the job: not one naming Hydra's node or the time (in the job, Hydra's
    node is the job's own and the time is later)."""
    from .config import interpolates

    return not interpolates(cfg, "${hydra", "${now:")


def warm_pool(workers: tuple[int, bool], cfg, overrides: list[str], n_jobs: int) -> None:
    """Once the first job is checked: start the pool's workers (~1.2 s each to start and load the compiled kernel) while
    the other jobs are composed and checked (~0.05-0.1 s each). Nothing is queued yet, and nothing of the store is
    touched: a later job refused ends the command with its one line, the workers killed (pool.early_closed). Only when
    the first job has sessions to compute; as many workers as the first job's work times the jobs pays for (with null
    n_jobs; start_pool starts more if every job's work pays for more), and if its sweep's jobs are alike, no more than
    they have sessions."""
    from .runner import draft, warm_up, workers_for

    if not _resolves_here(cfg):
        return
    try:
        first = draft(cfg, overrides)
    except Exception:  # noqa: BLE001 (only an optimisation is skipped; start_pool and the job say what is wrong)
        return
    if first.opts.adaptive:
        return
    n = workers_for([first], *workers, copies=n_jobs)
    loads = warm_up([first], n, copies=n_jobs)
    if loads is not None:
        pool.start_early(n, loads)


def start_pool(workers: tuple[int, bool], jobs: list[tuple], copies: int = 1) -> None:
    """Once every job is checked: queue every job's sessions, in the jobs' order, as the launcher would, in the pool
    ``warm_pool`` started or in one started now (pool.start_early). Sessions then compute while Hydra composes the jobs
    again and launches them (~2 s of a paper grid). A job that cannot be planned here is left to the launcher, which
    plans it again (a set-up queued twice is one). With null n_jobs, a pool started early with fewer workers than
    every job's work pays for (the first job was smaller than the others) is replaced by one with as many: its workers
    were still loading the kernel. copies: the jobs Hydra launches for each checked one (a seed sweep's), whose work
    counts as much; the launcher queues their sessions in this pool."""
    from .runner import plan, sessions_to_compute, warm_up, workers_for

    plans = []
    for cfg, overrides in jobs:
        if not _resolves_here(cfg):  # left to the launcher
            continue
        try:
            p = plan(cfg, overrides)
        except Exception:  # noqa: BLE001 (the launcher plans it again and the job raises what it raises)
            continue
        if not p.opts.adaptive:  # an adaptive job queues its own as it goes
            plans.append(p)
    if sessions_to_compute(plans) == 0:  # all stored: no worker needed
        return
    n = workers_for(plans, *workers, copies=copies)
    if pool.early() is not None and pool.early().workers < n:
        pool.drop_early()
    if pool.early() is None:
        pool.start_early(n, warm_up(plans, n, copies))
    for p in plans:
        p.queue(pool.early(), p.todo())


def _optuna_job(a: Args, parsed: list, base) -> list[str]:
    """hydra/sweeper=optuna's one job (search.sweeper_job of the command line's task overrides and the sweeper's
    settings), with the command line's own Hydra overrides; a range in hydra.sweeper.params unquoted is refused."""
    from omegaconf import OmegaConf

    from .search import sweeper_job

    hydra_lines, task, params = [], [], {}
    for o in parsed:
        key = o.key_or_group.lstrip("+~")
        if key.startswith(("hydra.", "hydra/")):
            if o.is_sweep_override():
                value = o.input_line.split("=", 1)[1]
                raise ConfigError(o.get_key_element(), value, "", message=(
                    f"{o.input_line} is not allowed: with hydra/sweeper=optuna a range goes on the key itself "
                    f"({key.removeprefix('hydra.sweeper.params.')}={value}), or quoted in hydra.sweeper.params: "
                    f"\"{o.input_line.split('=', 1)[0]}='{value}'\""))
            hydra_lines.append(o.input_line)
            if key.startswith("hydra.sweeper.params."):  # left out of the base composition: as Hydra applies it
                name = key.removeprefix("hydra.sweeper.params.")
                if not o.input_line.startswith("+") and name not in (base.hydra.sweeper.get("params") or {}):
                    raise ConfigError(key, o.input_line.split("=", 1)[1], "", message=(
                        f"{o.input_line} is not allowed: hydra.sweeper.params has no {name} to override; add it "
                        f"with a plus: +{o.input_line}"))
                params[name] = str(o.value())
        else:
            task.append(o.input_line)
    settings = OmegaConf.to_container(base.hydra.sweeper, resolve=True)
    settings["params"] = {**(settings.get("params") or {}), **params}
    return hydra_lines + sweeper_job(task, settings)


def _as_hydra_composes(name: str, overrides: list[str], cfg, mode):
    """What hydra_compat.run_config_known needs to hand Hydra this composition (RUN_CONFIG), frozen as composed, with
    the override Hydra adds to the command line for its mode (``hydra.mode=RUN`` / ``=MULTIRUN`` where the config
    leaves the mode unset, none where it sets that mode). None where Hydra composes something else (a config that
    sets the other mode: Hydra then overrides it)."""
    from hydra.core.global_hydra import GlobalHydra

    from .config import frozen

    if cfg.hydra.mode not in (None, mode):
        return None
    adds = [] if cfg.hydra.mode == mode else [f"hydra.mode={mode.name}"]
    return (str(GlobalHydra.instance().hydra.config_loader.get_search_path()), name, list(overrides), adds,
            frozen(cfg), mode)


def _mode_of_an_option(mode, launched, parsed, name: str, extra: list[str]) -> None:
    """hydra-core 1.4 takes hydra.mode from the primary config or the command line only and refuses a config group
    option that sets another mode than the one it launches (1.3 ran it in that mode): here in one line, before
    anything is made."""
    from .config import is_group_override

    if hydra_compat.version_base() or mode is None or mode == launched:
        return
    options = [o.input_line for o in parsed if is_group_override(o.input_line)]
    plain = [o.input_line for o in parsed if not is_group_override(o.input_line) and not o.is_sweep_override()]

    def mode_with(chosen: list[str]):
        return compose(config_name=name, overrides=extra + plain + chosen, return_hydra_config=True).hydra.mode

    if not options or mode_with([]) == mode:
        return
    setting = [o for o in options if mode_with([o]) == mode] or options  # the option(s) that set it
    want = "-m" if mode == RunMode.MULTIRUN else "no -m"
    raise ConfigError(setting[0], "", "", message=(
        f"{' '.join(setting)} sets hydra.mode={mode.name}, which hydra-core {hydra_compat.hydra_version()} takes only "
        f"from the primary config or the command line: run it with {want} (or hydra.mode={mode.name})"))


def preflight(args: list[str], config_name: str, validate="run", early_pool: bool = False,
              job_name: str = "preflight") -> None:
    """Exit with one line on stderr (status 2) if any job of the command line is invalid.

    validate: "run" (the experiment runner's checks), or None (composition only, e.g. the report);
    early_pool: start a cores multirun's pool and queue its sessions (``start_pool``; the command line's own call,
    inside ``pool.early_closed``); job_name: Hydra's name for the job (the app's, so that a single run's composition
    here is the one Hydra makes: RUN_CONFIG)."""
    global CHECKED, MODE_KNOWN, MODE, RUN_CONFIG
    from .runner import COMPUTED_BY

    COMMAND_SETUPS.clear()
    COMPUTED_BY.clear()
    try:
        a = Args(args)
        if len(a.modes) > 1:  # Hydra: a ValueError traceback
            raise ConfigError("flags", a.modes, "", message=f"{' '.join(a.modes)} is not allowed: expected one of "
                              "--run, --multirun (-m), --cfg, --info and --shell-completion at a time")
        if a.choices is not None:
            flag, value, choices = a.choices
            raise ConfigError(flag, value, "", message=f"{flag} {value} is not allowed: expected {flag} followed by "
                              f"one of {list(choices)}")
        if a.unknown is not None:
            flags = sorted(_HANDS_OFF | _WITH_VALUE | {"-m", "--multirun", "-r", "--run"})
            raise ConfigError("flag", a.unknown, "", message=f"{a.unknown} is not allowed: expected one of Hydra's "
                              f"flags {flags} (see --help), or key=value overrides")
        if a.config_path is not None:  # relative: to the app's module (Hydra's rule), whose configs live in conf/
            where = Path(a.config_path) if Path(a.config_path).is_absolute() else Path(__file__).parent / a.config_path
            check(where.is_dir(), "--config-path", a.config_path, "an existing folder (absolute, or relative to the "
                  "ctrl_exp package); a folder of configs beside conf/ is added with --config-dir")
        if a.overrides:  # (the engine's config module only for a command that overrides something)
            from .config import deletion, key_of
        for line in a.overrides:
            if line.startswith(("=", "+=", "++=", "~=")):
                raise ConfigError("override", line, "key=value", message=f"{line} is not allowed: expected key=value "
                                  "(the key is missing)")
            if validate == "run" and (instead := deletion(line)) is not None:
                raise ConfigError(key_of(line), line, "", message=f"{line} is not allowed: expected {instead}")
        if a.hands_off:
            return
        config_dir = CONF_DIR
        if a.config_dir:
            check(Path(a.config_dir).is_dir(), "--config-dir", a.config_dir, "an existing folder")
        extra = _search_path(a)
        name = a.config_name or config_name
        with initialize_config_dir(config_dir=str(config_dir), **hydra_compat.version_base(), job_name=job_name):
            parsed = _parser().parse_overrides(a.overrides)
            for o in parsed:  # Hydra refuses these in several lines (exit 1), after the results folder was made
                if o.is_sweep_override() and o.get_key_element().lstrip("+~").startswith("search.space."):
                    raise _search_range_unquoted(o)
                if o.is_sweep_override() and not a.multirun \
                        and not o.get_key_element().startswith("hydra.sweeper.params."):
                    raise ConfigError(o.get_key_element(), o.input_line.split("=", 1)[1], message=(
                        f"{o.input_line} is a sweep (several values), which runs only as a multirun (-m); for a "
                        f"list write {o.key_or_group}=[a,b], for a string with a comma quote it: "
                        f"{o.key_or_group}='a,b'"),
                        allowed="one value without -m")
            from .config import is_group_override
            for o in parsed:  # Hydra merges a list of a group's options (tutor=[lqr,energy]): a set-up takes one
                value = None if o.is_sweep_override() else o.value()
                if isinstance(value, list) and is_group_override(o.input_line) and not o.is_delete():
                    group = o.key_or_group
                    raise ConfigError(group, o.input_line.split("=", 1)[1], "", message=(
                        f"{o.input_line} is not allowed: expected one option of the {group} group (a list merges "
                        f"several into one set-up); to run each, -m {group}={','.join(map(str, value))}"))
            for o in parsed if not a.multirun else ():  # a single run has no launcher nor sweeper: these did nothing
                if o.key_or_group.startswith(("hydra.launcher", "hydra/launcher", "hydra.sweeper", "hydra/sweeper")):
                    raise ConfigError(o.key_or_group, o.input_line.split("=", 1)[-1], "", message=(
                        f"{o.input_line} is not allowed without -m: a single run has no launcher or sweeper (its "
                        "sessions' workers are set with jobs=N)"))
            plain = [o.input_line for o in parsed
                     if not o.is_sweep_override() and not o.get_key_element().startswith("hydra.sweeper.params.")]
            # Hydra reads hydra.mode from a composition that leaves sweeps out: with -m, the preflight's composition
            # of the plain overrides; without -m (no sweep gets here), job 0's; a sweep of hydra.mode is Hydra's
            mode_known = not any(o.is_sweep_override() and o.key_or_group == "hydra.mode" for o in parsed)
            base = compose(config_name=name, overrides=extra + plain, return_hydra_config=True) \
                if a.multirun else None
            if base is not None and not extra and plain == a.overrides:  # no sweep on the command line
                RUN_CONFIG = _as_hydra_composes(name, plain, base, RunMode.MULTIRUN)
            params = dict(base.hydra.sweeper.params or {}) if base is not None else {}
            params = {k: str(v) for k, v in params.items()}
            searched = base is not None and base.hydra.sweeper.get("_target_") == OPTUNA_SWEEPER
            if searched:  # hydra/sweeper=optuna: one job, the search its sweeps and params translate into
                jobs = [_optuna_job(a, parsed, base)]
                launched, params = 1, {}
            else:
                jobs = job_overrides(args, params if a.multirun else None)
                launched = copies(args, params) if a.multirun else 1  # Hydra's jobs for each of these
                if a.multirun:
                    _check_independent(args, params)
            validator = (Validator(jobs[0] if searched else a.overrides)) if validate == "run" else None
            # the cores launcher's own refusals (n_jobs, a job's ``jobs``), here before anything is made
            workers = _cores_workers(base, parsed, params) if a.multirun and validator is not None else None
            checked: list[tuple] = []  # (job config without hydra, its overrides): for start_pool
            for i, overrides in enumerate(jobs):
                if not a.multirun:  # the one job (no sweep gets here), its overrides in the command line's order;
                    overrides = list(a.overrides)  # its Hydra settings tell where Hydra writes; the node then goes
                    cfg = compose(config_name=name, overrides=extra + overrides, return_hydra_config=True)
                    if not extra:
                        RUN_CONFIG = _as_hydra_composes(name, overrides, cfg, RunMode.RUN)
                    _check_output_dir(cfg, a.multirun)
                    mode = cfg.hydra.mode
                    _mode_of_an_option(mode, RunMode.RUN, parsed, name, extra)
                    with open_dict(cfg):
                        del cfg["hydra"]
                else:  # the jobs of a sweep share their config groups' composition (config.cached_compose)
                    from .config import cached_compose
                    if i == 0:  # the sweep's folder is the multirun config's, as Hydra's launchers make it
                        _check_output_dir(base, a.multirun)
                        mode = base.hydra.mode
                        _mode_of_an_option(mode, RunMode.MULTIRUN, parsed, name, extra)
                    cfg = cached_compose(name, extra + overrides)
                if validator is not None:
                    try:
                        validator(cfg, extra + overrides)
                    except ConfigError as err:  # its value as this job's line writes it (a sweep's own value)
                        err.job = overrides
                        raise
                    if workers is not None:
                        pool.check_job(cfg)
                    checked.append((cfg, extra + overrides))
                    if i == 0 and workers is not None and early_pool:
                        warm_pool(workers, cfg, extra + overrides, len(jobs) * launched)
            if validator is not None:
                validator.finish()
                auto = [s for s, c in validator.setups if c.get("sessions") == "auto"]
                if auto and all(s.agent == "ql" for s in auto):
                    raise ConfigError("sessions", "auto", "", message=(
                        "sessions=auto is not allowed here: expected a command with a tutored set-up (agent=ctql or "
                        "pctql), whose comparisons with its baseline decide when to stop"))
                if workers is not None and early_pool:
                    start_pool(workers, checked, launched)
            CHECKED = True
            if jobs and mode_known:
                MODE_KNOWN, MODE = True, mode
    except ConfigError as err:
        print(f"error: {_as_written(err, args)}", file=sys.stderr)
        raise SystemExit(2) from None
    except (HydraException, OmegaConfBaseException, ValueError, KeyError, TypeError) as err:
        print(f"error: {_explained(err, args, config_name)}", file=sys.stderr)
        raise SystemExit(2) from None
