"""A set-up's store identity: everything that changes its numbers, and nothing else, in one canonical form; its
hash names the set-up's folder in the store (store.py).

Two set-ups with one identity are one computation and share one folder, so a field left out lets set-ups that differ
in it be served each other's results, and a field put in that changes no number computes the same bits twice.
Numbers arrive as the engine's dataclasses hold them (``errors.as_declared``: 1, 1.0 and 1e0 are one float), and
what a set-up does not read is absent (omega only for pCTQL, the tutor only where one is asked). Not the session
count: session s is the same numbers in every set-up's store (``agents.session_rng``). The identity is built from
spec.py's declarations (each setting's place, value, readers and, for the later ones, the value it is left out at);
tests/test_spec.py holds it to each setting's identity decision, and tests/test_pinned_keys.py pins the paper's
keys.
"""

from __future__ import annotations

import hashlib
import json

from . import spec
from .agents import Setup

STORE_VERSION = 2  # 2: one part per session with manifests, no session count in the identity, floats as floats


def of(setup: Setup, seed: int, robustness: dict) -> dict:
    """Everything that changes a set-up's numbers, and nothing else: each declared setting that enters the identity
    (spec.py: ``at``), where the set-up reads it, unless it has the value it is left out at. Not the session count:
    session s is the same numbers in every set-up's store."""
    d = {"store_version": STORE_VERSION}
    for s in spec.settings():
        if s.at is None or (s.reads is not None and not s.reads(setup)):
            continue
        value = getattr(setup, s.at) if s.value is None else s.value(setup, seed, robustness)
        if s.omitted is not spec.ALWAYS and value == s.omitted:
            continue
        *parents, name = s.at.split(".")
        node = d
        for part in parents:
            node = node.setdefault(part, {})
        node[name] = list(value) if isinstance(value, tuple) else value
    return d


def key(setup: Setup, ident: dict) -> str:
    digest = hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:12]
    omega = f"-w{setup.omega:g}" if setup.agent == "pctql" else ""
    learner = "" if setup.learner == "q" else f"-{setup.learner.replace('_', '')}"
    return f"{setup.agent}{learner}-{setup.reward.name}{omega}-{digest}"
