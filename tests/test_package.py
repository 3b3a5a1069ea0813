"""The package on its own: the same robustness design on every Python, console scripts, one version."""

import hashlib
import re
import subprocess
import sys
import sysconfig
from importlib import metadata
from pathlib import Path

import numpy as np

import ctrl_exp
from ctrl_exp.agents import Reward, Setup, train
from ctrl_exp.evaluation import nominal_setup, robustness_design, rollouts
from ctrl_exp.plants.pendulum import Pendulum

from .helpers import ROOT

# The paper's design (1000 set-ups, seed 2022, +-5% on m and l around the nominal m = 1, l = 1, max_speed = 8),
# rows (m, l, theta0, theta_dot0), computed once with pyDOE2 1.3.0 on Python 3.11. pyDOE3's
# lhs(..., random_state=seed) on 3.12+ must give the same bits, and so the same stored numbers.
PAPER_DESIGN_FIRST_ROWS = [
    (0.9526078354994975, 1.0409491019077828, 1.794747409659295, -6.196844670262471),
    (0.9877904228233485, 0.9588772784411415, 1.6350802404589873, -6.643966995035372),
    (0.9520293168332374, 1.026840562305618, 0.8070960772180094, 4.085369019839202),
    (1.048161124461939, 0.9851051064540576, 1.4018988121787137, -0.6660756970231043),
    (1.0199094569440519, 1.0300474819762058, -2.8599329617105114, -7.677469264344115),
]
PAPER_DESIGN_SHA256 = "3ed584a419344afe9d2477e3033e9010948ffdba4c7ca0d29fae1d25dd55c1df"  # all 1000 rows, <f8


def test_paper_robustness_design_is_pinned():
    d = robustness_design(1000, 2022, Pendulum(m=1.0, l=1.0, max_speed=8.0), perturbation=0.05)
    assert d.shape == (1000, 4) and d.dtype == np.float64
    assert [tuple(map(float, row)) for row in d[:5]] == PAPER_DESIGN_FIRST_ROWS  # exact, not approximate
    assert hashlib.sha256(np.ascontiguousarray(d, dtype="<f8").tobytes()).hexdigest() == PAPER_DESIGN_SHA256


# Small sessions of every agent and their greedy rollouts (nominal + 20 design rows), hashed; computed once on
# Python 3.11 with constraints.txt. Equal on 3.12 and 3.13 (numpy 2.5.5, scipy 1.18.1, pyDOE3 1.6.2). A change
# here is a change of the stored numbers: an engine change must then bump identity.STORE_VERSION, an upgrade of
# numpy, numba/llvmlite or pyDOE is one that changes bits (docs/reproducibility.md).
SMALL_SESSIONS_SHA256 = "2c67b104d7f3b361f0a10d4836c6af11fe20a76d08fa5cf48365f385deaeb5bd"


def test_small_sessions_give_the_pinned_bits():
    h = hashlib.sha256()
    for agent, reward in (("ql", "distance"), ("ctql", "distance"), ("pctql", "gym")):
        s = Setup(agent=agent, reward=Reward(reward), omega=0.05, episodes=40, steps=80, n_minus=50)
        out = train(s, 0, 1)
        starts = np.vstack([nominal_setup(s), robustness_design(20, 2022, s.plant)])
        for a in (out.j, out.tutor_fraction, out.goal, out.settling, out.q, *rollouts(s, out.q, starts, True)):
            h.update(np.ascontiguousarray(a).tobytes())
    assert h.hexdigest() == SMALL_SESSIONS_SHA256


def _script(name: str) -> str:
    path = Path(sysconfig.get_path("scripts")) / name
    if not path.is_file():
        path = Path(sys.executable).parent / name
    assert path.is_file(), f"{name} is not installed: pip install -e '.[test]' again (pyproject declares it)"
    return str(path)


def _numpy_in_a_process(env: dict) -> tuple[str, str]:
    """numpy's variable and the loop of its float64 power in a new process that imports ctrl_exp first."""
    code = ("import os, ctrl_exp, numpy; from numpy.lib.introspect import opt_func_info; "
            "print(os.environ.get('NPY_DISABLE_CPU_FEATURES'), "
            "opt_func_info(func_name='^power$', signature='float64')['power']['ddd']['current'], sep='|')")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return tuple(out.stdout.strip().split("|"))


def test_numpy_runs_no_avx512_loop_in_ctrl_exp_processes():
    """numpy's AVX-512 pow (SVML) moved a bootstrap bound of the report by 1 ulp between machines with and without
    AVX-512: a ctrl-exp process (and the workers it starts, which inherit the variable) asks numpy for the loops
    of every x86-64 CPU, unless the user set numpy's own variables."""
    import os

    from numpy.lib.introspect import opt_func_info

    avx512 = set(" ".join(ctrl_exp.AVX512_TARGETS.values()).split())
    env = {k: v for k, v in os.environ.items() if not k.startswith("NPY_")}
    variable, loop = _numpy_in_a_process(env)
    assert variable == ctrl_exp.AVX512_TARGETS[np.lib.NumpyVersion(np.__version__) >= "2.4.0"]
    assert loop not in avx512
    # this process too: conftest.py imports ctrl_exp before any test module imports numpy
    assert opt_func_info(func_name="^power$", signature="float64")["power"]["ddd"]["current"] not in avx512
    assert _numpy_in_a_process(env | {"NPY_DISABLE_CPU_FEATURES": "X86_V3"})[0] == "X86_V3"  # the user's stands
    assert _numpy_in_a_process(env | {"NPY_ENABLE_CPU_FEATURES": "X86_V3"})[0] == "None"


