"""The HTTP and WebSocket API through Starlette's TestClient: the token guard, names, errors, the live stream."""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterator
from pathlib import Path

import pytest
from starlette.routing import Route
from starlette.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from dgac.errors import DgacError, DgacWarning
from dgac.studio import server
from dgac.studio.jobs import Jobs
from dgac.studio.server import Studio, bind, create_app, is_loopback
from tests.studio.conftest import FAST_PACE, wait_for
from tests.studio.test_jobs import FakeSteps

TOKEN = "test-token-0123456789abcdef"
AUTH = {"X-Studio-Token": TOKEN}


@pytest.fixture
def studio(tmp_path: Path) -> Iterator[Studio]:
    made = Studio(tmp_path / "studio", token=TOKEN, pace=FAST_PACE)
    yield made
    made.close()


@pytest.fixture
def client(studio: Studio) -> Iterator[TestClient]:
    with TestClient(create_app(studio)) as made:
        yield made


def _routes(client: TestClient) -> list[tuple[str, str]]:
    app = client.app.app  # type: ignore[attr-defined]  # inside the token guard
    found = []
    for route in app.routes:
        if isinstance(route, Route):
            path = route.path.replace("{task}", "static").replace("{number}", "1").replace("{name}", "r1")
            found += [(method, path) for method in sorted(route.methods - {"HEAD"})]
    return found


def test_every_route_refuses_a_request_without_the_token(client: TestClient) -> None:
    routes = _routes(client)
    assert ("GET", "/") in routes and ("POST", "/api/runs") in routes and len(routes) >= 18
    for method, path in routes:
        for headers in ({}, {"X-Studio-Token": "wrong-token-0123456789abc"}):
            response = client.request(method, path, headers=headers)
            assert response.status_code == 401, (method, path)
            assert "token" in response.json()["error"]
    assert client.get("/api/state?token=wrong").status_code == 401


def test_the_token_opens_the_page_and_the_api(client: TestClient) -> None:
    page = client.get(f"/?token={TOKEN}")
    assert page.status_code == 200 and "<title>dgac studio</title>" in page.text
    assert client.get("/api/state", headers=AUTH).json()["live"]["mode"] == "idle"
    assert client.get(f"/api/state?token={TOKEN}").status_code == 200


def test_the_live_socket_needs_the_token(client: TestClient) -> None:
    with pytest.raises(WebSocketDisconnect) as refused, client.websocket_connect("/api/live"):
        pass
    assert refused.value.code == 4401


def test_the_live_socket_streams_frames_and_status_and_answers_bad_messages(client: TestClient) -> None:
    with client.websocket_connect(f"/api/live?token={TOKEN}") as socket:
        first = socket.receive()
        assert first["bytes"][:2] == b"\xff\xd8"  # a JPEG
        status = json.loads(socket.receive()["text"])
        assert status["type"] == "status" and (status["width"], status["height"]) == (320, 240)
        for bad, expected in (
            ("not json", "not JSON"),
            ("[1]", "expected a JSON object"),
            (json.dumps({"type": "keys", "held": ["jump"]}), "'held' must be a list"),
            (json.dumps({"type": "pointer", "u": -5, "v": 1}), "pointer u"),
            (json.dumps({"type": "teleport"}), "expected"),
        ):
            socket.send_text(bad)
            while True:
                message = socket.receive()
                if message.get("text") and json.loads(message["text"])["type"] == "error":
                    break
            assert expected in json.loads(message["text"])["message"]
        client.post("/api/teacher", headers=AUTH)
        frames = 0
        while frames < 5:
            if socket.receive().get("bytes"):
                frames += 1
        client.post("/api/discard", headers=AUTH)


