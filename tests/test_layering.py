"""The package's layers import only downwards (read from the sources, nothing is run)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def _sources(*folders: str) -> list[Path]:
    return [p for folder in folders for p in (ROOT / folder).rglob("*.py")]


SCRIPTS = [ROOT / "train.py", ROOT / "evaluate.py", ROOT / "sweep.py"]


def test_only_the_env_layer_imports_the_kernel():
    allowed = (ROOT / "qcar_gym" / "envs", ROOT / "qcar_gym" / "vector")
    offenders = [
        str(path.relative_to(ROOT))
        for path in [*_sources("qcar_gym", "agents", "benchmarks"), *SCRIPTS]
        if not any(path.is_relative_to(folder) for folder in allowed)
        and "qcar_gym.envs.kernel" in _imports(path)
    ]
    assert not offenders


def test_the_package_never_imports_agents():
    offenders = [
        str(path.relative_to(ROOT))
        for path in _sources("qcar_gym")
        if any(name == "agents" or name.startswith("agents.") for name in _imports(path))
    ]
    assert not offenders


def test_the_model_knows_nothing_of_gymnasium_or_the_env():
    offenders = [
        str(path.relative_to(ROOT))
        for path in _sources("qcar_gym/model", "qcar_gym/integrators")
        if any(
            name.split(".")[0] in ("gymnasium", "stable_baselines3", "torch")
            or name.startswith(("qcar_gym.envs", "qcar_gym.vector"))
            for name in _imports(path)
        )
    ]
    assert not offenders
