"""How ctrl-exp composes what Hydra would (tests/test_launcher.py has the launcher's pool): a sweep's job configs
are Hydra's, the preflight's composition of the command line is the one Hydra then uses, a config file read once per
process composes as Hydra does, hydra.mode as Hydra sets it, and a sweep without -m is one line."""

import os

import hydra
import pytest
from hydra import initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.types import RunMode
from omegaconf import OmegaConf

from ctrl_exp import hydra_compat
from ctrl_exp.config import CONF_DIR, sweep_configs

from .helpers import TINY, cli

SWEEPS = {
    "a preset's cells": (["experiment=paper"], [[f"cell={i}"] for i in range(13)]),
    "groups and values": ([], [[f"agent={a}", f"omega={w}"] for a in ("ctql", "pctql") for w in (0.001, 0.01)]),
    "values beside fixed additions": (["+learning.extra=1", "~learning.q_init", "hydra.job.name=x"],
                                      [[f"seed={s}", "reward=gym", f"sessions={n}"] for s in (0, 1) for n in (2, 3)]),
    "keys that differ between jobs": ([], [["seed=1"], ["sessions=2"], ["seed=1", "sessions=2"], ["seed=2"]]),
    "a cart-pole sweep": (["env=cartpole"], [[f"agent={a}", "discretization.actions=[-10,0,10]"]
                                             for a in ("ql", "ctql")]),
}


@pytest.mark.parametrize("name", SWEEPS)
def test_sweep_configs_are_hydras(name):
    """Every job's config as config.sweep_configs composes it (once per set of group choices) is the one Hydra's
    load_sweep_config composes for that job alone: values, hydra.overrides.task, override_dirname, all of it."""
    common, jobs = SWEEPS[name]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        loader = GlobalHydra.instance().hydra.config_loader
        master = loader.load_configuration("config", common, run_mode=RunMode.MULTIRUN)
        overrides = [common + job for job in jobs]
        got = sweep_configs(loader, master, overrides)
        for o, g in zip(overrides, got, strict=True):
            want = loader.load_sweep_config(master, o)
            with_runtime = OmegaConf.to_container(g, resolve=False), OmegaConf.to_container(want, resolve=False)
            assert with_runtime[0] == with_runtime[1], o
            assert list(g.hydra.overrides.task) == [x for x in o if not x.startswith("hydra.")]
            assert OmegaConf.is_struct(g) == OmegaConf.is_struct(want)


def _nodes(node, path="", out=None):
    """(path, node) for every node of a config, the root first."""
    from omegaconf import DictConfig, ListConfig

    out = [] if out is None else out
    out.append((path, node))
    if isinstance(node, (DictConfig, ListConfig)) and not node._is_none() and not node._is_missing():
        for k in (node.keys() if isinstance(node, DictConfig) else range(len(node))):
            _nodes(node._get_node(k), f"{path}.{k}", out)
    return out


def test_a_thawed_config_is_its_deepcopy_node_by_node():
    """The caches of composed configs (config.frozen / thawed: a pickle) hand out copies that are copy.deepcopy's:
    the same node types, metadata (flags, types, keys), values and parents at every node, on a job's whole config
    (Hydra's structured node, read-only, and all) and on a config read from a YAML file."""
    import copy

    from omegaconf import ValueNode

    from ctrl_exp.config import frozen, thawed

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        loader = GlobalHydra.instance().hydra.config_loader
        master = loader.load_configuration("config", ["experiment=paper"], run_mode=RunMode.MULTIRUN)
        job = loader.load_sweep_config(master, ["experiment=paper", "cell=4"])
    OmegaConf.set_readonly(job.hydra, True)
    read = OmegaConf.load(CONF_DIR / "experiment" / "paper.yaml")
    # a value pickle cannot take (a Python-made config may hold one): kept and deep-copied, as before
    odd = OmegaConf.create({"f": lambda x: x, "n": {"a": 1}}, flags={"allow_objects": True})
    assert not isinstance(frozen(odd), bytes) and thawed(frozen(odd)).f is odd.f
    for cfg in (job, master, read, odd):
        want, got = copy.deepcopy(cfg), thawed(frozen(cfg))
        a, b = _nodes(want), _nodes(got)
        assert [p for p, _ in a] == [p for p, _ in b]
        twin = {id(x): y for (_, x), (_, y) in zip(a, b)}
        for (path, x), (_, y) in zip(a, b):
            assert type(x) is type(y) and x._metadata == y._metadata, path
            px, py = x._get_parent(), y._get_parent()
            assert (px is None and py is None) or twin[id(px)] is py, path
            if isinstance(x, ValueNode):
                assert type(x._value()) is type(y._value()) and x._value() == y._value(), path
        if cfg is not odd:  # (YAML has no lambda)
            assert OmegaConf.to_yaml(got) == OmegaConf.to_yaml(cfg)
        assert got is not cfg and got == cfg