def test_recording_saving_and_names_that_escape(client: TestClient, studio: Studio) -> None:
    assert client.post("/api/teacher", headers=AUTH).json()["mode"] == "teacher"
    conflict = client.post("/api/record", headers=AUTH)
    assert conflict.status_code == 409 and "while teacher" in conflict.json()["error"]
    wait_for(lambda: studio.session.status()["mode"] == "idle", "the teacher's episode")
    listed = client.get("/api/episodes/static", headers=AUTH).json()
    (episode,) = listed["episodes"]
    assert (episode["id"], episode["source"], episode["steps"], episode["success"]) == (1, "teacher", 200, True)
    assert listed["env_id"] == episode["env_id"] == "dgac/InMoovReach-v1"
    for name in ("../../outside", "a/b", "..", ""):
        refused = client.post("/api/datasets", headers=AUTH, json={"name": name, "task": "static", "episodes": [1]})
        assert refused.status_code == 400 and "not allowed" in refused.json()["error"]
    saved = client.post("/api/datasets", headers=AUTH, json={"name": "mine", "task": "static", "episodes": [1]})
    assert saved.status_code == 200 and saved.json()["dataset_id"] == "studio/mine-v0"
    assert saved.json()["env_id"] == "dgac/InMoovReach-v1"
    assert [d["name"] for d in client.get("/api/datasets", headers=AUTH).json()["datasets"]] == ["mine-v0"]
    outside = studio.workspace.root.parent
    assert sorted(p.name for p in outside.iterdir()) == ["studio"]
    for path in ("/api/runs/%2e%2e", "/api/runs/..%2F..%2Fetc", "/api/runs/a%5Cb"):
        response = client.get(path, headers=AUTH)
        assert response.status_code in (400, 404) and "error" in response.json()
    assert client.get("/api/runs/%2e%2e", headers=AUTH).json()["error"].startswith("run name '..' is not allowed")
    assert client.get("/api/episodes/%2e%2e", headers=AUTH).json()["error"] == "unknown task '..'; choose one of ['moving', 'static']"
    assert client.delete("/api/episodes/static/1", headers=AUTH).json() == {"task": "static", "deleted": 1}
    assert client.delete("/api/episodes/static/1", headers=AUTH).status_code == 404


def test_bad_requests_get_one_line_errors(client: TestClient) -> None:
    malformed = client.post("/api/reset", headers=AUTH, json={"task": "static"})
    assert malformed.status_code == 422 and malformed.json()["error"] == "malformed request: seed: Field required"
    extra = client.post("/api/reset", headers=AUTH, json={"task": "static", "seed": 1, "path": "/etc"})
    assert extra.status_code == 422 and "path" in extra.json()["error"]
    assert client.post("/api/reset", headers=AUTH, json={"task": "flying", "seed": 1}).status_code == 400
    unknown = client.post("/api/runs", headers=AUTH, json={"run": "r1", "dataset": "nothing-v0"})
    assert unknown.status_code == 404 and unknown.json()["error"] == "there is no dataset 'nothing-v0' in the workspace; save one first"
    not_json = client.post("/api/runs", headers={**AUTH, "Content-Type": "application/json"}, content=b"{")
    assert not_json.status_code == 400 and "JSON object" in not_json.json()["error"]
    assert client.post("/api/stop", headers=AUTH).status_code == 409
    no_run = client.post("/api/play", headers=AUTH, json={"run": "ghost"})
    assert no_run.status_code == 404 and "no run 'ghost'" in no_run.json()["error"]


def test_a_second_teach_while_one_runs_is_refused(client: TestClient, studio: Studio, tmp_path: Path) -> None:
    fake = FakeSteps(tmp_path / "marker.txt")
    fake.how["teach"] = "wait"
    studio.jobs = Jobs(studio.workspace, command_factory=fake)
    for _ in range(2):
        client.post("/api/teacher", headers=AUTH)
        wait_for(lambda: studio.session.status()["mode"] == "idle", "the teacher's episode")
    client.post("/api/datasets", headers=AUTH, json={"name": "one", "task": "static", "episodes": [1]})
    refused = client.post("/api/runs", headers=AUTH, json={"run": "first", "dataset": "one-v0"})
    assert refused.status_code == 400 and refused.json()["error"].startswith("dataset 'one-v0' has 1 episode(s);")
    client.post("/api/datasets", headers=AUTH, json={"name": "d", "task": "static", "episodes": [1, 2]})
    started = client.post("/api/runs", headers=AUTH, json={"run": "first", "dataset": "d-v0", "steps": 400})
    assert started.status_code == 200 and started.json()["active"]
    second = client.post("/api/runs", headers=AUTH, json={"run": "second", "dataset": "d-v0"})
    assert second.status_code == 409
    assert second.json()["error"] == "run 'first' is still going; wait for it or cancel it before starting another"
    cancelled = client.post("/api/runs/first/cancel", headers=AUTH).json()
    assert cancelled["state"] == "cancelled" and not cancelled["active"]
    assert client.get("/api/runs", headers=AUTH).json()["runs"][0]["name"] == "first"


