"""The layer table of ../shared/docs/ARCHITECTURE.md is the law of imports: each layer imports only the layers
below it (lazy imports inside functions included)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.infra.imports import imports_of

REPO = Path(__file__).resolve().parents[2]
FIRST_PARTY = {"api", "services", "workers", "pipeline", "migrations"}
MAY_IMPORT = {
    "api": {"api", "services", "pipeline"},
    "services": {"services", "workers", "pipeline"},
    "workers": {"workers", "pipeline"},
    "pipeline": {"pipeline"},
    "migrations": {"services"},
}


@pytest.mark.parametrize("layer", sorted(MAY_IMPORT))
def test_a_layer_imports_only_the_layers_below_it(layer):
    wrong = [
        f"{path.relative_to(REPO)}:{line} imports {package}"
        for path in sorted((REPO / layer).rglob("*.py"))
        for package, line in sorted(set(imports_of(path)))
        if package in FIRST_PARTY and package not in MAY_IMPORT[layer]
    ]
    assert not wrong, f"{layer} may import only {sorted(MAY_IMPORT[layer])}: " + "; ".join(wrong)
