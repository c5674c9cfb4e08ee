"""The install layout: four top-level folders map into the ``omnideep`` namespace."""

from __future__ import annotations

import importlib
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def _package_folders() -> dict[str, Path]:
    """Every folder with an ``__init__.py`` under a mapped root, as its dotted package name."""
    mapping = _pyproject()["tool"]["setuptools"]["package-dir"]
    found: dict[str, Path] = {}
    for package, folder in mapping.items():
        base = ROOT / folder
        for init in base.rglob("__init__.py"):
            rel = init.parent.relative_to(base)
            if any(part.startswith((".", "_")) or part == "__pycache__" for part in rel.parts):
                continue
            name = ".".join([package, *rel.parts])
            # a sub-folder of omnideep/ that is itself mapped elsewhere is not double counted
            found.setdefault(name, init.parent)
    return found


def test_every_package_folder_is_listed_in_pyproject():
    listed = set(_pyproject()["tool"]["setuptools"]["packages"])
    on_disk = set(_package_folders())
    assert on_disk - listed == set(), "package folders missing from [tool.setuptools] packages"
    assert listed - on_disk == set(), "packages listed in pyproject.toml without a folder"


@pytest.mark.parametrize("name", ["omnideep.models", "omnideep.datamodules", "omnideep.baselines", "omnideep.export"])
def test_top_level_folders_import_under_omnideep(name):
    module = importlib.import_module(name)
    folder = name.split(".")[1]
    assert Path(module.__file__).resolve().parent == ROOT / folder
