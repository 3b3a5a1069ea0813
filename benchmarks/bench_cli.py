"""How instant the commands feel: wall times of ``python -m ctrl_exp`` as a user runs it, beside their targets.

    python benchmarks/bench_cli.py [--repeats 5] [--grid-repeats 3] [--no-grid] [--baseline DIR]

Each figure is the median wall time of --repeats runs of a fresh process (the paper grid: of --grid-repeats runs);
the median CPU seconds of the same runs are printed after them. The figures:

- ``--help``: ``python -m ctrl_exp --help``; target <= 1 s.
- a trivial run: one set-up computed anew, ``agent=ql sessions=1 episodes=10 steps=10 metrics.n_minus=5
  robustness.setups=0 force=true`` (1 session of 10 episodes of 10 steps, no robustness design: the time is the
  command's, not the learning's); target <= 1.5 s. The same command without ``force=true`` once the set-up is
  stored (it prints the stored result) is printed beside it, and the same run with the default robustness design
  (1000 rows, without ``robustness.setups=0``; the design kept from the warm-up run, evaluation.design_cache).
- the per-job overhead of a multirun: (T13 - T1) / 12, where T13 is the trivial sizes above over the 13 cells of
  the paper grid (``-m experiment=paper ...``, the launcher spreads them over the cores) and T1 the same command
  with ``cell=0`` (one job, through the same launcher); what a 13-job multirun costs beyond a 1-job one, per
  extra job, in wall time on this machine; target <= 0.1 s.
- the paper grid end to end: ``python -m ctrl_exp -m experiment=paper`` into a fresh store; target <= 22 s.

With --baseline DIR (a checkout of an earlier commit, e.g. ``git worktree add /tmp/base 1248eb4``) every command is
run in turn in that checkout and in this one (A B A B, each with its own package on PYTHONPATH and its own numba
cache), and both medians are printed. Python writes its bytecode caches (``__pycache__/*.pyc``) in both checkouts
during an untimed warm-up, as a user's Python does, also where PYTHONDONTWRITEBYTECODE is set (it is on the
reference machine, where each process would otherwise compile the package's modules anew). The load average is
printed at the start and the end, with the seconds of a plain Python loop (the machine's speed of the moment, which
changes by 2x within a day on the reference machine): the figures are wall times, and other work on the machine shows
in them.
"""

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent
TRIVIAL = ["sessions=1", "episodes=10", "steps=10", "metrics.n_minus=5", "robustness.setups=0", "progress=false"]


CPU: dict[tuple, list[float]] = {}  # (checkout, figure) -> CPU seconds of the command's processes


def timed(checkout: Path, args: list[str], figure: tuple | None = None) -> float:
    """Wall seconds of one command; its CPU seconds (user + system of the process and the workers it waited for)
    go to CPU[figure], a figure that other work on the machine inflates much less than the wall time."""
    env = dict(os.environ, PYTHONPATH=str(checkout))
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # as a user's Python: modules compiled once, then read from .pyc
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "ctrl_exp", *args], cwd=checkout, env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if figure:
        CPU.setdefault(figure, []).append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
    return wall


def figures(checkout: Path, tmp: Path, grid: bool) -> dict[str, float]:
    """One timing of every figure for one checkout (its own scratch folders under tmp)."""
    tmp.mkdir(parents=True, exist_ok=True)
    run = [f"hydra.run.dir={tmp}/run"]
    sweep = [f"hydra.sweep.dir={tmp}/sweep"]
    one = ["agent=ql", *TRIVIAL, f"results_dir={tmp}/one"]
    many = ["-m", "experiment=paper", *TRIVIAL, f"results_dir={tmp}/many", "force=true", *sweep]
    c = str(checkout)
    out = {
        "help": timed(checkout, ["--help"], (c, "help")),
        "run": timed(checkout, [*one, "force=true", *run], (c, "run")),
        "stored": timed(checkout, [*one, *run], (c, "stored")),
        "design": timed(checkout, [*[a for a in one if a != "robustness.setups=0"], "force=true", *run],
                        (c, "design")),
        "multirun13": timed(checkout, many, (c, "multirun13")),
        "multirun1": timed(checkout, [*many, "cell=0"], (c, "multirun1")),
    }
    if grid:
        with tempfile.TemporaryDirectory(dir=tmp) as store:
            out["grid"] = timed(checkout, ["-m", "experiment=paper", f"results_dir={store}/results", *sweep,
                                           "progress=false"], (c, "grid"))
    return out


