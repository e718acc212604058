"""End to end in a real headless Chromium (Debian's ``chromium``, driven by Playwright's Python package).

The test starts ``dgac studio`` as a person would, opens the printed URL, records
two demonstrations with key presses (reloading the page during a recording),
saves the dataset, teaches a tiny run (refusing a second one meanwhile), waits
for the learning curve to show two points, plays the taught policy, takes over
from it (a correction) and starts teaching again from the next dataset version,
checks the token guard and a path-escape attempt, restarts the studio to check
that nothing recorded is lost, records two teacher episodes with "Teacher x N", and saves the screenshots of docs/studio.md
(``DGAC_STUDIO_SCREENSHOTS=docs`` puts them there; by default they stay in the
test's temporary folder, so a test run leaves the tree as it was). It prints the view's
frame rate as the page counted it and the tiny teach's time.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

SCREENSHOTS_ENV = "DGAC_STUDIO_SCREENSHOTS"
"""A folder to save the screenshots in (``docs`` for docs/studio.md's); by default they stay in the test's tmp dir."""
STEP_TIMEOUT_MS = 180_000
"""A guard against a hung page, not a timing assertion."""


def _chromium() -> str:
    """The chromium executable, or skip (fail under CI=true) with a one-line reason."""
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    reason = None
    if path is None:
        reason = "chromium is not installed (apt-get install chromium)"
    else:
        try:
            import playwright.sync_api  # noqa: F401
        except ImportError:
            reason = "Playwright's Python package is not installed (pip install -e '.[test]')"
    if reason is not None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"the browser test must run under CI: {reason}")
        pytest.skip(reason)
    assert path is not None
    return path


class StudioProcess:
    """``dgac studio`` in a child process; :attr:`url` is the URL it printed."""

    def __init__(self, workspace: Path) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-m", "dgac.cli.main", "studio", "--workspace", str(workspace)],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        assert self.process.stdout is not None
        first = self.process.stdout.readline()
        match = re.match(r"dgac studio: (http://127\.0\.0\.1:\d+/\?token=(\S+))$", first.strip())
        if match is None:
            self.process.kill()
            pytest.fail(f"dgac studio printed {first!r} instead of its URL")
        self.url, self.token = match[1], match[2]
        self.base = self.url.split("/?")[0]

    def stop(self) -> int:
        """Ctrl-C, as a person would; the exit status."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                return self.process.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.process.kill()
        return self.process.wait()


@pytest.fixture
def browser() -> Iterator[Any]:
    executable = _chromium()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(executable_path=executable, headless=True)
        try:
            yield launched
        finally:
            launched.close()


def _record_by_keys(page: Any, keys: list[str], hold_ms: int) -> None:
    """Press Record, hold ``keys`` for ``hold_ms``, release them and press Stop; wait for the new row."""
    rows = page.locator("#episodes tbody tr").count()
    page.click("#record")
    page.wait_for_function("document.getElementById('mode').textContent === 'recording'", timeout=STEP_TIMEOUT_MS)
    for key in keys:
        page.keyboard.down(key)
    page.wait_for_timeout(hold_ms)
    for key in keys:
        page.keyboard.up(key)
    page.click("#stop")
    page.wait_for_function(
        f"document.querySelectorAll('#episodes tbody tr').length === {rows + 1}", timeout=STEP_TIMEOUT_MS
    )


def test_a_person_demonstrates_teaches_and_watches_in_the_browser(browser: Any, tmp_path: Path) -> None:
    workspace = tmp_path / "studio"
    shots = Path(os.environ.get(SCREENSHOTS_ENV) or tmp_path)
    shots.mkdir(parents=True, exist_ok=True)
    studio = StudioProcess(workspace)
    try:
        page = browser.new_page(viewport={"width": 1300, "height": 1000})
        # The token guard: without the token, neither the page nor the API.
        assert page.goto(studio.base + "/").status == 401
        assert page.goto(studio.base + "/api/episodes/static").status == 401
        page.goto(studio.url)
        page.wait_for_function("document.getElementById('conn').textContent === 'connected'", timeout=STEP_TIMEOUT_MS)
        page.wait_for_function("Number(document.getElementById('fps').textContent) >= 0", timeout=STEP_TIMEOUT_MS)

        # Demonstrate: two episodes driven with the keyboard (arrows and WASD, Q for depth).
        page.click("#record")
        page.wait_for_function("document.getElementById('mode').textContent === 'recording'", timeout=STEP_TIMEOUT_MS)
        page.keyboard.down("ArrowUp")
        page.keyboard.down("q")
        page.wait_for_timeout(1500)
        frame_rate = int(page.text_content("#fps") or 0)
        page.screenshot(path=str(shots / "studio-demonstrate.png"))
        page.keyboard.up("q")
        page.keyboard.up("ArrowUp")
        page.click("#stop")
        page.wait_for_function("document.querySelectorAll('#episodes tbody tr').length === 1", timeout=STEP_TIMEOUT_MS)
        # A reload during a recording loses nothing: the studio records on, the page picks it up again.
        page.click("#record")
        page.wait_for_function("document.getElementById('mode').textContent === 'recording'", timeout=STEP_TIMEOUT_MS)
        page.reload()
        page.wait_for_function("document.getElementById('mode').textContent === 'recording'", timeout=STEP_TIMEOUT_MS)
        page.click("#view")  # a click sends the hand to that point of the image, and starts the episode
        page.wait_for_function("Number(document.getElementById('step').textContent) >= 1", timeout=STEP_TIMEOUT_MS)
        page.click("#stop")
        page.wait_for_function("document.querySelectorAll('#episodes tbody tr').length === 2", timeout=STEP_TIMEOUT_MS)
        page.once("dialog", lambda dialog: dialog.accept())  # "Delete episode 2?"
        page.locator("#episodes tbody tr:nth-child(2) button.delete").click()
        page.wait_for_function("document.querySelectorAll('#episodes tbody tr').length === 1", timeout=STEP_TIMEOUT_MS)
        _record_by_keys(page, ["w", "d", "q"], 1200)
        sources = page.locator("#episodes tbody tr td:nth-child(3)").all_text_contents()
        assert sources == ["person", "person"]
        steps = [int(s) for s in page.locator("#episodes tbody tr td:nth-child(5)").all_text_contents()]
        assert all(s > 0 for s in steps)

        # A name that would leave the workspace is refused, with the error in the page.
        page.fill("#dataset-name", "../../escape")
        page.click("#save")
        page.wait_for_selector("#error", state="visible", timeout=STEP_TIMEOUT_MS)
        assert "not allowed" in (page.text_content("#error-text") or "")
        page.click("#error-close")
        assert not any(p.name == "escape" for p in tmp_path.rglob("escape"))

        # Save, then teach a tiny run from the two demonstrations.
        page.fill("#dataset-name", "demos")
        page.click("#save")
        page.wait_for_function("[...document.querySelectorAll('#teach-dataset option')].some(o => o.value === 'demos-v0')",
                               timeout=STEP_TIMEOUT_MS)
        assert (workspace / "datasets" / "demos-v0" / "dataset" / "data" / "main_data.hdf5").is_file()
        page.fill("#run-name", "tiny")
        page.fill("#teach-steps", "1024")
        page.fill("#teach-every", "512")
        page.click("details summary")
        page.fill("#teach-actor-epochs", "2")
        page.fill("#teach-actor-steps", "512")
        page.fill("#teach-critic-epochs", "1")
        page.fill("#teach-eval-episodes", "1")
        page.fill("#teach-seeds", "2")
        # One PPO rollout of 512 steps (the paper preset's is 4000), so 1024 steps are two updates.
        page.fill("#teach-preset", "paper:n_steps=512")
        page.uncheck("#teach-compare")
        started = time.monotonic()
        page.click("#teach")
        page.wait_for_function("document.getElementById('run-shown').textContent === 'tiny'", timeout=STEP_TIMEOUT_MS)
        # A second teach while this one runs is refused, with the reason in the page.
        page.fill("#run-name", "second")
        page.click("#teach")
        page.wait_for_selector("#error", state="visible", timeout=STEP_TIMEOUT_MS)
        assert page.text_content("#error-text") == (
            "run 'tiny' is still going; wait for it or cancel it before starting another"
        )
        page.click("#error-close")
        page.wait_for_function("Number(document.getElementById('curve').dataset.points) >= 2", timeout=STEP_TIMEOUT_MS)
        page.screenshot(path=str(shots / "studio-teach.png"))
        page.wait_for_function("document.getElementById('phase').textContent === 'done'", timeout=STEP_TIMEOUT_MS)
        teach_seconds = time.monotonic() - started
        assert page.locator("#comparison tbody tr").count() == 2  # pre-trained and taught, on the same seeds

        # Watch: play the taught policy in the live view.
        page.select_option("#play-policy", "taught")
        page.click("#play")
        page.wait_for_function("document.getElementById('mode').textContent === 'playing'", timeout=STEP_TIMEOUT_MS)
        page.wait_for_function("Number(document.getElementById('step').textContent) >= 30", timeout=STEP_TIMEOUT_MS)
        page.screenshot(path=str(shots / "studio.png"), full_page=True)
        page.click("#stop")
        page.wait_for_function("document.getElementById('note').textContent.includes('tiny: taught played')",
                               timeout=STEP_TIMEOUT_MS)

        # Correct: a key pressed while the policy plays takes over; the rest is recorded as a correction.
        page.click("#play")
        page.wait_for_function("Number(document.getElementById('step').textContent) >= 10", timeout=STEP_TIMEOUT_MS)
        page.keyboard.down("ArrowUp")
        page.wait_for_function("document.getElementById('mode').textContent === 'correcting'", timeout=STEP_TIMEOUT_MS)
        page.wait_for_timeout(500)
        page.keyboard.up("ArrowUp")
        page.click("#stop")
        page.wait_for_function("document.querySelectorAll('#episodes tbody tr').length === 3", timeout=STEP_TIMEOUT_MS)
        assert page.locator("#episodes tbody tr td:nth-child(3)").all_text_contents() == ["person", "person", "correction"]
        # Teach again from all three: the next dataset version and a new run with the same settings.
        page.click("#again")
        page.wait_for_function("document.getElementById('run-shown').textContent === 'tiny-2'", timeout=STEP_TIMEOUT_MS)
        assert (workspace / "datasets" / "demos-v1" / "manifest.json").is_file()
        page.click("#cancel")
        page.wait_for_function("document.getElementById('phase').textContent === 'cancelled'", timeout=STEP_TIMEOUT_MS)
        # A wrong token is refused by the API the page uses.
        status = page.evaluate(
            "fetch('/api/state', {headers: {'X-Studio-Token': 'not-the-token-0123456789'}}).then(r => r.status)"
        )
        assert status == 401
        print(f"\nview frame rate while demonstrating: {frame_rate} frames/s; tiny teach: {teach_seconds:.0f} s")
    finally:
        assert studio.stop() == 0

    # A restart loses nothing: the episodes, the dataset and the run are all there (under a new token).
    again = StudioProcess(workspace)
    try:
        assert again.token != studio.token
        page = browser.new_page(viewport={"width": 1300, "height": 1000})
        page.goto(again.url)
        page.wait_for_function("document.querySelectorAll('#episodes tbody tr').length === 3", timeout=STEP_TIMEOUT_MS)
        page.wait_for_function("document.querySelectorAll('#run-select option').length === 2", timeout=STEP_TIMEOUT_MS)
        page.select_option("#run-select", "tiny")
        page.wait_for_function("document.getElementById('run-shown').textContent === 'tiny'", timeout=STEP_TIMEOUT_MS)
        assert page.text_content("#phase") == "done"
        assert page.locator("#comparison tbody tr").count() == 2
        # Teacher x N: two scripted teacher episodes, recorded in another process, join the same list.
        page.fill("#batch-episodes", "2")
        page.click("#batch")
        page.wait_for_function("document.getElementById('batch-status').dataset.state === 'done'", timeout=STEP_TIMEOUT_MS)
        page.wait_for_function("document.querySelectorAll('#episodes tbody tr').length === 5", timeout=STEP_TIMEOUT_MS)
        rows = page.locator("#episodes tbody tr")
        assert rows.locator("td:nth-child(3)").all_text_contents() == ["person", "person", "correction", "teacher", "teacher"]
        assert rows.locator("td:nth-child(4)").all_text_contents()[3:] == ["0", "1"]
        assert (page.text_content("#batch-status") or "").startswith("2 of 2 teacher episodes recorded in ")
        page.wait_for_function("document.getElementById('seed').value === '2'", timeout=STEP_TIMEOUT_MS)
    finally:
        assert again.stop() == 0


def test_without_chromium_the_browser_test_skips_and_fails_under_ci(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(shutil, "which", lambda name: None)
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match=r"^chromium is not installed \(apt-get install chromium\)$"):
        _chromium()
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="the browser test must run under CI: chromium is not installed"):
        _chromium()
