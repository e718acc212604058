"""``python -m dgac.studio.compare``: every model on the same reset seeds, missing models left out."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from dgac.experiments.runs.evaluation import evaluate, make_env
from dgac.experiments.runs.teach import scratch_model
from dgac.experiments.runs.training import EVAL_SEED_OFFSET
from dgac.studio.compare import compare, main


def test_compare_evaluates_each_model_on_the_same_seeds(tmp_path: Path) -> None:
    model = scratch_model("dgac/InMoovReach-v1", algo="ppo", preset=None, seed=0)
    path = tmp_path / "scratch.zip"
    model.save(path)
    result = compare("dgac/InMoovReach-v1", {"scratch": path, "taught": tmp_path / "missing.zip"}, episodes=2)
    assert set(result["models"]) == {"scratch"}
    assert result["seeds"] == [EVAL_SEED_OFFSET, EVAL_SEED_OFFSET + 1]
    env = make_env("dgac/InMoovReach-v1")
    expected = evaluate(model, env, episodes=2, seed=EVAL_SEED_OFFSET)
    env.close()
    scratch = result["models"]["scratch"]
    assert scratch["returns"] == pytest.approx(expected.returns.tolist())
    assert scratch["successes"] == expected.successes.tolist()
    assert scratch["success_rate"] == expected.success_rate


def test_the_command_line_writes_json_and_refuses_bad_models(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "comparison.json"
    assert main(["--env", "dgac/InMoovReach-v1", "--episodes", "1", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["models"] == {}
    assert main(["--env", "dgac/InMoovReach-v1", "--model", "no-equals-sign", "--out", str(out)]) == 2
    assert capsys.readouterr().err.strip() == "dgac: error: --model must be LABEL=MODEL.zip, got 'no-equals-sign'"
