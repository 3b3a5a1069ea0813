"""Time to build the report of the full paper grid:

    python benchmarks/bench_report.py --store DIR [--repeats 3]

DIR is a results store of ``experiment=paper`` (``python benchmarks/bench_paper_grid.py --keep DIR``
makes one). Prints the seconds of each build (in a fresh process, as a user runs it) and the median.
"""

import argparse
import statistics
import subprocess
import sys
import tempfile
import time


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--store", required=True)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    times = []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "ctrl_exp.report", f"results_dir={args.store}",
                            f"report_dir={tmp}", "name=paper"], check=True, stdout=subprocess.DEVNULL)
            times.append(time.perf_counter() - t)
            print(f"report of the paper grid: {times[-1]:.1f} s", flush=True)
    print(f"median over {len(times)} run(s): {statistics.median(times):.1f} s")


if __name__ == "__main__":
    main()
