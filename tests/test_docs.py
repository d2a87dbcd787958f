"""The docs name code that exists: every `rwoa.…` name in README.md and docs/*.md resolves,
and every test they cite is defined in tests/ (so a rename cannot leave the paper map
pointing at nothing)."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_NAME = re.compile(r"`(rwoa(?:\.[A-Za-z_][A-Za-z0-9_]*)+)(?:\(\))?`")
_TEST = re.compile(r"\b(test_[a-z0-9_]+)\b")


def _resolves(dotted: str) -> bool:
    """Whether ``dotted`` is a module, or an attribute path below the longest module
    prefix that imports."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            value = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attribute in parts[cut:]:
            if not hasattr(value, attribute):
                return False
            value = getattr(value, attribute)
        return True
    return False


def _defined_tests() -> set[str]:
    names: set[str] = set()
    for path in (ROOT / "tests").glob("test_*.py"):
        names.update(re.findall(r"^\s*def (test_[a-z0-9_]+)", path.read_text(), re.M))
        names.add(path.stem)  # a test file cited by name
    return names


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_rwoa_name_in_the_docs_exists(doc: Path) -> None:
    missing = sorted({n for n in _NAME.findall(doc.read_text()) if not _resolves(n)})
    assert not missing, f"{doc.name} names code that does not exist: {missing}"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_test_cited_in_the_docs_exists(doc: Path) -> None:
    defined = _defined_tests()
    cited = set(_TEST.findall(doc.read_text()))
    missing = sorted(n for n in cited if n not in defined and not n.endswith("_"))
    assert not missing, f"{doc.name} cites tests that do not exist: {missing}"


def test_the_checks_catch_a_missing_name() -> None:
    assert _resolves("rwoa.modulation.modulated_velocity")
    assert _resolves("rwoa.robot.RobotModel.ee_pose")
    assert not _resolves("rwoa.control._step.fused_step")
    assert not _resolves("rwoa.Obstacle.no_such_attribute")