def test_a_teacher_batch_records_into_the_episode_list_and_bad_requests_get_one_line_errors(
    client: TestClient, studio: Studio
) -> None:
    assert client.get("/api/teacher/batch", headers=AUTH).json() == {"state": "none", "message": ""}
    for body, code, error in (
        ({"episodes": 0}, 400, "episodes must be an integer from 1 to 1000, got 0"),
        ({"episodes": 1001}, 400, "episodes must be an integer from 1 to 1000, got 1001"),
        ({"episodes": "2"}, 422, "malformed request: episodes: Input should be a valid integer"),
        ({}, 422, "malformed request: episodes: Field required"),
        ({"episodes": 2, "seed": 5}, 422, "malformed request: seed: Extra inputs are not permitted"),
    ):
        refused = client.post("/api/teacher/batch", headers=AUTH, json=body)
        assert (refused.status_code, refused.json()) == (code, {"error": error})
    nothing = client.post("/api/teacher/batch/cancel", headers=AUTH)
    assert (nothing.status_code, nothing.json()) == (409, {"error": "no teacher batch is recording; nothing to cancel"})
    client.post("/api/reset", headers=AUTH, json={"task": "moving", "seed": 20})
    started = client.post("/api/teacher/batch", headers=AUTH, json={"episodes": 2}).json()
    assert (started["state"], started["task"], started["seed"], started["episodes"]) == ("running", "moving", 20, 2)
    second = client.post("/api/teacher/batch", headers=AUTH, json={"episodes": 2})
    assert second.status_code == 409 and second.json()["error"].startswith("a teacher batch is recording (")
    busy = client.post("/api/record", headers=AUTH)
    assert busy.status_code == 409
    assert busy.json()["error"] == "cannot start recording while a teacher batch records; wait for it or press Cancel batch"
    wait_for(lambda: client.get("/api/teacher/batch", headers=AUTH).json()["state"] != "running", "the teacher batch")
    final = client.get("/api/state", headers=AUTH).json()
    assert (final["batch"]["state"], final["batch"]["done"], final["batch"]["episode_ids"]) == ("done", 2, [1, 2])
    assert (final["live"]["mode"], final["live"]["seed"]) == ("idle", 22)
    listed = client.get("/api/episodes/moving", headers=AUTH).json()["episodes"]
    assert [(e["id"], e["source"], e["seed"], e["steps"]) for e in listed] == [(1, "teacher", 20, 200), (2, "teacher", 21, 200)]
    # With the episodes recorded live (here the Teacher button's), they make one dataset.
    assert client.post("/api/teacher", headers=AUTH).status_code == 200
    wait_for(lambda: studio.session.status()["mode"] == "idle", "the teacher's episode")
    saved = client.post("/api/datasets", headers=AUTH, json={"name": "mix", "task": "moving", "episodes": [1, 2, 3]})
    assert (saved.status_code, saved.json()["recorded_episodes"]) == (200, 3)


def test_loopback_and_binding() -> None:
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.4") and not is_loopback("example.org")
    sock = bind("127.0.0.1", 0)
    try:
        port = sock.getsockname()[1]
        assert port > 0
        with pytest.raises(DgacError, match=f"cannot listen on 127.0.0.1:{port}"):
            bind("127.0.0.1", port)
    finally:
        sock.close()
    with pytest.raises(DgacError, match="port must be"):
        bind("127.0.0.1", 70000)