def machine_speed() -> float:
    """Seconds of a plain Python loop of 10^7 additions: how fast the machine runs Python at the moment (0.89 s on the
    reference machine on a quiet morning, up to ~2 s when its host is busy), to read the figures beside."""
    code = compile("s = 0\nfor i in range(10**7):\n    s += i\n", "<loop>", "exec")
    t = time.perf_counter()
    exec(code, {})  # at module level, as `python -c` runs it: its names are globals (a function's locals are faster)
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--grid-repeats", type=int, default=3, help="runs of the paper grid (each ~20-30 s)")
    ap.add_argument("--no-grid", action="store_true", help="leave out the paper grid")
    ap.add_argument("--baseline", help="a checkout of an earlier commit to time beside this code")
    args = ap.parse_args()
    checkouts = {"this code": HERE}
    if args.baseline:
        checkouts = {"baseline": Path(args.baseline).resolve(), **checkouts}
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())} ({os.cpu_count()} cores); "
          f"a Python loop of 10^7 additions: {machine_speed():.2f} s")
    runs: dict[str, list[dict]] = {name: [] for name in checkouts}
    with tempfile.TemporaryDirectory() as tmp:
        for checkout in checkouts.values():  # compile or load each checkout's numba cache once, untimed
            timed(checkout, ["-m", "experiment=paper", *TRIVIAL, f"results_dir={tmp}/warm", "force=true",
                             f"hydra.sweep.dir={tmp}/warm-sweep"])
            timed(checkout, ["agent=ql", *[a for a in TRIVIAL if a != "robustness.setups=0"],  # keeps the design
                             f"results_dir={tmp}/warm-design", f"hydra.run.dir={tmp}/warm-run"])
        for i in range(max(args.repeats, 0 if args.no_grid else args.grid_repeats)):
            for name, checkout in checkouts.items():
                grid = not args.no_grid and i < args.grid_repeats
                runs[name].append(figures(checkout, Path(tmp) / f"{name.replace(' ', '_')}-{i}", grid))
                print(f"  {name} run {i + 1}: " + ", ".join(f"{k} {v:.2f} s" for k, v in runs[name][-1].items()),
                      flush=True)

    def median(name, fig):
        values = [r[fig] for r in runs[name][:args.repeats] if fig in r] if fig != "grid" else \
            [r["grid"] for r in runs[name] if "grid" in r]
        return statistics.median(values)

    def overhead(name):
        return statistics.median((r["multirun13"] - r["multirun1"]) / 12 for r in runs[name][:args.repeats])

    rows = [
        ("python -m ctrl_exp --help", lambda n: median(n, "help"), 1.0),
        ("trivial run, computed (1 session x 10 episodes x 10 steps)", lambda n: median(n, "run"), 1.5),
        ("the same run, already stored", lambda n: median(n, "stored"), 1.5),
        ("the same run with the default 1000-row robustness design", lambda n: median(n, "design"), None),
        ("trivial 13-job multirun (paper grid cells, trivial sizes)", lambda n: median(n, "multirun13"), None),
        ("trivial 1-job multirun (cell=0)", lambda n: median(n, "multirun1"), None),
        ("per-job overhead of a multirun, (T13 - T1) / 12", overhead, 0.1),
    ]
    if not args.no_grid:
        rows.append(("the paper grid end to end (-m experiment=paper)", lambda n: median(n, "grid"), 22.0))
    print(f"load average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; "
          f"the loop: {machine_speed():.2f} s")
    print(f"medians of {args.repeats} runs" + ("" if args.no_grid else f" ({args.grid_repeats} for the paper grid)")
          + (f", in turn with {args.baseline}" if args.baseline else ""))
    for label, f, target in rows:
        values = {n: f(n) for n in checkouts}
        now = values["this code"]
        text = f"{label:<62} {now:7.2f} s"
        if "baseline" in values:
            text += f"  (baseline {values['baseline']:.2f} s, {100 * (now / values['baseline'] - 1):+.0f}%)"
        if target is not None:
            text += f"  target <= {target:g} s: {'met' if now <= target else 'NOT met'}"
        print(text)
    print("CPU seconds (user + system, the command's processes; medians), less sensitive to other work:")
    for fig in ("help", "run", "stored", "design", "multirun13", "multirun1", "grid"):
        cpu = {n: statistics.median(CPU[(str(c), fig)]) for n, c in checkouts.items() if (str(c), fig) in CPU}
        if cpu:
            print(f"  {fig:<11} this code {cpu['this code']:7.2f} s"
                  + (f"  baseline {cpu['baseline']:7.2f} s" if "baseline" in cpu else ""))


if __name__ == "__main__":
    main()
