"""The live view's frame rate as a client receives it: ``python -m dgac.studio.measure``.

Starts a studio (in this process, on a free loopback port, in a temporary
workspace), connects a WebSocket client to ``/api/live`` over TCP, starts
``--episodes`` episodes of the scripted teacher one after the other (the live
view renders, JPEG-encodes and sends a frame after each env step) and counts the
binary frames the client receives while each runs. Prints frames per second per
episode, and their median, with the frame size. ``--busy N`` runs N processes of
random-action env steps beside it (one torch thread each, like a teach run) to
measure the view while training shares the machine. ``--batch N`` instead times
a teacher batch of N episodes (:mod:`dgac.studio.batch`, from the start request
to the last episode in the list) beside one Teacher-button episode at the pace.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from collections.abc import Sequence
from typing import Any

_BUSY = """
import gymnasium as gym, dgac.envs
env = gym.make("dgac/InMoovReach-v1")
env.reset(seed=0)
while True:
    _, _, terminated, truncated, _ = env.step(env.action_space.sample())
    if terminated or truncated:
        env.reset()
"""


def measure(*, episodes: int = 3, pace: float = 30.0, busy: int = 0) -> dict[str, Any]:
    """Frames per second received during each of ``episodes`` teacher episodes.

    Args:
        episodes: Teacher episodes to time.
        pace: The live view's env steps per second (the studio's default is 30).
        busy: Processes stepping the env at full speed beside it.

    Returns:
        ``{"rates": [...], "median": ..., "frame_bytes": ..., "pace": ..., "busy": ...}``.
    """
    import uvicorn
    import websockets

    from dgac.studio.server import Studio, bind, create_app

    workspace = tempfile.TemporaryDirectory(prefix="dgac-studio-measure-")
    studio = Studio(workspace.name, pace=pace)
    sock = bind("127.0.0.1", 0)
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(create_app(studio), log_level="warning", ws="auto", lifespan="off"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    workers = [subprocess.Popen([sys.executable, "-c", _BUSY], env={**os.environ, "OMP_NUM_THREADS": "1"}) for _ in range(busy)]
    base = f"http://127.0.0.1:{port}"

    def post(path: str) -> dict[str, Any]:
        request = urllib.request.Request(base + path, method="POST", headers={"X-Studio-Token": studio.token})
        with urllib.request.urlopen(request, timeout=60) as response:
            return json.loads(response.read())

    async def run() -> tuple[list[float], int]:
        rates, size = [], 0
        async with websockets.connect(f"ws://127.0.0.1:{port}/api/live?token={studio.token}", max_size=None) as ws:
            for _ in range(episodes):
                await asyncio.to_thread(post, "/api/teacher")
                frames, start, running = 0, time.perf_counter(), False
                while True:
                    message = await ws.recv()
                    if isinstance(message, bytes):
                        frames += running
                        size = len(message)
                        continue
                    status = json.loads(message)
                    if status.get("mode") == "teacher" and not running:
                        # Count from the episode's first status on (earlier frames are the idle view's).
                        frames, start, running = 0, time.perf_counter(), True
                    elif status.get("mode") == "idle" and running:
                        break
                rates.append(frames / (time.perf_counter() - start))
        return rates, size

    try:
        while not server.started:
            time.sleep(0.05)
        rates, size = asyncio.run(run())
    finally:
        for worker in workers:
            worker.kill()
            worker.wait()
        server.should_exit = True
        thread.join(timeout=10)
        studio.close()
        sock.close()
        workspace.cleanup()
    return {"rates": rates, "median": statistics.median(rates), "frame_bytes": size, "pace": pace, "busy": busy}


def measure_batch(*, episodes: int = 20, pace: float = 30.0) -> dict[str, Any]:
    """Seconds of one Teacher-button episode at ``pace`` and of a teacher batch of ``episodes`` after it.

    Returns:
        ``{"button_s": ..., "batch_s": ..., "episodes": ..., "successes": ..., "pace": ...}``.
    """
    from dgac.studio.server import Studio

    workspace = tempfile.TemporaryDirectory(prefix="dgac-studio-measure-")
    studio = Studio(workspace.name, pace=pace)
    try:
        start = time.perf_counter()
        studio.session.teacher()
        while studio.session.status()["mode"] != "idle":
            time.sleep(0.01)
        button = time.perf_counter() - start
        start = time.perf_counter()
        studio.batch.start(episodes)
        while studio.batch.status()["state"] == "running":
            time.sleep(0.01)
        batch = time.perf_counter() - start
        status = studio.batch.status()
        if status["state"] != "done":
            raise RuntimeError(f"the teacher batch ended {status['state']}: {status['message']}")
        successes = sum(e.success for e in studio.workspace.episodes(studio.session.task)[1:])
    finally:
        studio.close()
        workspace.cleanup()
    return {"button_s": button, "batch_s": batch, "episodes": status["done"], "successes": successes, "pace": pace}


def main(argv: Sequence[str] | None = None) -> int:
    """The command line."""
    parser = argparse.ArgumentParser(prog="python -m dgac.studio.measure", description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3, help="teacher episodes to time (default: %(default)s)")
    parser.add_argument("--busy", type=int, default=0, help="env-stepping processes beside it (default: %(default)s)")
    parser.add_argument("--pace", type=float, default=30.0, help="env steps per second of the view (default: the studio's %(default)s)")
    parser.add_argument("--batch", type=int, default=None, help="time a teacher batch of this many episodes instead")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    if args.batch is not None:
        timed = measure_batch(episodes=args.batch, pace=args.pace)
        print(
            f"one Teacher-button episode at {timed['pace']:.0f} steps/s: {timed['button_s']:.1f} s; teacher batch of "
            f"{timed['episodes']} episodes ({timed['successes']} reached): {timed['batch_s']:.1f} s "
            f"({timed['batch_s'] / timed['episodes']:.2f} s per episode)"
        )
        return 0
    result = measure(episodes=args.episodes, busy=args.busy, pace=args.pace)
    rates = ", ".join(f"{rate:.1f}" for rate in result["rates"])
    print(
        f"live view, 320x240 JPEG frames of about {result['frame_bytes'] / 1000:.1f} kB, pace {result['pace']:.0f} "
        f"steps/s, {result['busy']} busy process(es): {rates} frames/s received (median {result['median']:.1f})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
