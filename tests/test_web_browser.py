"""The web app in a real headless browser: Debian's chromium (apt package `chromium`, installed by
`make test`) driven by Playwright. A person's key presses fly a citysim episode to its result
line; a recorded run is opened and played and its frames change; each page's screenshot is not
blank. Skipped only when /usr/bin/chromium is absent, and then not under CI (CI=true fails)."""
from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from avos_core import plugins, runner
from avos_core.cli import _compose

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]

if not CHROMIUM.exists():
    if os.environ.get("CI"):
        raise RuntimeError("CI: /usr/bin/chromium is missing (make test installs it: apt package chromium)")
    pytest.skip("no /usr/bin/chromium (apt package chromium; `make test` installs it)", allow_module_level=True)


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(str(tmp_path_factory.mktemp("chromium-profile")), headless=True,
                                                   executable_path=str(CHROMIUM), args=ARGS,
                                                   viewport={"width": 1280, "height": 900})
        ctx.set_default_timeout(30000)
        yield ctx
        ctx.close()


FRAME = "document.querySelector('#pa img.frame')"


def not_blank(png: bytes) -> None:
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    colours = len(np.unique(img.reshape(-1, 3)[::7], axis=0))
    assert img.std() > 10 and colours > 200, f"a blank screenshot (std {img.std():.1f}, {colours} colours)"


def test_a_person_flies_a_citysim_episode_by_key_presses(browser, tmp_path):
    from avos_plugins.web import human

    plugins.load_plugins()
    run_dir = tmp_path / "fly"
    cfg = _compose(["agent=human", "dataset=citysim_mini", "+dataset.limit=1", "runner.step_limit=5", "~llm",
                    "~segmenter", "runner.progress=false", "+agent.planner.port=0", "+agent.planner.linger_s=0",
                    f"+agent.planner.run_dir={run_dir}"])
    t = threading.Thread(target=runner.run, args=(cfg, run_dir), daemon=True)
    t.start()
    deadline = time.monotonic() + 60
    while not human._HUBS and time.monotonic() < deadline:
        time.sleep(0.05)
    hub = next(iter(human._HUBS.values()))
    try:
        page = browser.new_page()
        page.goto(hub.url)
        page.wait_for_selector("body[data-state=flying][data-step='0']")
        page.wait_for_function("document.getElementById('view').complete && document.getElementById('view').naturalWidth == 640")
        not_blank(page.screenshot())
        for k, key in enumerate("wqr", start=1):
            page.keyboard.press(key)
            page.wait_for_selector(f"body[data-step='{k}']")
        assert page.inner_text("#step") == "3" and page.inner_text("#limit") == "5"
        page.keyboard.press("x")
        page.wait_for_selector("#outcome")
        outcome = page.inner_text("#outcome")
        not_blank(page.screenshot())
        t.join(60)
    finally:
        hub.stop()
    rec = json.loads((run_dir / "results.jsonl").read_text())
    assert [s["action"] for s in rec["trace"]] == ["Go Forward", "Turn Left", "Go Up", "Stop"]
    assert rec["agent"] == "human" and rec["stopped"] and rec["steps"] == 4
    assert outcome.startswith("Success" if rec["success"] else "Not a success") and rec["outcome"] in outcome


def test_a_recorded_run_is_opened_and_played(browser, tmp_path):
    from avos_plugins.web.server import Server, create_app

    plugins.load_plugins()
    root = tmp_path / "outputs"
    run_dir = root / "runs" / "walk"
    cfg = _compose(["agent=random_walk", "dataset=citysim_mini", "+dataset.limit=1", "runner.step_limit=6", "~llm",
                    "~segmenter", "runner.progress=false"])
    runner.run(cfg, run_dir)
    server = Server(create_app(None, [root]), "127.0.0.1", 0)
    try:
        page = browser.new_page()
        page.goto(f"http://127.0.0.1:{server.port}/replay")
        page.click("text=runs/walk")
        page.wait_for_selector("#episodes a")
        assert "never_near" in page.inner_text("#fails") or "success" in page.inner_text("#fails")
        not_blank(page.screenshot())
        page.click("#episodes a")
        frame = page.locator("#pa img.frame")
        page.wait_for_function(f"(i => i && i.complete && i.naturalWidth == 640)({FRAME})")
        first = frame.screenshot()
        page.click("#play")
        page.wait_for_selector("body[data-step='6']", timeout=20000)
        page.wait_for_function(f"(i => i.complete && i.src.endsWith('t=6'))({FRAME})")
        last = frame.screenshot()
        assert first != last, "the view did not change while the episode played"
        not_blank(page.screenshot())
    finally:
        server.stop()
