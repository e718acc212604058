"""The notebook API: docs/api.md's walk-through runs as written and prints what it says."""

from __future__ import annotations

import contextlib
import io
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import dgac
from dgac.errors import DgacError

ROOT = Path(__file__).resolve().parents[1]
WALK_THROUGH = ROOT / "docs" / "api.md"


def code_blocks(markdown: str) -> list[tuple[str, list[str]]]:
    """The ``python`` code blocks of a page, each with the output its comments promise.

    A comment line right after a ``print(...)`` line (and those following it) is
    that print's expected output, without the leading ``# ``.
    """
    blocks = []
    for code in re.findall(r"```python\n(.*?)```", markdown, flags=re.S):
        expected: list[str] = []
        after_print = False
        for line in code.splitlines():
            if after_print and line.startswith("# "):
                expected.append(line[2:])
                continue
            after_print = line.startswith("print(")
        blocks.append((code, expected))
    return blocks


def test_code_blocks_pair_each_print_with_its_promised_output() -> None:
    page = "```python\nx = 1\n# not output\nprint(x)\n# 1\n```\n\n```python\nprint(2)\nprint(3)\n# 3\n```\n"
    assert code_blocks(page) == [("x = 1\n# not output\nprint(x)\n# 1\n", ["1"]), ("print(2)\nprint(3)\n# 3\n", ["3"])]


def test_the_walk_through_runs_and_prints_what_it_says(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # It runs from the repository root; here, from a scratch copy of that root's data.
    (tmp_path / "data").symlink_to(ROOT / "data")
    monkeypatch.chdir(tmp_path)
    blocks = code_blocks(WALK_THROUGH.read_text())
    assert len(blocks) >= 5 and sum(len(expected) for _, expected in blocks) >= 8
    namespace: dict[str, object] = {}
    for i, (code, expected) in enumerate(blocks):
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(compile(code, f"{WALK_THROUGH.name}, code block {i + 1}", "exec"), namespace)
        assert out.getvalue().splitlines() == expected, f"code block {i + 1} of {WALK_THROUGH}"
    # What the page says it leaves behind.
    assert (tmp_path / "runs/api-walkthrough/pretrained.zip").is_file()
    assert (tmp_path / "runs/api-walkthrough/teach/teach_summary.json").is_file()


def test_import_dgac_stays_light() -> None:
    code = "import sys, dgac; print(sorted(m for m in ('torch', 'stable_baselines3', 'minari') if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


def test_top_level_names_are_the_library_s() -> None:
    from dgac.envs import DemoActorEnv
    from dgac.pretraining import PretrainSettings

    assert dgac.DemoActorEnv is DemoActorEnv and dgac.PretrainSettings is PretrainSettings
    assert {"load_demonstrations", "pretrain", "teach", "DemoActorEnv", "DemoCriticEnv", "TeachSettings"} <= set(dir(dgac))
    with pytest.raises(AttributeError, match="no attribute 'pretrian'"):
        dgac.pretrian  # noqa: B018


def test_teach_refuses_a_train_setting_for_another_env(tmp_path: Path) -> None:
    with pytest.raises(DgacError, match="train.env_id is 'Pendulum-v1' but env_id is 'Hopper-v5'"):
        dgac.teach("unused", "Hopper-v5", tmp_path, train=dgac.TrainSettings(env_id="Pendulum-v1"))


def test_loaded_demonstrations_are_copied_once_and_a_rerun_with_others_is_refused(
    tmp_path: Path, tiny_demos: dgac.Demonstrations, pendulum_demos: dgac.Demonstrations
) -> None:
    from dgac.api import _on_disk

    copy = _on_disk(tiny_demos, tmp_path)
    assert copy == os.fspath(tmp_path / "demonstrations")
    assert _on_disk(dgac.load_demonstrations(copy), tmp_path) == copy
    with pytest.raises(DgacError, match="was taught from other demonstrations"):
        _on_disk(pendulum_demos, tmp_path)


def test_every_lazy_name_is_exported_and_resolves() -> None:
    lazy = set(dgac._LAZY)
    assert lazy <= set(dgac.__all__)
    assert all(getattr(dgac, name) is not None for name in sorted(lazy))
