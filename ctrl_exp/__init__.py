"""ctrl-exp: Control-Tutored Q-learning (CTQL, pCTQL) on the inverted pendulum, reproduced and extended."""

import os
import re
import sys
from importlib.util import find_spec
from pathlib import Path

__version__ = "0.1.0"
CONF_DIR = Path(__file__).resolve().parent.parent / "conf"  # the Hydra configs, beside the package

# numpy's AVX-512 dispatch targets, by the names numpy gives them (they changed in numpy 2.4).
AVX512_TARGETS = {True: "X86_V4 AVX512_ICL AVX512_SPR",
                  False: "AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL "
                         "AVX512_SPR"}


def _numpy_loops_of_every_x86_64() -> None:
    """Ask numpy, before it is first imported, not to use its AVX-512 loops
    (docs/reproducibility.md#reproducing-the-numbers-bit-for-bit).

    On a CPU with AVX-512, numpy computes pow, exp, log and the like with other code (Intel's SVML) than on one
    without, and the last bit can differ. scipy's BCa bootstrap cubes arrays, and one confidence bound of the
    Euler paper grid's report came out 1 ulp apart between two machines. The report's tables must be the same
    bytes on every machine, so every ctrl-exp process uses the loops that every x86-64 CPU with AVX2 runs.
    Nothing is changed where numpy is already imported, or where the user set numpy's variables.
    """
    if "numpy" in sys.modules or {"NPY_DISABLE_CPU_FEATURES", "NPY_ENABLE_CPU_FEATURES"} & set(os.environ):
        return
    spec = find_spec("numpy")
    if spec is None or not spec.submodule_search_locations:
        return
    # numpy's version from its version.py: importlib.metadata would add 40 ms to every command, --help too
    try:
        text = (Path(next(iter(spec.submodule_search_locations))) / "version.py").read_text()
    except OSError:
        return
    found = re.search(r'^version(?:: str)? = "(\d+)\.(\d+)', text, re.MULTILINE)
    if found:  # a name numpy does not know would be an ImportWarning at its import
        os.environ["NPY_DISABLE_CPU_FEATURES"] = AVX512_TARGETS[(int(found[1]), int(found[2])) >= (2, 4)]


_numpy_loops_of_every_x86_64()
