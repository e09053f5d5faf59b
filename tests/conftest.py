"""Shared fixtures: the robot models and the read-only shared material beside the repository."""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text

# Compiled kernels outlive the run and /tmp, for every test and the Ray workers they start: Warp's (≈ 90 s to
# build cold on 2 cores) and inductor's (≈ 60 s).
_CACHE = Path.home() / ".cache" / "unimo"
os.environ.setdefault("WARP_CACHE_PATH", str(_CACHE / "warp"))
os.environ.setdefault("TORCHINDUCTOR_CACHE_DIR", str(_CACHE / "inductor"))

# Importing pipeline first picks the offscreen GL backend (EGL, else OSMesa) before mujoco loads.
from pipeline.robot.sampling import random_states  # noqa: E402, F401 - re-exported for the tests

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("UNIMO_SHARED", REPO.parent / "shared"))
MENAGERIE_GO2 = SHARED / "assets" / "unitree_go2" / "scene.xml"
MOCAP_DIR = SHARED / "data" / "ai4animation_go2"


@pytest.fixture(scope="session")
def go2():
    from pipeline.robot.model import load_robot

    return load_robot("go2")


@pytest.fixture(scope="session")
def menagerie_go2():
    if not MENAGERIE_GO2.exists():
        pytest.fail(f"shared material missing: {MENAGERIE_GO2} (set UNIMO_SHARED)")
    from pipeline.robot.model import load_robot

    return load_robot("go2", model_path=MENAGERIE_GO2)


@pytest.fixture(scope="session")
def mocap_files() -> list[Path]:
    files = sorted(p for p in MOCAP_DIR.glob("*.txt") if p.name != "LICENSE.txt")
    if not files:
        pytest.fail(f"shared mocap clips missing in {MOCAP_DIR} (set UNIMO_SHARED)")
    return files


PG_ADMIN_URL = os.environ.get("UNIMO_TEST_PG", "postgresql+psycopg://postgres@127.0.0.1:5432/test")


@pytest.fixture(scope="session")
def pg_url():
    """A fresh PostgreSQL database for this test session (dropped at the end)."""
    name = f"unimo_test_{uuid.uuid4().hex[:8]}"
    admin = create_engine(PG_ADMIN_URL, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as conn:
            conn.execute(text(f'CREATE DATABASE "{name}"'))
    except Exception as exc:
        pytest.fail(f"PostgreSQL at {PG_ADMIN_URL} is required (infra/test.sh starts one): {exc}")
    url = PG_ADMIN_URL.rsplit("/", 1)[0] + f"/{name}"
    yield url
    with admin.connect() as conn:
        conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    admin.dispose()


@pytest.fixture(params=["sqlite", "postgresql"])
def db(request, tmp_path):
    from services.db import Database

    if request.param == "sqlite":
        database = Database(f"sqlite:///{tmp_path / 'unimo.db'}")
    else:
        database = Database(request.getfixturevalue("pg_url"))
        with database.engine.begin() as conn:
            conn.execute(text("TRUNCATE stage_runs, motions, prompts, batches, api_keys RESTART IDENTITY CASCADE"))
    yield database
    database.dispose()


@pytest.fixture(scope="session")
def ray_local():
    import ray

    if not ray.is_initialized():
        ray.init(
            num_cpus=2,
            include_dashboard=False,
            log_to_driver=False,
            runtime_env={"env_vars": {"PYTHONPATH": os.getcwd()}},
        )
    yield ray
    ray.shutdown()


@pytest.fixture(scope="session")
def tiny_wan22(tmp_path_factory) -> Path:
    """A Wan2.2-I2V-A14B-shaped diffusers folder with tiny random weights."""
    from tests.tiny_models import save_tiny_wan22

    return save_tiny_wan22(tmp_path_factory.mktemp("models") / "wan22")


@pytest.fixture(scope="session")
def tiny_dinov2(tmp_path_factory) -> Path:
    from tests.tiny_models import save_tiny_dinov2

    return save_tiny_dinov2(tmp_path_factory.mktemp("models") / "dinov2")


@pytest.fixture(scope="session")
def tiny_finetune_set(tmp_path_factory) -> Path:
    """Three short 32×32 clips with prompts, in the fine-tuning set's layout."""
    from tests.tiny_models import write_tiny_finetune_set

    return write_tiny_finetune_set(tmp_path_factory.mktemp("finetune_set"))