def test_without_hydra_is_to_container_of_the_rest():
    """What the launcher plans a job's sessions from: OmegaConf's own to_container of the config without its hydra
    node (masked_copy), on a job's real config (hydra node and all) and on interpolations of every kind."""
    from ctrl_exp.config import without_hydra

    made = OmegaConf.create({"a": "???", "f": 3, "b": {"x": 1, "y": "${f}", "m": "???"}, "c": "${b}", "d": "${b.x}",
                             "e": [1, "${d}", {"z": "${f}"}], "g": "x${f}", "h": None, "hydra": {"z": "${nope}"}})
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        loader = GlobalHydra.instance().hydra.config_loader
        master = loader.load_configuration("config", ["experiment=paper"], run_mode=RunMode.MULTIRUN)
        job = loader.load_sweep_config(master, ["experiment=paper", "cell=4"])
        for cfg in (made, job):
            want = OmegaConf.to_container(OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"]), resolve=True)
            assert without_hydra(cfg) == want


def test_parsed_overrides_are_hydras_and_each_callers_own():
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from ctrl_exp.config import parse_overrides

    lines = ["seed=1", "+learning.x=[1,2]", "~learning.q_init", "agent=ctql", "omega=range(0,3)", "hydra.job.name=x",
             "reward@x=gym", "seed=1"]
    assert parse_overrides(lines) == OverridesParser.create().parse_overrides(lines)
    parse_overrides(["seed=1"])[0].key_or_group = "changed"
    assert parse_overrides(["seed=1"])[0].key_or_group == "seed"



_READ_ONCE = r"""
import json, os, shutil, sys
from pathlib import Path
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
import ctrl_exp.__main__ as app
from ctrl_exp import CONF_DIR

conf = Path(sys.argv[1]) / "conf"
shutil.copytree(CONF_DIR, conf)
JOBS = [[], ["agent=pctql", "omega=0.01"], ["experiment=paper", "cell=3"], ["env=cartpole", "agent=ctql"],
        ["reward=gym", "+learning.extra=1", "~learning.q_init"]]

def composed():
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        return [OmegaConf.to_yaml(compose("config", overrides=j, return_hydra_config=True)) for j in JOBS]

before = composed()
from collections import Counter
from hydra._internal.core_plugins.importlib_resources_config_source import ImportlibResourcesConfigSource as Pkg
reads, pkg_read = Counter(), Pkg.load_config
def counted(self, config_path):
    reads[config_path] += 1
    return pkg_read(self, config_path)
Pkg.load_config = counted  # Hydra's own files (pkg://hydra.conf), as read before the patch
app.hydra_compat.configs_read_once()
from hydra._internal.sources_registry import SourcesRegistry
installed = [SourcesRegistry.instance().resolve(s).load_config for s in ("file", "pkg")]
twice = app.hydra_compat.configs_read_once()  # a command line run in-process again: no second layer
layered = [SourcesRegistry.instance().resolve(s).load_config for s in ("file", "pkg")] != installed
first, again = composed(), composed()
ql = conf / "agent" / "ql.yaml"
ql.write_text(ql.read_text() + "\nedited_in_place: 1\n")  # a larger file: read anew
with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
    edited = OmegaConf.select(compose("config", overrides=["agent=ql"]), "agent.edited_in_place")
print(json.dumps({"same": before == first == again, "edited": edited,
                  "hydra's read once": bool(reads) and set(reads.values()) == {1}, "twice": twice,
                  "layered": layered}))
"""


def test_configs_read_once_compose_as_hydra_does(tmp_path):
    """hydra_compat.configs_read_once parses each YAML of conf/ and of Hydra's package once per process:
    compositions of groups, values, additions, deletions and a preset are Hydra's own text, also the second time (each
    reader gets its own copy, from which Hydra takes the defaults list out), and a file edited since is read anew."""
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _READ_ONCE, str(tmp_path)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {"same": True, "edited": 1, "hydra's read once": True,
                                                                  "twice": True, "layered": False}


_RUN_REUSED = r"""
import json, os, sys
from hydra._internal.config_loader_impl import ConfigLoaderImpl
from hydra.types import RunMode
from omegaconf import DictConfig, ListConfig, OmegaConf
import ctrl_exp.__main__ as app

import copy
def nodes(node, path="", out=None):
    out = [] if out is None else out
    meta = copy.copy(node._metadata)
    # ${now:} as resolved when the config was composed: the preflight's time, a moment before Hydra's (compared apart)
    meta.resolver_cache = {k: (sorted(v) if k == "now" else v) for k, v in meta.resolver_cache.items()}
    out.append((path, type(node).__name__, meta, None if isinstance(node, (DictConfig, ListConfig))
                else repr(node._value())))
    if isinstance(node, (DictConfig, ListConfig)) and not node._is_none() and not node._is_missing():
        for k in (node.keys() if isinstance(node, DictConfig) else range(len(node))):
            nodes(node._get_node(k), f"{path}.{k}", out)
    return out

hydras = ConfigLoaderImpl.load_configuration
runs, same = [], []
import functools
@functools.wraps(hydras)  # Hydra's signature, which the shortcut checks before it takes its place
def counted(self, **kw):
    runs.append(kw["run_mode"].name)
    return hydras(self, **kw)
ConfigLoaderImpl.load_configuration = counted
install = app.hydra_compat.run_config_known
def known(k):
    install(k)
    reused = ConfigLoaderImpl.load_configuration
    @functools.wraps(hydras)
    def compared(self, **kw):
        got = reused(self, **kw)
        want = hydras(self, **kw)  # Hydra's own composition of the same call, not counted
        now = lambda c: c._metadata.resolver_cache.get("now", {})
        same.append(nodes(got) == nodes(want) and OmegaConf.to_yaml(got) == OmegaConf.to_yaml(want)
                    and now(got).keys() == now(want).keys() and all(now(got)[k] <= now(want)[k] for k in now(got)))
        return got
    ConfigLoaderImpl.load_configuration = compared
app.hydra_compat.run_config_known = known
sys.argv = ["ctrl_exp", *sys.argv[1:]]
try:
    app.cli()
finally:
    with open(os.environ["SEEN"], "w") as f:
        json.dump({"compositions": {m: runs.count(m) for m in ("RUN", "MULTIRUN")}, "same": same}, f)
"""


@pytest.mark.parametrize("args,runs", [  # runs: of a single run, the RUN compositions (the preflight's)
    (["agent=ql"], 1), (["hydra.mode=RUN", "agent=ctql", "reward=gym"], 1),
    (["seed=3", "agent=pctql", "omega=0.05", "hydra.job.name=x", "++learning.gamma=0.9"], 1),
    (["experiment=smoke"], 6),  # and its 5 cells
    (["-m", "experiment=smoke"], None),
    (["-m", "experiment=smoke", "hydra.mode=MULTIRUN", "hydra/launcher=joblib"], None),
])
@pytest.mark.skipif(hydra_compat.load_configuration() is None, reason=f"hydra-core {hydra.__version__}: Hydra "
                    "composes the command line's config itself (the shortcut needs 1.3's load_configuration)")
def test_the_command_lines_config_is_the_preflights_as_hydra_composes_it(tmp_path, args, runs):
    """A single run, or a multirun that sweeps nothing on its command line: Hydra's composition of the command line's
    config is the preflight's (hydra_compat.run_config_known), made with the same inputs: node by node (types,
    metadata, values) and as YAML the config Hydra's own composition of the same call gives, hydra.mode (which Hydra
    adds) and the job's name included, save that ``${now:}`` holds the time of the preflight's composition (a
    moment earlier); Hydra does not compose it again."""
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _RUN_REUSED, *args, *TINY,
                          f"results_dir={tmp_path}/r", f"hydra.run.dir={tmp_path}/h", f"hydra.sweep.dir={tmp_path}/s"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=240,
                         env=dict(os.environ, SEEN=str(tmp_path / "seen.json")))
    assert out.returncode == 0, out.stderr
    seen = json.loads((tmp_path / "seen.json").read_text())
    multirun = "-m" in args
    assert seen["compositions"]["MULTIRUN" if multirun else "RUN"] == (0 if multirun else runs), seen
    assert seen["same"] and all(seen["same"]) and (multirun or len(seen["same"]) == 1), seen


