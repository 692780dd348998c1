"""Controllers for qcar-gym: the hand-written baselines and trained policies.

``from agents import LockedWheel, RuleBasedABS, OracleSlipController, run_episode`` gives the
baselines of :mod:`agents.baselines`; ``load_policy``, ``TrainedPolicy`` and
``PolicyLoadError`` (:mod:`agents.policy`) are imported on first use, so that importing the
baselines does not load the training stack.
"""

from __future__ import annotations

import importlib
from typing import Any

from agents.baselines import LockedWheel, OracleSlipController, RuleBasedABS, run_episode

#: Names served lazily from :mod:`agents.policy`.
_POLICY_NAMES = ("PolicyLoadError", "TrainedPolicy", "load_policy")


def __getattr__(name: str) -> Any:
    if name in _POLICY_NAMES:
        return getattr(importlib.import_module("agents.policy"), name)
    raise AttributeError(f"module 'agents' has no attribute {name!r}")


__all__ = [
    "LockedWheel",
    "OracleSlipController",
    "PolicyLoadError",
    "RuleBasedABS",
    "TrainedPolicy",
    "load_policy",
    "run_episode",
]
