"""A scripted person teaches the robot through the studio's own page, in headless Chromium, with the mouse only.

``benchmarks/person_proxy.py`` plays a person inside the teleoperation core; this
script plays one on the page itself, as a person with a browser would: it starts
``dgac studio``, opens the printed URL in Chromium (Debian's ``chromium`` driven
by Playwright, as ``tests/studio/test_browser.py`` does), and for each task:

1. picks the task in the header and presses **Record** ``--episodes`` times. While
   each episode records, it *looks at the page's pixels* (never at the env): it
   finds the red fruit in the live view and drags the mouse onto it (button held
   down, as the Demonstrate panel advises), and it compares the fruit's red dot
   with the blue cross on the map from above and, while they are more than
   ``--depth-deadband`` map pixels apart, taps ``Q`` (farther) or ``E`` (nearer)
   for ``--tap-ms-per-pixel`` ms per pixel of the gap (at most 200 ms). Its
   reaction time is whatever the loop takes: the frame's trip to the page, the
   pixel search and the mouse event (the script reports the median per look). When
   the hand hides the fruit it keeps the mouse where it saw the fruit last;
2. ticks every episode, names the dataset and presses **Save**;
3. presses **Teach** with the page's defaults (20,000 steps, PPO from scratch too),
   except the comparison's reset seeds, set to ``--eval-seeds`` in the settings
   panel, and waits for the run to finish;
4. reads the comparison the Watch panel shows (pre-trained, taught and PPO from
   scratch, success over the same unseen reset seeds) through the page's API.

It writes ``OUT/<task>.json``: the episodes' returns and reached flags, the
times of recording and teaching, the comparison, and the commit. Usage (the
results under benchmarks/results/studio-person):

    nice -n 10 .venv/bin/python benchmarks/studio_person.py --out benchmarks/results/studio-person

Each task takes about 3 minutes of recording (20 episodes of 200 steps at the
page's 30 steps per second) plus the teach.
"""

from __future__ import annotations

import argparse
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from dgac.experiments.bench.results import git_state
from dgac.io import write_json

TASKS = ("static", "moving")

LOOK = """() => {
  // What a person sees: the red fruit in the live view, and on the map the red fruit and the blue cross.
  const view = document.getElementById("view"), map = document.getElementById("map");
  const seen = (canvas, keep, skip) => {
    const d = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
    let sx = 0, sy = 0, n = 0;
    for (let y = 0; y < canvas.height; y += 2) for (let x = 0; x < canvas.width; x += 2) {
      if (skip(x, y)) continue;
      const i = 4 * (y * canvas.width + x);
      if (keep(d[i], d[i + 1], d[i + 2])) { sx += x; sy += y; n += 1; }
    }
    return n ? [sx / n, sy / n, n] : null;
  };
  const red = (r, g, b) => r > 120 && r > 2 * g && r > 2 * b;
  const blue = (r, g, b) => b > 180 && r < 100 && g < 150;
  // The mode banner in the view's top-left corner is red too; the map's height bar is right of x = 190.
  const fruit = seen(view, red, (x, y) => x < 170 && y < 40);
  const mapFruit = seen(map, red, (x) => x >= 190), mapCross = seen(map, blue, (x) => x >= 190);
  const box = view.getBoundingClientRect();
  return { fruit, mapFruit, mapCross, box: [box.left, box.top, box.width / view.width, box.height / view.height],
           mode: document.getElementById("mode").textContent };
}"""
"""The page's pixels a person looks at, as one JavaScript function evaluated in the page."""

MAX_TAP_MS = 200.0
"""The longest a depth key is held per look (a person looks again before going on)."""
TIMEOUT_MS = 3_600_000
"""A guard against a hung page or run, not a timing assertion."""


class Studio:
    """``dgac studio`` in a child process; :attr:`url` is the URL it printed."""

    def __init__(self, workspace: Path) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-m", "dgac.cli.main", "studio", "--workspace", str(workspace)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )
        assert self.process.stdout is not None
        first = self.process.stdout.readline().strip()
        match = re.match(r"dgac studio: (http://127\.0\.0\.1:\d+/\?token=(\S+))$", first)
        if match is None:
            self.process.kill()
            raise SystemExit(f"studio_person: dgac studio printed {first!r} instead of its URL")
        self.url, self.token = match[1], match[2]

    def stop(self) -> None:
        """Ctrl-C, as a person would."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.process.kill()


def api(page: Any, path: str, token: str) -> Any:
    """GET ``path`` with the studio's token from inside the page; the JSON."""
    return page.evaluate(
        "([path, token]) => fetch(path, {headers: {'X-Studio-Token': token}}).then(r => r.json())", [path, token]
    )


def demonstrate(page: Any, deadband: float, tap_ms_per_pixel: float) -> list[float]:
    """Record one episode by dragging onto the fruit (Q/E taps for depth on the map); the seconds of each look."""
    page.click("#record")
    page.wait_for_function("document.getElementById('mode').textContent === 'recording'", timeout=TIMEOUT_MS)
    pressed = False
    looks: list[float] = []
    while True:
        started = time.monotonic()
        sight = page.evaluate(LOOK)
        if sight["mode"] != "recording":
            break
        left, top, sx, sy = sight["box"]
        if sight["fruit"] is not None:
            page.mouse.move(left + sight["fruit"][0] * sx, top + sight["fruit"][1] * sy)
            if not pressed:
                page.mouse.down()
                pressed = True
        if sight["mapFruit"] is not None and sight["mapCross"] is not None:
            gap = sight["mapCross"][1] - sight["mapFruit"][1]  # > 0: the fruit is farther (up on the map)
            if abs(gap) > deadband:
                # A person taps the key for a short gap and holds it for a long one: a held key moves the
                # cross 1 cm per step, so holding it for the whole gap at once would overshoot by the lag.
                key = "q" if gap > 0 else "e"
                page.keyboard.down(key)
                page.wait_for_timeout(min(abs(gap) * tap_ms_per_pixel, MAX_TAP_MS))
                page.keyboard.up(key)
        looks.append(time.monotonic() - started)
    if pressed:
        page.mouse.up()
    return looks


