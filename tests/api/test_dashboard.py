"""The dashboard in headless Chromium (Debian's, driven by Playwright): it renders seeded data, its
numbers match the stats endpoint, and the test leaves a screenshot."""

from __future__ import annotations

import os
import shutil
import socket
import threading
import time
from pathlib import Path

import httpx
import pytest
import uvicorn

from api.app import create_app
from services import records
from services.lifecycle import STAGES
from tests.seed import seed_batch

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@pytest.fixture
def live_server(services):
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(create_app(services), host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}"
    for _ in range(100):
        try:
            if httpx.get(f"{url}/api/v1/health", timeout=1).status_code == 200:
                break
        except httpx.HTTPError:
            time.sleep(0.05)
    yield url
    server.should_exit = True
    thread.join(timeout=10)


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian chromium is installed by infra/setup.sh dev")
def test_dashboard_renders_the_funnel_and_matches_the_stats_endpoint(services, live_server, tmp_path):
    from playwright.sync_api import sync_playwright

    if services.db.dialect != "sqlite":
        pytest.skip("one database is enough for the browser test")
    seed_batch(services.db, services.artifacts, n=60, name="seeded batch")
    with services.db.session() as s:  # and a motion that brought its video
        brought = {"video": "imports/clip.mp4", "video_meta": "video_meta/clip.json"}
        records.create_batch(s, [records.PromptIn("sits down", {"imported": brought})], {}, name="brought")
        records.start_pending(s, STAGES, limit=100)
    stats = httpx.get(f"{live_server}/api/v1/stats").json()
    assert stats["imported"] == 1
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1400, "height": 1100})
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(live_server)
        page.wait_for_selector("body[data-loaded=true]", timeout=15_000)
        assert errors == []
        assert page.locator(".card[data-state=total] .n").inner_text() == str(stats["total"])
        assert page.locator(".card[data-state=accepted] .n").inner_text() == str(stats["states"]["accepted"])
        for gate in stats["funnel"]:
            row = page.locator(f"#funnel-table tr[data-stage={gate['stage']}]")
            assert row.locator(".entered").inner_text() == str(gate["entered"])
            assert row.locator(".passed").inner_text() == str(gate["passed"])
            assert row.locator(".rejected").inner_text() == str(gate["rejected"])
            expected = "—" if gate["pass_rate"] is None else f"{100 * gate['pass_rate']:.1f} %"
            assert row.locator(".pass-rate").inner_text() == expected
        assert page.locator("canvas[data-metric='semantic_gate.similarity']").count() == 1
        assert page.locator("#batches-table tr[data-batch]").count() == 2
        assert "1 motions brought their video" in page.locator("#imported-note").inner_text()
        assert stats["tracking_paths"]
        for path, n in stats["tracking_paths"].items():
            row = page.locator(f"#paths-table tr[data-path={path}]")
            assert row.locator(".accepted").inner_text() == str(n["accepted"])
            assert row.locator(".rejected").inner_text() == str(n["rejected"])
        assert page.locator("#motions-table a", has_text="video").count() > 0
        shot = tmp_path / "dashboard.png"
        page.screenshot(path=str(shot), full_page=True)
        browser.close()
    assert shot.stat().st_size > 10_000
    if out := os.environ.get("UNIMO_SCREENSHOT_DIR"):
        Path(out).mkdir(parents=True, exist_ok=True)
        shutil.copy(shot, Path(out) / "dashboard.png")


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian chromium is installed by infra/setup.sh dev")
def test_where_reads_need_a_key_the_dashboard_asks_for_one_and_then_loads(services, live_server, token):
    from playwright.sync_api import sync_playwright

    if services.db.dialect != "sqlite":
        pytest.skip("one database is enough for the browser test")
    seed_batch(services.db, services.artifacts, n=12, name="private batch")
    services.settings.require_keys_for_reads = True
    total = httpx.get(f"{live_server}/api/v1/stats", headers={"Authorization": f"Bearer {token}"}).json()["total"]
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page()
        page.goto(live_server)
        page.wait_for_selector("#key-form:not([hidden])", timeout=15_000)
        page.fill("#key-input", token)
        page.click("#key-form button")
        page.wait_for_selector("body[data-loaded=true]", timeout=15_000)
        assert page.locator(".card[data-state=total] .n").inner_text() == str(total)
        with page.expect_popup() as popup:
            page.locator("#motions-table a", has_text="video").first.click()
        assert popup.value.url.startswith("blob:")  # fetched with the key, handed to the browser
        browser.close()