def test_console_scripts_help(tmp_path):
    for name, expected, groups in (("ctrl-exp", "omega", True), ("ctrl-exp-report", "results_dir", False)):
        res = subprocess.run([_script(name), "--help"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr[-2000:]
        assert res.stdout.startswith(f"{name}: ") and expected in res.stdout, res.stdout[:300]
        # the report takes no config group: its page lists none (the runner's groups would be refused there)
        assert ("== Configuration groups ==" in res.stdout) == groups and ("\nagent: " in res.stdout) == groups


def test_version_in_one_place_and_license():
    assert metadata.version("ctrl-exp") == ctrl_exp.__version__
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    assert "MIT" in (ROOT / "pyproject.toml").read_text()


def _repo_files():
    listed = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True,
                            text=True, check=True).stdout.split()
    return [ROOT / f for f in listed if (ROOT / f).is_file() and not f.endswith((".npy", ".parquet", ".png"))]


def test_nothing_cites_files_outside_the_repository():
    outside = re.compile(r"\b" + "SP" + r"EC\b|\.\./" + "shared|/work/" + "shared")  # split: this file is searched too
    hits = [f"{p.relative_to(ROOT)}:{n}" for p in _repo_files()
            for n, line in enumerate(p.read_text(errors="replace").splitlines(), 1) if outside.search(line)]
    assert not hits, f"cite docs/ instead: {hits}"


def _anchors(page: Path) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to hyphens."""
    return {re.sub(r"[^\w\- ]", "", m.group(1).strip().lower()).replace(" ", "-")
            for m in re.finditer(r"^#+ (.+)$", page.read_text(), re.M)}


def test_docs_sections_cited_exist():
    pages = {"README": ROOT / "README.md", **{p.stem: p for p in (ROOT / "docs").glob("*.md")}}
    assert {"model", "deviations", "performance"} <= set(pages)
    anchors = {name: _anchors(page) for name, page in pages.items()}
    assert {"plant", "grid", "tutor", "agents", "rewards", "metrics", "robustness"} <= anchors["model"]
    cited = [(p.relative_to(ROOT), m.group(1), m.group(2)) for p in _repo_files()
             for m in re.finditer(r"\b(" + "|".join(pages) + r")\.md#([\w-]+)", p.read_text(errors="replace"))]
    assert {c[1] for c in cited} >= {"model", "deviations", "performance", "README"}
    missing = [c for c in cited if c[2] not in anchors[c[1]]]
    assert not missing, missing
    linked = [(p.relative_to(ROOT), m.group(1)) for p in [pages["README"], *(ROOT / "docs").glob("*.md")]
              for m in re.finditer(r"\]\(([^)#:]+\.md)", p.read_text())]  # relative links to pages
    assert not [(p, t) for p, t in linked if not ((ROOT / p).parent / t).is_file()]
    own = [(name, m.group(1)) for name, page in pages.items()
           for m in re.finditer(r"\]\(#([\w-]+)\)", page.read_text())]
    assert own and not [(n, a) for n, a in own if a not in anchors[n]]  # links within a page


def test_the_guides_configuration_table_names_every_option_of_each_group():
    """A config group's row in docs/guide.md lists every option conf/ has (a new tutor or preset is not left out)."""
    guide = (ROOT / "docs" / "guide.md").read_text()
    rows = {m.group(1): m.group(2) for m in re.finditer(r"^\| `(\w+)` \|(.*)$", guide, re.M)}
    for group in ("agent", "env", "learner", "reward", "tutor", "experiment"):
        options = {p.stem for p in (ROOT / "conf" / group).glob("*.yaml")}
        assert group in rows, group
        named = set(re.findall(r"`(\w+)`", rows[group]))
        assert options <= named, (group, sorted(options - named))


def test_the_hydra_plugins_are_registered_by_entry_point_and_found_by_hydra():
    """hydra-core 1.4 finds plugins by the hydra.plugins entry points (1.3 by the hydra_plugins namespace): each of
    this package's plugin classes has one, installed, and Hydra's plugin registry lists it."""
    import inspect

    from hydra.core.plugins import Plugins
    from hydra.plugins.launcher import Launcher
    from hydra.plugins.sweeper import Sweeper

    import hydra_plugins.ctrl_exp_launcher.cores_launcher as cores
    import hydra_plugins.ctrl_exp_launcher.search_sweeper as search

    ours = {f"{m.__name__}:{name}" for m in (cores, search) for name, c in inspect.getmembers(m, inspect.isclass)
            if c.__module__ == m.__name__ and issubclass(c, (Launcher, Sweeper))}
    points = {e.value: e for e in metadata.entry_points(group="hydra.plugins")
              if e.value.startswith("hydra_plugins.ctrl_exp_launcher.")}
    assert set(points) == ours and len(ours) == 2
    found = Plugins.instance().discover(Launcher) + Plugins.instance().discover(Sweeper)
    assert {f"{c.__module__}:{c.__name__}" for c in found} >= ours
    assert all(points[v].load() in found for v in ours)
