"""The control-plane commands end to end: `unimo serve` with a pipeline in its own process, then
`unimo submit` / `status` / `cancel` against it over HTTP, and the embedded (in-process) mode."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time

import httpx
import pytest
from typer.testing import CliRunner

from api.cli.main import app
from tests.conftest import REPO

runner = CliRunner()


def _unimo(*args, env):
    return subprocess.run(
        [sys.executable, "-m", "api.cli.main", *args], capture_output=True, text=True, env=env, cwd=REPO, timeout=120
    )


def test_embedded_submit_status_cancel_and_keys(tmp_path, monkeypatch):
    monkeypatch.setenv("UNIMO_HOME", str(tmp_path))
    prompts = tmp_path / "prompts.jsonl"
    prompts.write_text('{"text": "sit", "instruction": "Sit down"}\n"wave a paw"\n\n')
    result = runner.invoke(app, ["submit", "--file", str(prompts), "--candidates", "2", "--name", "demo"])
    assert result.exit_code == 0, result.output
    assert "2 prompts, 4 motions" in result.stdout
    result = runner.invoke(app, ["status", "--json"])
    assert json.loads(result.stdout)["states"]["pending"] == 4
    assert "demo" in runner.invoke(app, ["status"]).stdout
    assert "4 motions cancelled" in runner.invoke(app, ["cancel", "1"]).stdout
    bad = runner.invoke(app, ["submit", "--settings", str(_write(tmp_path, {"gates": {"nope": 1}})), "sit"])
    assert bad.exit_code == 1 and "nope" in bad.stderr
    created = runner.invoke(app, ["apikey", "create", "alice"])
    assert created.exit_code == 0 and created.stdout.strip().startswith("unimo_")
    assert "alice" in runner.invoke(app, ["apikey", "list"]).stdout
    assert runner.invoke(app, ["apikey", "revoke", "99"]).exit_code == 1


def test_embedded_submit_uploads_the_clips_it_is_given(tmp_path, monkeypatch):
    import numpy as np

    from pipeline.generation.video_io import write_mp4

    monkeypatch.setenv("UNIMO_HOME", str(tmp_path))
    clip = tmp_path / "sit.mp4"
    write_mp4(np.zeros((8, 48, 64, 3), np.uint8), clip, fps=24)
    jsonl = tmp_path / "clips.jsonl"
    jsonl.write_text(json.dumps({"text": "waves", "video": str(clip)}) + "\n")
    result = runner.invoke(app, ["submit", "sits down", "--video", str(clip), "--file", str(jsonl)])
    assert result.exit_code == 0, result.output
    assert "2 prompts, 2 motions" in result.stdout
    uploads = list((tmp_path / "artifacts" / "uploads").rglob("*.mp4"))
    assert len(uploads) == 1 and uploads[0].read_bytes() == clip.read_bytes()  # one clip, stored once
    mismatched = runner.invoke(app, ["submit", "sits", "waves", "--video", str(clip)])
    assert mismatched.exit_code == 2 and "1 --video for 2 prompt arguments" in mismatched.stderr


def _write(tmp_path, data):
    path = tmp_path / "settings.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.slow
def test_serve_dispatches_submitted_work_over_ray(tmp_path):
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    env = os.environ | {
        "UNIMO_HOME": str(tmp_path),
        "PYTHONPATH": str(REPO),
        "UNIMO_POLL_S": "0.05",
        "UNIMO_RAY_NUM_CPUS": "2",
    }
    key = _unimo("apikey", "create", "ci", env=env).stdout.strip()
    server = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "api.cli.main",
            "serve",
            "--port",
            str(port),
            "--pipeline",
            "tests.services.stages:stage_specs",
        ],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        for _ in range(600):
            try:
                if httpx.get(f"{url}/api/v1/health", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.1)
        env_client = env | {"UNIMO_SERVER": url, "UNIMO_API_KEY": key}
        submitted = _unimo("submit", "sit", "reject this", "wave", env=env_client)
        assert submitted.returncode == 0, submitted.stderr
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # polled over HTTP: a CLI process a poll would cost seconds each
            states = httpx.get(f"{url}/api/v1/stats", headers={"Authorization": f"Bearer {key}"}).json()["states"]
            if states["accepted"] + states["rejected"] == 3:
                break
            time.sleep(0.5)
        stats = json.loads(_unimo("status", "--json", env=env_client).stdout)
        assert stats["states"]["accepted"] == 2 and stats["states"]["rejected"] == 1
        manifest = httpx.get(f"{url}/api/v1/dataset").json()
        assert [m["prompt"] for m in manifest["motions"]] == ["sit", "wave"]
    finally:
        server.terminate()
        output = server.communicate(timeout=60)[0]
    assert "dispatching stages" in output
