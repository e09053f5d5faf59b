"""A plain install (`bash infra/setup.sh`, no dev extras) has every library the product imports."""

from __future__ import annotations

import sys
from importlib.metadata import packages_distributions
from pathlib import Path

from bench.device_requirements import closure, dist_name
from tests.infra.imports import imports_of

REPO = Path(__file__).resolve().parents[2]
FIRST_PARTY = {"api", "services", "workers", "pipeline"}


def _imported_modules() -> dict[str, Path]:
    """Top-level module → one product file importing it (lazy imports inside functions included)."""
    found: dict[str, Path] = {}
    for layer in FIRST_PARTY:
        for path in (REPO / layer).rglob("*.py"):
            for module, _ in imports_of(path):
                found.setdefault(module, path.relative_to(REPO))
    return found


def test_every_library_the_product_imports_is_a_runtime_dependency():
    runtime = closure(["unimo"])
    providers = packages_distributions()
    missing = {}
    for module, where in _imported_modules().items():
        if module in FIRST_PARTY or module in sys.stdlib_module_names or module == "__future__":
            continue
        dists = {dist_name(d) for d in providers.get(module, [])}
        assert dists, f"{module} (imported in {where}) is not installed at all"
        if not dists & runtime:
            missing[module] = (sorted(dists), str(where))
    assert not missing, f"imported by the product but only installed as a dev extra or by accident: {missing}"
