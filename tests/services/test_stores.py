"""Artifact store (fsspec) and dataset store (each accepted motion exactly once)."""

from __future__ import annotations

import json
import threading

import numpy as np
import pyarrow.parquet as pq
import pytest

from pipeline.motion import Motion
from services.dataset import DatasetStore
from workers.artifacts import ArtifactError, ArtifactStore, check_key, run_prefix

STAND = np.array([0, 0, 0.27, 1, 0, 0, 0, *[0.0, 0.9, -1.8] * 4])


def _motion(n=5, name="m"):
    return Motion(np.tile(STAND, (n, 1)), 50.0, name=name, meta={"instruction": "Sit"})


@pytest.mark.parametrize("url", ["local", "memory://unimo-test"])
def test_artifacts_round_trip_under_per_attempt_prefixes(tmp_path, url):
    store = ArtifactStore(str(tmp_path / "a") if url == "local" else url)
    first = store.put_bytes(f"{run_prefix(7, 'generating', 1)}/video.mp4", b"one")
    second = store.put_bytes(f"{run_prefix(7, 'generating', 2)}/video.mp4", b"two")
    assert first == "m00000007/generating/1/video.mp4"
    assert store.get_bytes(first) == b"one" and store.get_bytes(second) == b"two"  # a retry never overwrites
    assert store.list("m00000007") == [first, second]
    assert store.size(first) == 3 and store.exists(second)


@pytest.mark.parametrize("key", ["../etc/passwd", "/etc/passwd", "a/../../b", "a//b", "a\\b", "", "a/./b", "~/x"])
def test_keys_cannot_escape_the_store(key):
    with pytest.raises(ArtifactError):
        check_key(key)


def test_missing_artifact_is_a_clear_error(tmp_path):
    with pytest.raises(ArtifactError, match="missing"):
        ArtifactStore(str(tmp_path)).get_bytes("m00000001/x/1/none.npz")


def test_dataset_writes_each_motion_once_and_indexes_it(tmp_path):
    ds = DatasetStore(tmp_path / "ds")
    assert ds.write(3, _motion(name="first"), {"prompt": "sit", "duration": 0.08, "metrics": {"sem": 0.9}})
    assert not ds.write(3, _motion(name="second"), {"prompt": "other"})  # keyed by motion id
    assert ds.read(3).name == "first"
    assert ds.refresh_index() == 1
    table = pq.read_table(tmp_path / "ds" / "index.parquet").to_pylist()
    assert table[0]["motion_id"] == 3 and table[0]["prompt"] == "sit"
    assert json.loads(table[0]["metrics"]) == {"sem": 0.9}
    info = ds.info()
    assert info["count"] == 1 and info["fps"] == 50.0 and "w x y z" in info["state_layout"]


def test_the_manifest_lists_an_entry_as_soon_as_it_is_written_and_drops_one_removed(tmp_path):
    ds = DatasetStore(tmp_path / "ds")
    for i in (1, 2):
        ds.write(i, _motion(), {"prompt": f"p{i}", "duration": 0.1, "robot": "go2"})
    ds.refresh_index()
    assert [r["motion_id"] for r in ds.page(None, 10)[0]] == [1, 2]  # the index is read and kept
    ds.write(3, _motion(), {"prompt": "p3", "duration": 0.2, "metrics": {"sem": 0.5}, "robot": "a1"})
    ds.remove(1)  # no refresh since
    rows, cursor = ds.page(None, 1)
    assert [r["motion_id"] for r in rows] == [2] and cursor == 2
    rows, cursor = ds.page(2, 10)
    assert rows[0]["motion_id"] == 3 and rows[0]["metrics"] == {"sem": 0.5} and cursor is None
    info = ds.info()
    assert info["count"] == 2 and info["robots"] == {"go2": 1, "a1": 1}
    assert info["total_seconds"] == pytest.approx(0.3)
    ds.refresh_index()
    assert [r["motion_id"] for r in ds.page(None, 10)[0]] == [2, 3]
    assert {k: ds.info()[k] for k in ("count", "robots")} == {k: info[k] for k in ("count", "robots")}


def test_racing_writers_leave_one_copy(tmp_path):
    ds = DatasetStore(tmp_path / "ds")
    results = []
    threads = [
        threading.Thread(target=lambda i=i: results.append(ds.write(9, _motion(name=f"w{i}"), {}))) for i in range(8)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results.count(True) == 1
    assert ds.motion_ids() == [9]
    assert not list((tmp_path / "ds" / "motions").glob("*.tmp"))


def test_prune_removes_entries_whose_acceptance_did_not_commit(tmp_path):
    ds = DatasetStore(tmp_path / "ds")
    for i in (1, 2, 3):
        ds.write(i, _motion(), {})
    assert ds.prune(keep=[1, 3]) == [2]
    assert ds.motion_ids() == [1, 3]
