"""What every pipeline stage worker does around its science: inputs fetched from the artifact store
into a scratch folder, outputs published under the try's own prefix (only the names its spec declares),
the batch's robot loaded once per process."""

from __future__ import annotations

import functools
import shutil
import tempfile
from pathlib import Path

from pipeline.robot.model import Robot, load_robot
from workers.artifacts import ArtifactStore
from workers.contract import StageContext
from workers.deployment import RobotSource


@functools.lru_cache(maxsize=4)
def _robot(source: RobotSource) -> Robot:
    return load_robot(source.description, model_path=source.model)


class StageIO:
    def __init__(self, ctx: StageContext):
        self.ctx = ctx
        self.store = ArtifactStore(ctx.artifacts_url)
        self.scratch = Path(tempfile.mkdtemp(prefix=f"unimo-{ctx.stage}-"))
        self.outputs: dict[str, str] = {}

    def __enter__(self) -> StageIO:
        return self

    def __exit__(self, *exc: object) -> None:
        shutil.rmtree(self.scratch, ignore_errors=True)

    @property
    def robot(self) -> Robot:
        return _robot(self.ctx.deployment.robot(self.ctx.robot))

    def fetch(self, name: str) -> Path:
        """An earlier stage's output, as a local file (ArtifactError if it is missing)."""
        if name not in self.ctx.inputs:
            raise KeyError(f"stage {self.ctx.stage} was not given {name!r}: declare it in its spec's needs")
        key = self.ctx.inputs[name]
        local = self.scratch / "in" / Path(key).name
        local.parent.mkdir(parents=True, exist_ok=True)
        return Path(self.store.get_file(key, str(local)))

    def publish(self, name: str, path: Path) -> str:
        if name not in self.ctx.makes:
            raise KeyError(f"stage {self.ctx.stage} publishes {name!r}, which its spec does not declare in makes")
        key = self.store.put_file(f"{self.ctx.output_prefix}/{path.name}", str(path))
        self.outputs[name] = key
        return key

    def out(self, filename: str) -> Path:
        path = self.scratch / "out" / filename
        path.parent.mkdir(parents=True, exist_ok=True)
        return path
