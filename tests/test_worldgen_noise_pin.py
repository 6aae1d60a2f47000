"""opensimplex is the one package whose private names worldgen uses (worldgen/noise.py), and every
world's bytes depend on its exact output: the installed version must be the one pinned."""

from __future__ import annotations

import tomllib
from importlib.metadata import version
from pathlib import Path

import opensimplex

PINNED = "0.4.5.1"
PYPROJECT = Path(__file__).resolve().parent.parent / "pyproject.toml"


def test_installed_opensimplex_is_the_pinned_version() -> None:
    installed = version("opensimplex")
    for source, found in (("importlib.metadata", installed), ("opensimplex.__version__", opensimplex.__version__)):
        assert found == PINNED, (
            f"opensimplex {found} is installed ({source}), but worldgen is checked against {PINNED} only: "
            "worldgen/noise.py calls its private kernels (opensimplex.internals._init, _noise2, _noise3) and "
            "every world's bytes depend on their exact output. Install opensimplex=={PINNED}, or check the new "
            "version (tests/test_worldgen_golden.py) and change the pin in pyproject.toml and here."
        )


def test_pyproject_pins_the_same_version() -> None:
    deps = tomllib.loads(PYPROJECT.read_text())["project"]["dependencies"]
    pins = [d for d in deps if d.replace(" ", "").startswith("opensimplex")]
    assert pins == [f"opensimplex=={PINNED}"], f"pyproject.toml should pin opensimplex=={PINNED} exactly, found {pins}"
