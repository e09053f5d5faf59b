"""What every pipeline stage worker does around its science: inputs fetched from the artifact store
into a scratch folder, outputs published under the try's own prefix, the robot loaded once per process."""

from __future__ import annotations

import functools
import shutil
import tempfile
from pathlib import Path

from pipeline.robot.model import Robot, load_robot
from workers.artifacts import ArtifactStore
from workers.contract import StageContext


@functools.lru_cache(maxsize=4)
def robot_named(name: str) -> Robot:
    return load_robot(name)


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
        return robot_named(self.ctx.settings.get("robot", "go2"))

    def fetch(self, name: str) -> Path:
        """An earlier stage's output, as a local file (ArtifactError if it is missing)."""
        if name not in self.ctx.inputs:
            raise KeyError(f"stage {self.ctx.stage} needs an earlier stage's {name!r} output")
        key = self.ctx.inputs[name]
        local = self.scratch / "in" / Path(key).name
        local.parent.mkdir(parents=True, exist_ok=True)
        return Path(self.store.get_file(key, str(local)))

    def publish(self, name: str, path: Path) -> str:
        key = self.store.put_file(f"{self.ctx.output_prefix}/{path.name}", str(path))
        self.outputs[name] = key
        return key

    def out(self, filename: str) -> Path:
        path = self.scratch / "out" / filename
        path.parent.mkdir(parents=True, exist_ok=True)
        return path
