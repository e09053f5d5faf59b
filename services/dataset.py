"""The dataset store: every accepted motion written exactly once, keyed by motion id.

Layout (a plain folder, readable without unimo):

    motions/m00000042.npz   the motion (unimo.motion/1, 50 Hz) with its language annotations in meta
    rows/m00000042.json     its index row: ids, prompt, instruction, duration, gate metrics
    index.parquet           all rows, rebuilt atomically from rows/
    meta/info.json          format, fps, state layout, count, motions per robot

A write never replaces an existing motion: the file appears with an atomic no-overwrite link, so two
racing writers (a retried try and a zombie) leave one copy.
"""

from __future__ import annotations

import fcntl
import json
import os
import tempfile
import time
from collections import Counter
from collections.abc import Iterable
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from pipeline.motion import Motion
from pipeline.motion.formats.native import read_native, write_native
from workers.artifacts import motion_key

FORMAT = "unimo.dataset/1"
JSON_COLUMNS = "unimo.json_columns"  # index metadata: the columns that hold JSON text of nested values
SETTLED_NS = 100_000_000  # 0.1 s: well past a file system's timestamp tick
STATE_LAYOUT = "root_pos xyz (3), root_quat w x y z (4), joints FL FR RL RR x (hip, thigh, calf) (12)"


def _link_new(src: Path, dst: Path) -> bool:
    """Give `src` the name `dst` unless `dst` exists; True if this call created it."""
    try:
        os.link(src, dst)
        return True
    except FileExistsError:
        return False
    finally:
        src.unlink(missing_ok=True)


