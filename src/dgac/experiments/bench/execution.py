"""One run of the benchmark grid: pre-train its start (``init.zip``), train, write its result file.

A killed run goes on from its last checkpoint (``train``'s resume, which continues
exactly as the uninterrupted run and cuts its monitor file back to the
checkpoint), so a result does not depend on how often its run was interrupted.
"""

from __future__ import annotations

import os
import time
import traceback
from pathlib import Path
from typing import Any

from dgac import _io
from dgac.experiments.bench.grid import PIPELINE_METHODS, RunSpec
from dgac.experiments.bench.results import collect, is_finished, read_result, record_code_state, write_result
from dgac.experiments.runs.training import train
from dgac.finetuning import needs_demos


def run_one(spec: RunSpec, *, threads: int = 1) -> dict[str, Any]:
    """Run (or resume, or just collect) one run and write its result file; return the result.

    This is what each Ray task executes; it is also callable directly. It holds the
    run directory's lock throughout, so two grids sharing a runs root never write
    one run at once (the second gets a one-line error naming the first).
    """
    import torch

    torch.set_num_threads(max(1, threads))
    if is_finished(spec):
        return read_result(spec.result_path)  # type: ignore[return-value]
    run_dir = Path(spec.run_dir)
    # Outside the try: a run another process holds is not this one's to log errors in.
    with _io.run_lock(run_dir):
        if is_finished(spec):  # by another process, between the first check and the lock
            return read_result(spec.result_path)  # type: ignore[return-value]
        try:
            record_code_state(run_dir)
            init = _initial_model(spec, run_dir)
            train(spec.train, run_dir, init=init, demos=spec.demos if needs_demos(spec.train.anchors or ()) else None)
            result = {**collect(spec, run_dir), "threads": max(1, threads)}
        except BaseException:
            _io.write_text(run_dir / "error.log", traceback.format_exc())
            raise
        write_result(spec.result_path, result)
    return result



def _initial_model(spec: RunSpec, run_dir: Path) -> str | None:
    """The model a pre-trained run starts from (``init.zip``), made once and timed."""
    if spec.method == "scratch":
        return None
    init = run_dir / "init.zip"
    if init.exists():
        return os.fspath(init)
    from dgac.experiments.runs.teach import clone_summary, load_for_env, pretrain_cost, pretrain_model, scratch_model

    assert spec.demos is not None
    ts = spec.train
    started = time.perf_counter()
    demos = load_for_env(spec.demos, ts.env_id, allow_env_mismatch=spec.allow_env_mismatch)
    info: dict[str, Any] = {}
    if spec.method in PIPELINE_METHODS:
        assert spec.pretrain is not None
        model, nets = pretrain_model(
            demos, ts.env_id, spec.pretrain, ts.hyperparams, seed=ts.seed, tensorboard_log=str(run_dir / "tb")
        )
        info["critic_losses"] = [list(pair) for pair in nets.critic_losses]
        # Each phase's wall and CPU seconds, E_pi steps and E_v frames (the pre-training cost, per run).
        info["cost"] = pretrain_cost(nets)
        if nets.actor_losses:
            info["bc_losses"] = nets.actor_losses
        clone = clone_summary(nets)
        if clone is not None:
            # The epochs the run chose and the exploration std it started with.
            info["clone"] = clone
    else:
        from dgac.pretraining.bc import clone_actor

        assert spec.bc is not None
        if spec.bc.normalize_observations:
            from dgac.algorithms import get_adapter
            from dgac.experiments.runs.evaluation import make_env
            from dgac.pretraining import policy_kwargs_for

            # The scratch model's network (same seed) behind the demonstrations' fixed
            # observation normaliser, which has no weights of its own.
            hp = ts.hyperparams.without_fine_tuning()
            kwargs = policy_kwargs_for(demos, hp, normalize_observations=True)
            model = get_adapter(ts.algo).build(make_env(ts.env_id), hp, kwargs, seed=ts.seed)
        else:
            # The very model the algorithm from scratch starts with (same seed), so bc
            # differs from scratch in the actor's weights only.
            model = scratch_model(ts.env_id, algo=ts.algo, preset=ts.preset, seed=ts.seed)
        info["bc_losses"] = clone_actor(model.policy, demos, spec.bc, seed=ts.seed)
    info["pretrain_time_s"] = time.perf_counter() - started
    _io.write_json(run_dir / "pretrain.json", info)
    _io.save_zip(init, model.save)
    return os.fspath(init)
