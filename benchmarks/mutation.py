"""Mutation score of the pure modules: how many deliberately wrong versions of the code the tests catch.

    python benchmarks/mutation.py [--no-run] [--children N] [--survivors]

Runs mutmut (configured in pyproject.toml, [tool.mutmut]: the modules it mutates and the fast tests it runs
against each mutant) with Hypothesis's ``thorough`` profile, then prints per module the mutants killed, survived,
timed out and without a covering test, and the score killed / (killed + survived + timeout). Mutants listed in
docs/testing.md as equivalent (they behave like the original on every input) are counted apart. Target: at least 90%
per module. Not part of .ci/run: a full run takes most of an hour on 2 cores. --no-run reads the last run's results
(mutants/*.meta); --survivors lists each surviving mutant's name (``mutmut show <name>`` prints its diff).
"""

import argparse
import json
import os
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STATUS = {1: "killed", 3: "killed", 0: "survived", 5: "no tests", 33: "no tests", 34: "skipped", 36: "timeout",
          24: "timeout", -24: "timeout", 152: "timeout", 255: "timeout", None: "not checked"}


def equivalent() -> set[str]:
    """The mutant names docs/testing.md lists as equivalent (a line `- `name`: why`)."""
    page = ROOT / "docs" / "testing.md"
    return set(re.findall(r"^- `([\w.]+__mutmut_\d+)`", page.read_text(), re.M)) if page.is_file() else set()


def results() -> dict[str, Counter]:
    out = {}
    same = equivalent()
    for meta in sorted((ROOT / "mutants").rglob("*.py.meta")):
        codes = json.loads(meta.read_text())["exit_code_by_key"]
        module = str(meta.relative_to(ROOT / "mutants")).removesuffix(".meta")
        out[module] = Counter("equivalent" if k in same else STATUS.get(v, "suspicious") for k, v in codes.items())
        out[module]["_survivors"] = [k for k, v in codes.items() if STATUS.get(v) == "survived" and k not in same]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-run", action="store_true")
    parser.add_argument("--children", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--survivors", action="store_true")
    args = parser.parse_args()
    if not args.no_run:
        env = dict(os.environ, HYPOTHESIS_PROFILE="thorough")
        subprocess.run([sys.executable, "-m", "mutmut", "run", "--max-children", str(args.children)], cwd=ROOT,
                       env=env, check=False, stdout=subprocess.DEVNULL)
    rows = results()
    if not rows:
        sys.exit("no mutation results: run without --no-run first")
    print(f"{'module':<26}{'killed':>8}{'survived':>10}{'timeout':>9}{'no test':>9}{'equiv.':>8}{'score':>8}")
    for module, c in rows.items():
        judged = c["killed"] + c["survived"] + c["timeout"]
        score = (c["killed"] + c["timeout"]) / judged if judged else float("nan")
        print(f"{module:<26}{c['killed']:>8}{c['survived']:>10}{c['timeout']:>9}{c['no tests']:>9}"
              f"{c['equivalent']:>8}{score:>8.1%}{'' if score >= 0.9 else '  below the 90% target'}")
        if args.survivors:
            for name in c["_survivors"]:
                print(f"    survived: {name}")


if __name__ == "__main__":
    main()
