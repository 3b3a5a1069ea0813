import hashlib
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TINY = ["sessions=2", "episodes=30", "steps=50", "metrics.n_minus=30", "robustness.setups=5", "progress=false"]


def cli(args, cwd, module="ctrl_exp", timeout=240, **kw):
    env = dict(os.environ, HYDRA_FULL_ERROR="0")
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env, **kw)


def store_digest(results_dir) -> dict:
    """Every result file's hash, per set-up folder (meta.json holds timings and is left out)."""
    out = {}
    for d in sorted(Path(results_dir).iterdir()):
        if d.name.startswith("."):
            continue
        out[d.name] = {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in sorted(d.iterdir())
                       if f.name != "meta.json"}
    return out