@pytest.mark.parametrize("mode_args,multirun", [([], False), (["hydra.mode=MULTIRUN"], True)])
def test_hydra_mode_of_the_config_is_kept(tmp_path, mode_args, multirun):
    """The preflight tells Hydra the mode it composed (Hydra would compose the config once more to read it):
    hydra.mode=MULTIRUN without -m still runs a multirun, into hydra.sweep.dir, as Hydra alone does."""
    args = ["agent=ql", *TINY, f"results_dir={tmp_path}/store", f"hydra.run.dir={tmp_path}/run",
            f"hydra.sweep.dir={tmp_path}/sweep", *mode_args]
    out = cli(args, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "sweep" / "0" / ".hydra" / "config.yaml").exists() == multirun
    assert (tmp_path / "run" / ".hydra" / "config.yaml").exists() == (not multirun)


@pytest.mark.parametrize("experiment,multirun", [("mm", True), ("mm,rr", None), ("rr,mm", None)])
def test_hydra_mode_of_a_swept_preset_is_hydras(tmp_path, experiment, multirun):
    """Without -m, a preset that sets hydra.mode=MULTIRUN runs a multirun, as with Hydra alone; a sweep of presets
    (one of them setting the mode) is refused whichever comes first, as Hydra refuses it, nothing run (found by a
    review: the preflight's first job had told Hydra MULTIRUN)."""
    presets = tmp_path / "cd" / "experiment"
    presets.mkdir(parents=True)
    for name, mode in (("mm", "MULTIRUN"), ("rr", "RUN")):
        (presets / f"{name}.yaml").write_text(f"# @package _global_\nsessions: 1\nhydra:\n  mode: {mode}\n")
    args = ["-cd", str(tmp_path / "cd"), "agent=ql", *[a for a in TINY if not a.startswith("sessions=")],
            f"results_dir={tmp_path}/store", f"hydra.run.dir={tmp_path}/run", f"hydra.sweep.dir={tmp_path}/sweep",
            f"experiment={experiment}"]
    out = cli(args, cwd=tmp_path)
    if multirun and not hydra_compat.version_base():  # hydra-core 1.4 takes the mode from the command line only
        assert out.returncode == 2 and out.stderr.strip() == (
            f"error: experiment=mm sets hydra.mode=MULTIRUN, which hydra-core {hydra.__version__} takes only from "
            "the primary config or the command line: run it with -m (or hydra.mode=MULTIRUN)"), out.stderr
        assert not (tmp_path / "sweep").exists() and not (tmp_path / "store").exists()
    elif multirun is None:
        assert out.returncode == 2 and out.stderr.strip() == (
            f"error: experiment={experiment} is a sweep (several values), which runs only as a multirun (-m); for a "
            "list write experiment=[a,b], for a string with a comma quote it: experiment='a,b'"), out.stderr
        assert not (tmp_path / "sweep").exists() and not (tmp_path / "store").exists()
    else:
        assert out.returncode == 0, out.stderr
        assert (tmp_path / "sweep" / "0" / ".hydra" / "config.yaml").exists()