class DatasetStore:
    def __init__(self, root: str | Path, fps: float = 50.0):
        self.root = Path(root)
        self.fps = fps
        self._cached: tuple[int, pa.Table] | None = None  # (index mtime, index)
        self._delta: tuple[tuple[int, int, int], _Delta] | None = None  # (index, rows, motions mtimes), delta
        for sub in ("motions", "rows", "meta"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)

    def motion_path(self, motion_id: int) -> Path:
        return self.root / "motions" / f"{motion_key(motion_id)}.npz"

    def _row_path(self, motion_id: int) -> Path:
        return self.root / "rows" / f"{motion_key(motion_id)}.json"

    def contains(self, motion_id: int) -> bool:
        return self.motion_path(motion_id).exists()

    def write(self, motion_id: int, motion: Motion, row: dict[str, Any]) -> bool:
        """Add an accepted motion; False (and nothing changed) if it is already in the dataset."""
        with tempfile.NamedTemporaryFile(dir=self.root / "motions", suffix=".tmp", delete=False) as fh:
            tmp_motion = Path(fh.name)
        write_native(motion, tmp_motion)
        created = _link_new(tmp_motion, self.motion_path(motion_id))
        row_path = self._row_path(motion_id)
        if not row_path.exists():  # also mends a writer that died between the two files
            full_row = {"motion_id": motion_id, "file": f"motions/{motion_key(motion_id)}.npz", **row}
            with tempfile.NamedTemporaryFile("w", dir=self.root / "rows", suffix=".tmp", delete=False) as fh:
                json.dump(full_row, fh, sort_keys=True, default=str)
                tmp_row = Path(fh.name)
            _link_new(tmp_row, row_path)
        return created

    def remove(self, motion_id: int) -> None:
        """Undo a write whose acceptance did not commit."""
        self.motion_path(motion_id).unlink(missing_ok=True)
        self._row_path(motion_id).unlink(missing_ok=True)

    def motion_ids(self) -> list[int]:
        return sorted(int(p.stem[1:]) for p in (self.root / "motions").glob("m*.npz"))

    def _entry_ids(self) -> set[int]:
        """Motions with a file or a row (a writer that died between the two leaves one of them)."""
        return set(self.motion_ids()) | self._row_ids()

    def _row_ids(self) -> set[int]:
        return {int(p.stem[1:]) for p in (self.root / "rows").glob("m*.json")}

    def prune(self, keep: Iterable[int]) -> list[int]:
        """Remove entries not in `keep` (accepted ids); returns what was removed."""
        keep_set = set(keep)
        removed = sorted(i for i in self._entry_ids() if i not in keep_set)
        for motion_id in removed:
            self.remove(motion_id)
        return removed

    def run_ids(self) -> dict[int, int | None]:
        """Motion id → the run id its row records (None for rows written before rows carried one)."""
        out: dict[int, int | None] = {}
        for motion_id in sorted(self._entry_ids()):
            try:
                row_run = json.loads(self._row_path(motion_id).read_text()).get("run_id")
            except (OSError, ValueError):
                row_run = None  # a row missing or torn
            out[motion_id] = row_run if self.contains(motion_id) else None  # no motion file: rewritten too
        return out

    def read(self, motion_id: int) -> Motion:
        return read_native(self.motion_path(motion_id))

    def rows(self) -> list[dict[str, Any]]:
        return [json.loads(p.read_text()) for p in sorted((self.root / "rows").glob("m*.json"))]

    @contextmanager
    def _lock(self):
        with (self.root / "meta" / ".lock").open("w") as fh:
            fcntl.flock(fh, fcntl.LOCK_EX)
            yield

    def refresh_index(self) -> int:
        """Rebuild index.parquet and meta/info.json from the rows; returns the row count."""
        with self._lock():
            rows = self.rows()
            nested = sorted({k for r in rows for k, v in r.items() if isinstance(v, dict | list)})
            flat = [{k: (json.dumps(v, sort_keys=True) if k in nested else v) for k, v in r.items()} for r in rows]
            table = pa.Table.from_pylist(flat) if flat else pa.table({"motion_id": pa.array([], pa.int64())})
            table = table.replace_schema_metadata({JSON_COLUMNS: json.dumps(nested)})
            tmp = self.root / "index.parquet.tmp"
            pq.write_table(table, tmp)
            tmp.replace(self.root / "index.parquet")
            info = {
                "format": FORMAT,
                "fps": self.fps,
                "state_layout": STATE_LAYOUT,
                **_summary(rows),
                "updated_at": datetime.now(UTC).isoformat(),
            }
            tmp_info = self.root / "meta" / "info.json.tmp"
            tmp_info.write_text(json.dumps(info, indent=2))
            tmp_info.replace(self.root / "meta" / "info.json")
            return len(rows)

    def page(self, after: int | None, limit: int) -> tuple[list[dict[str, Any]], int | None]:
        """Index rows with motion ids above ``after``, and the cursor of the next page. Read from index.parquet,
        kept in memory until it changes, and brought up to date with the entries written or removed since its
        last refresh: a motion is listed as soon as it is accepted, and only the new rows' files are opened."""
        table = self._index()
        delta = self._since_refresh(table)
        if delta.removed:
            table = table.filter(~pc.field("motion_id").isin(sorted(delta.removed)))
        if after is not None:
            table = table.filter(pc.field("motion_id") > after)
        rows = _decoded(table.slice(0, limit + 1))
        rows += [r for r in delta.added if after is None or r["motion_id"] > after]
        rows = sorted(rows, key=lambda r: r["motion_id"])[: limit + 1]
        more = len(rows) > limit
        rows = rows[:limit]
        return rows, (rows[-1]["motion_id"] if more and rows else None)

    def _index(self) -> pa.Table:
        path = self.root / "index.parquet"
        if not path.exists():
            self.refresh_index()
        stamp = path.stat().st_mtime_ns
        if self._cached is None or self._cached[0] != stamp:
            self._cached = (stamp, pq.read_table(path))
        return self._cached[1]

    def _since_refresh(self, table: pa.Table) -> _Delta:
        """What changed since ``table`` (the index) was built: rows written (a row is written after its motion,
        so its entry is whole) and indexed motions whose file is gone. Recomputed only when a folder changes."""
        assert self._cached is not None  # _index() came first
        stamp = (self._cached[0], *((self.root / sub).stat().st_mtime_ns for sub in ("rows", "motions")))
        if self._delta is None or self._delta[0] != stamp:
            indexed = set(table.column("motion_id").to_pylist())
            added = [row for i in sorted(self._row_ids() - indexed) if (row := self._read_row(i)) is not None]
            delta = _Delta(added, indexed - set(self.motion_ids()))
            # A folder's mtime ticks coarsely: a change in the tick just listed would not move it, so a listing
            # that close to the last change is not kept.
            if time.time_ns() - max(stamp[1:]) < SETTLED_NS:
                return delta
            self._delta = (stamp, delta)
        return self._delta[1]

    def _read_row(self, motion_id: int) -> dict[str, Any] | None:
        try:
            return json.loads(self._row_path(motion_id).read_text())
        except FileNotFoundError:
            return None  # removed since the folder was listed

    def info(self) -> dict[str, Any]:
        """The dataset's format and totals, as of now (the index's figures with the entries since its refresh)."""
        path = self.root / "meta" / "info.json"
        if not path.exists():
            self.refresh_index()
        info = json.loads(path.read_text())
        table = self._index()
        delta = self._since_refresh(table)
        if not delta.added and not delta.removed:
            return info
        gone = _decoded(table.filter(pc.field("motion_id").isin(sorted(delta.removed)))) if delta.removed else []
        added, removed = _summary(delta.added), _summary(gone)
        robots = Counter(info["robots"]) + Counter(added["robots"])
        robots.subtract(removed["robots"])
        return info | {
            "robots": {k: n for k, n in robots.items() if n > 0},
            "count": info["count"] + added["count"] - removed["count"],
            "total_seconds": info["total_seconds"] + added["total_seconds"] - removed["total_seconds"],
        }


@dataclass(frozen=True)
class _Delta:
    added: list[dict[str, Any]]  # rows written since the index's refresh, by motion id
    removed: set[int]  # indexed motions removed since


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The totals info.json carries for ``rows``."""
    return {
        "robots": dict(Counter(str(r.get("robot") or "go2") for r in rows)),  # older rows: go2
        "count": len(rows),
        "total_seconds": sum(float(r.get("duration") or 0.0) for r in rows),
    }


def _decoded(table: pa.Table) -> list[dict[str, Any]]:
    """Index rows as written: the nested values the index holds as JSON text, parsed."""
    nested = json.loads((table.schema.metadata or {}).get(JSON_COLUMNS.encode(), b"[]"))
    rows = table.to_pylist()
    return [{k: (json.loads(v) if k in nested and isinstance(v, str) else v) for k, v in r.items()} for r in rows]
