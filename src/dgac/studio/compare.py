"""Success rate and return of several models over the same reset seeds: ``python -m dgac.studio.compare``.

The last step of a studio run. Every model plays the same ``--episodes`` episodes
(reset seeds ``EVAL_SEED_OFFSET + i``, the seeds of ``dgac train``'s evaluations,
apart from the seeds the person records at), deterministically, through
:func:`dgac.experiments.runs.evaluation.evaluate`; a model whose file is missing is
left out. The JSON written (atomically) maps each label to its success rate,
returns and final-step successes.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from dgac import _io
from dgac.errors import DgacError


def compare(env_id: str, models: dict[str, Path], *, episodes: int) -> dict[str, Any]:
    """Evaluate each existing model in ``models`` on ``episodes`` reset seeds.

    Args:
        env_id: The environment.
        models: Label -> model zip.
        episodes: Episodes (reset seeds) per model.

    Returns:
        ``{"env_id", "episodes", "seeds": [first, last], "models": {label: {...}}}``.
    """
    from dgac.algorithms.model_files import load_model
    from dgac.experiments.runs.evaluation import evaluate, make_env
    from dgac.experiments.runs.training import EVAL_SEED_OFFSET

    if episodes < 1:
        raise DgacError(f"episodes must be positive, got {episodes}")
    results: dict[str, Any] = {}
    env = make_env(env_id)
    try:
        for label, path in models.items():
            if not path.is_file():
                continue
            result = evaluate(load_model(path), env, episodes=episodes, seed=EVAL_SEED_OFFSET)
            results[label] = {
                "success_rate": result.success_rate,
                "mean_return": result.mean,
                "std_return": result.std,
                "returns": [float(r) for r in result.returns],
                "successes": None if result.successes is None else [bool(s) for s in result.successes],
            }
    finally:
        env.close()
    return {"env_id": env_id, "episodes": episodes, "seeds": [EVAL_SEED_OFFSET, EVAL_SEED_OFFSET + episodes - 1], "models": results}


def main(argv: Sequence[str] | None = None) -> int:
    """The command line; one ``dgac: error:`` line and status 2 for bad input."""
    parser = argparse.ArgumentParser(prog="python -m dgac.studio.compare", description=__doc__.splitlines()[0])
    parser.add_argument("--env", required=True, help="Gymnasium id of the environment")
    parser.add_argument("--episodes", type=int, default=10, help="reset seeds per model (default: %(default)s)")
    parser.add_argument("--model", action="append", default=[], help="LABEL=MODEL.zip (repeatable)")
    parser.add_argument("--out", required=True, help="JSON file to write")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    try:
        models: dict[str, Path] = {}
        for item in args.model:
            label, sep, path = item.partition("=")
            if not sep or not label or not path:
                raise DgacError(f"--model must be LABEL=MODEL.zip, got {item!r}")
            models[label] = Path(path)
        _io.write_json(args.out, compare(args.env, models, episodes=args.episodes))
    except DgacError as exc:
        print(f"dgac: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dgac: interrupted before it finished; run it again to start over", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