@pytest.mark.parametrize("sweep", ["seed=1,2", "seed=range(0,2)", "omega=glob(*)"])
def test_a_sweep_without_multirun_is_one_line_before_anything(tmp_path, sweep):
    """Hydra refuses a sweep without -m in several lines with exit 1, after the preflight had made the results
    folder; now one line naming it and the ways out, exit 2, nothing made."""
    out = cli(["agent=ql", *TINY, f"results_dir={tmp_path}/store", f"hydra.run.dir={tmp_path}/run", sweep],
              cwd=tmp_path)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert out.stderr.startswith(f"error: {sweep} is a sweep (several values), which runs only as a multirun (-m)")
    assert not (tmp_path / "store").exists() and not (tmp_path / "run").exists()


@pytest.mark.parametrize("plant", ["pendulum", "cartpole"])
def test_a_tutor_options_config_for_its_name_is_hydras_composition_of_that_option(plant):
    """labels.option_config (the plant's config composed once, its tutor node the option's file) is Hydra's compose
    of env=<plant> tutor=<option> agent=ctql, for every option of conf/tutor: the report names tutors by it."""
    from hydra import compose

    from ctrl_exp import labels

    paths = sorted((CONF_DIR / "tutor").glob("*.yaml"))
    assert len(paths) >= 8
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        for path in paths:
            want = compose("config", [f"env={plant}", f"tutor={path.stem}", "agent=ctql"])
            got = labels.option_config(plant, path)
            assert OmegaConf.to_container(got, resolve=False) == OmegaConf.to_container(want, resolve=False), path
