"""Wall time of the whole paper grid, end to end, as a user runs it:

    python benchmarks/bench_paper_grid.py [--repeats 1] [--keep DIR]

runs ``python -m ctrl_exp -m experiment=paper`` (13 set-ups x 10 sessions x 10000 episodes x 400 steps,
plus 1000 robustness set-ups per session) into a fresh results store and prints the seconds.
"""

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--keep", help="results_dir to keep the store in (default: a temporary folder)")
    args = ap.parse_args()
    times = []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as tmp:
            results = args.keep or str(Path(tmp) / "results")
            cmd = [sys.executable, "-m", "ctrl_exp", "-m", "experiment=paper", f"results_dir={results}",
                   f"hydra.sweep.dir={tmp}/sweep", "progress=false", "force=true"]
            t = time.perf_counter()
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            times.append(time.perf_counter() - t)
            print(f"paper grid end to end: {times[-1]:.1f} s", flush=True)
    print(f"median over {len(times)} run(s): {statistics.median(times):.1f} s")


if __name__ == "__main__":
    main()