def test_serve_warns_off_loopback_and_prints_the_url(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import uvicorn

    monkeypatch.setattr(uvicorn.Server, "run", lambda self, sockets=None: None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        server.serve(host="0.0.0.0", port=0, workspace=tmp_path / "w", pace=FAST_PACE)
    assert any(issubclass(w.category, DgacWarning) and "other machines can reach it" in str(w.message) for w in caught)
    printed = capsys.readouterr().out
    assert printed.startswith("dgac studio: http://0.0.0.0:") and "/?token=" in printed
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        server.serve(host="127.0.0.1", port=0, workspace=tmp_path / "w", pace=FAST_PACE)
    assert not [w for w in caught if issubclass(w.category, DgacWarning)]


def test_play_runs_a_saved_policy_in_the_live_view_on_its_own_task(client: TestClient, studio: Studio) -> None:
    from dgac.experiments.runs.teach import scratch_model
    from dgac.studio.jobs import RUN_FILE

    run_dir = studio.workspace.run_dir("r1")
    (run_dir / "dgac").mkdir(parents=True)
    scratch_model("dgac/InMoovReach-v0", algo="ppo", preset=None, seed=0).save(run_dir / "dgac" / "model.zip")
    record = {"request": {"run": "r1", "dataset": "d-v0"}, "env_id": "dgac/InMoovReach-v0", "task": "static",
              "done": ["teach"], "state": "done", "message": "", "created": 0}
    (run_dir / RUN_FILE).write_text(json.dumps(record))
    assert client.get("/api/runs/r1", headers=AUTH).json()["policies"] == ["taught"]
    missing = client.post("/api/play", headers=AUTH, json={"run": "r1", "policy": "scratch"})
    assert missing.status_code == 404 and "no scratch policy yet" in missing.json()["error"]
    unknown = client.post("/api/play", headers=AUTH, json={"run": "r1", "policy": "best"})
    assert unknown.status_code == 400 and "unknown policy 'best'" in unknown.json()["error"]
    client.post("/api/reset", headers=AUTH, json={"task": "moving", "seed": 0})
    wrong_task = client.post("/api/play", headers=AUTH, json={"run": "r1"})
    assert wrong_task.status_code == 409 and "static task" in wrong_task.json()["error"]
    client.post("/api/reset", headers=AUTH, json={"task": "static", "seed": 0})
    playing = client.post("/api/play", headers=AUTH, json={"run": "r1"}).json()
    # The run was taught on v0 (56 values), so it plays there; then the view is back on the task's v1.
    assert (playing["mode"], playing["policy"], playing["env_id"]) == ("playing", "r1: taught", "dgac/InMoovReach-v0")
    wait_for(lambda: studio.session.status()["mode"] == "idle", "the policy's episode")
    result = studio.session.status()["last_result"]
    assert (result["mode"], result["steps"], result["kept"]) == ("playing", 200, False)
    assert studio.session.status()["env_id"] == "dgac/InMoovReach-v1"
    assert studio.workspace.episodes("static") == []


def test_one_studio_per_workspace(studio: Studio) -> None:
    with pytest.raises(DgacError, match="another dgac studio is using the workspace"):
        Studio(studio.workspace.root, pace=FAST_PACE)


def test_the_cli_refuses_a_bad_port_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from dgac.cli.main import main

    assert main(["studio", "--port", "70000", "--workspace", str(tmp_path / "w")]) == 2
    assert capsys.readouterr().err == "dgac: error: port must be from 0 to 65535, got 70000\n"


def test_the_studio_command_refuses_a_bad_action_noise_before_listening(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from dgac.cli.main import main

    assert main(["studio", "--workspace", str(tmp_path / "w"), "--action-noise", "-1"]) == 2
    assert capsys.readouterr().err.strip().endswith("action_noise must be a number of 0 or more, got -1.0")
    assert not (tmp_path / "w").exists()
