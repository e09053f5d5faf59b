"""The engine: the control plane's services, the stage specs and a dispatcher over Ray, built in one place
for ``unimo run`` and ``unimo serve`` alike."""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from services.acceptance import DatasetAcceptor
from services.container import Services, build_services
from services.dispatcher import Dispatcher
from services.settings import Settings
from workers import runtime
from workers.contract import StageSpec
from workers.stage_specs import product_stages


class StageSpecsError(ValueError):
    """``--pipeline MODULE:ATTR`` names nothing that gives stage specs."""


def load_stage_specs(ref: str) -> list[StageSpec]:
    """``module:attr`` naming a list of StageSpec or a function returning one."""
    module_name, _, attr = ref.partition(":")
    if not attr:
        raise StageSpecsError("expected MODULE:ATTR, e.g. mypkg.stages:stage_specs")
    try:
        target = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise StageSpecsError(f"cannot load {ref}: {exc}") from exc
    specs = target() if callable(target) else target
    if not specs or not all(isinstance(s, StageSpec) for s in specs):
        raise StageSpecsError(f"{ref} did not give a list of StageSpec")
    return list(specs)


@dataclass
class Engine:
    services: Services
    specs: list[StageSpec]

    @property
    def stages(self) -> list[str]:
        return [s.stage for s in self.specs]

    def dispatcher(self, name: str | None = None) -> Dispatcher:
        """A dispatcher over Ray (started here, or joined per the settings) writing accepted motions to the
        dataset."""
        s = self.services.settings
        runtime.connect(s.ray_address, s.ray_num_cpus, token_path=s.home / "ray_auth_token")
        acceptor = DatasetAcceptor(self.services.artifacts, self.services.dataset)
        return Dispatcher(self.services.db, self.specs, self.services.artifacts, s, acceptor=acceptor, name=name)


def build_engine(settings: Settings | None = None, stage_specs: str | None = None) -> Engine:
    """The services once, and the product's stage specs (or those ``stage_specs`` names)."""
    settings = settings or Settings()
    services = build_services(settings)
    specs = (
        load_stage_specs(stage_specs)
        if stage_specs
        else product_stages(settings.stage_resources, alignment_gate=settings.alignment_gate)
    )
    return Engine(services, specs)