def teach_task(page: Any, studio: Studio, task: str, args: argparse.Namespace) -> dict[str, Any]:
    """Demonstrate, save, teach and compare one task through the page; the result record."""
    page.select_option("#task", task)
    page.wait_for_function(f"document.getElementById('task').value === '{task}'", timeout=TIMEOUT_MS)
    page.wait_for_function("document.getElementById('mode').textContent === 'idle'", timeout=TIMEOUT_MS)
    before = len(api(page, f"/api/episodes/{task}", studio.token)["episodes"])
    started = time.monotonic()
    looks: list[float] = []
    for number in range(args.episodes):
        looks += demonstrate(page, args.depth_deadband, args.tap_ms_per_pixel)
        page.wait_for_function(
            f"document.querySelectorAll('#episodes tbody tr').length === {before + number + 1}", timeout=TIMEOUT_MS
        )
    recorded = time.monotonic() - started
    episodes = api(page, f"/api/episodes/{task}", studio.token)["episodes"][before:]
    name = f"{task}-person"
    page.fill("#dataset-name", name)
    page.click("#save")
    dataset = f"{name}-v0"
    page.wait_for_function(
        f"[...document.querySelectorAll('#teach-dataset option')].some(o => o.value === '{dataset}')", timeout=TIMEOUT_MS
    )
    page.select_option("#teach-dataset", dataset)
    run = f"{task}-run"
    page.fill("#run-name", run)
    if not page.is_visible("#teach-seeds"):
        page.click("details summary")
    page.fill("#teach-seeds", str(args.eval_seeds))
    taught = time.monotonic()
    page.click("#teach")
    page.wait_for_function(f"document.getElementById('run-shown').textContent === '{run}'", timeout=TIMEOUT_MS)
    page.wait_for_function(
        "['done', 'failed', 'cancelled', 'interrupted'].includes(document.getElementById('phase').textContent)",
        timeout=TIMEOUT_MS,
    )
    teach_seconds = time.monotonic() - taught
    status = api(page, f"/api/runs/{run}", studio.token)
    page.screenshot(path=str(Path(args.out) / f"{task}.png"), full_page=True)
    return {
        "task": task,
        "person": "benchmarks/studio_person.py: drags the mouse onto the fruit it finds in the view's pixels, Q/E from the map",
        "episodes": len(episodes),
        "episode_returns": [e["return"] for e in episodes],
        "episodes_reached": int(sum(bool(e["success"]) for e in episodes)),
        "record_seconds": round(recorded, 1),
        "look_seconds_median": round(float(np.median(looks)), 4) if looks else None,
        "teach_seconds": round(teach_seconds, 1),
        "run": status,
    }


def _commit() -> str:
    """The commit of the dgac code the studio runs, ``-dirty`` if ``src/`` has changes ('unknown' outside git)."""
    state = git_state()
    if state is None:
        return "unknown"
    return state["commit"] + ("-dirty" if state["modified"] else "")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, help="folder for <task>.json and <task>.png")
    parser.add_argument("--tasks", nargs="+", choices=TASKS, default=list(TASKS), help="(default: %(default)s)")
    parser.add_argument("--episodes", type=int, default=20, help="demonstrations per task (default: %(default)s)")
    parser.add_argument("--eval-seeds", type=int, default=20, help="the comparison's reset seeds (default: %(default)s)")
    parser.add_argument("--depth-deadband", type=float, default=2.0,
                        help="map pixels between the fruit and the cross within which no depth key is held (default: %(default)s)")
    parser.add_argument("--tap-ms-per-pixel", type=float, default=15.0,
                        help="ms a depth key is held per map pixel of the gap, at most 200 (default: %(default)s)")
    parser.add_argument("--workspace", help="the studio's workspace (default: a fresh temporary folder)")
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.eval_seeds < 1:
        parser.error(f"--episodes and --eval-seeds must be 1 or more, got {args.episodes} and {args.eval_seeds}")
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        parser.error("chromium is not installed (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    commit = _commit()
    with tempfile.TemporaryDirectory() as scratch:
        studio = Studio(Path(args.workspace or Path(scratch) / "studio"))
        try:
            with sync_playwright() as playwright:
                browser = playwright.chromium.launch(executable_path=chromium, headless=True)
                page = browser.new_page(viewport={"width": 1300, "height": 1000})
                page.goto(studio.url)
                page.wait_for_function("document.getElementById('conn').textContent === 'connected'", timeout=TIMEOUT_MS)
                for task in args.tasks:
                    record = {"commit": commit, **teach_task(page, studio, task, args)}
                    write_json(out / f"{task}.json", record)
                    models = record["run"].get("comparison", {}).get("models", {})
                    shown = ", ".join(f"{k} {v.get('success_rate')}" for k, v in models.items())
                    print(f"{task}: {record['episodes_reached']}/{record['episodes']} demonstrations reached; "
                          f"recorded in {record['record_seconds']} s, taught in {record['teach_seconds']} s; "
                          f"success {shown}", flush=True)
                browser.close()
        finally:
            studio.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
