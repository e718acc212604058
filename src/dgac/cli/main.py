"""``dgac``: record, pretrain, train, teach, evaluate, expert, package, robot.

User errors (:class:`~dgac.errors.DgacError`) print one line and exit with status
2; an interrupted command exits 130 and says whether rerunning it resumes
(``train``, ``teach``, ``expert``, ``bench``) or starts over (the others, which
write their output only once complete).
"""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from dgac.cli.settings_args import DataclassArguments
from dgac.errors import DgacError, DgacWarning

Command = Callable[[argparse.Namespace], int]


def _console() -> Any:
    from rich.console import Console

    return Console(highlight=False)


def _fmt(mean: float, std: float) -> str:
    return f"{mean:.1f} ± {std:.1f}"


def _add_episode_options(p: argparse.ArgumentParser, *, episodes: int, verb: str) -> None:
    """``--env``, ``--episodes`` and ``--seed``, shared by the commands that run episodes."""
    p.add_argument("--env", required=True, help="Gymnasium id of the environment")
    p.add_argument("--episodes", type=int, default=episodes, help=f"episodes to {verb} (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="episode i resets with seed SEED + i (default: %(default)s)")


def _add_trust_option(p: argparse.ArgumentParser, what: str) -> None:
    """``--trust-model-file``: the opt-in to SB3's own loader for the model zips a command loads."""
    p.add_argument(
        "--trust-model-file",
        action="store_true",
        help=f"load {what} with SB3's own loader, which runs any code the zip holds: only for files you trust "
        "(default: dgac's loader, which refuses such code; docs/security.md)",
    )


# --------------------------------------------------------------------- record
def _teleop_arguments() -> DataclassArguments:
    from dgac.robot.teleop import TeleopSettings

    return DataclassArguments(TeleopSettings, renames={"step": "teleop_step", "view_path": "view"})


def _add_record(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record demonstrations (an SB3 expert or a teacher) into a Minari dataset")
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--expert", default=None, help="SB3 / sb3-contrib model zip to replay (deterministic actions)")
    who.add_argument(
        "--teacher",
        default=None,
        help="a registered teacher of the robot envs: 'ik' (scripted inverse kinematics) or 'keyboard' (teleoperation)",
    )
    _add_episode_options(p, episodes=20, verb="record")
    p.add_argument(
        "--out", default=None, help="dataset directory to write (default: Minari's datasets root, at DATASET_ID)"
    )
    p.add_argument(
        "--dataset-id",
        default=None,
        help="Minari id, [namespace/]name-vN; alone, it writes to MINARI_DATASETS_PATH/ID, where minari.load_dataset "
        "finds it (default: from --out's name; docs/datasets.md)",
    )
    _add_trust_option(p, "the --expert zip")
    p.add_argument(
        "--action-noise",
        type=float,
        default=None,
        help="std of the action noise the recording executes (the dataset keeps the clean actions), share of half "
        "the action range; 0: none (default: 0.3 for --teacher ik or keyboard, 0 for an --expert; docs/datasets.md)",
    )
    teleop = p.add_argument_group("keyboard teacher")
    spec = _teleop_arguments()
    spec.add_to(teleop)  # type: ignore[arg-type]
    p.set_defaults(run=_record, teleop_spec=spec)


def _record(args: argparse.Namespace) -> int:
    from rich.progress import Progress

    from dgac.data.minari_io import dataset_location
    from dgac.experiments.demos.teachers import record_demonstrations

    teleop = args.teleop_spec.build(args)
    out, dataset_id = dataset_location(args.out, args.dataset_id)
    noise = args.action_noise
    common: dict[str, Any] = {
        "expert": args.expert,
        "teacher": args.teacher,
        "episodes": args.episodes,
        "seed": args.seed,
        "dataset_id": dataset_id,
        "teleop": teleop,
        "trust_model_file": args.trust_model_file,
        # A teacher's noise is one of its options (None: its own default); an expert's defaults to none.
        "teacher_options": {"action_noise": noise} if noise is not None and args.teacher else None,
        "expert_action_noise": noise if noise is not None and args.expert else 0.0,
    }
    if args.teacher == "keyboard":
        # The person watches the teleoperation status line; a progress bar would overwrite it.
        demos = record_demonstrations(args.env, out, **common)
    else:
        with Progress(console=_console(), transient=True) as progress:
            task = progress.add_task("recording", total=args.episodes)
            demos = record_demonstrations(
                args.env, out, progress=lambda done: progress.update(task, completed=done), **common
            )
    m = demos.metadata
    _console().print(
        f"recorded {demos.num_episodes} episodes ({demos.num_transitions} steps) of {args.env} by "
        f"{args.teacher or 'the expert'} to {out} ({dataset_id}); "
        f"return {_fmt(m['expert_mean_return'], m['expert_std_return'])}"
    )
    return 0


# ------------------------------------------------------------------- pretrain
def _algo_choices() -> dict[str, list[str]]:
    from dgac.algorithms import ADAPTERS

    return {"algo": sorted(ADAPTERS)}


def _pretrain_arguments() -> DataclassArguments:
    from dgac.pretraining import PretrainSettings

    return DataclassArguments(PretrainSettings)


def _add_env_mismatch_option(p: argparse.ArgumentParser, what: str = "--demos") -> None:
    p.add_argument(
        "--allow-env-mismatch",
        action="store_true",
        help=f"use {what} recorded in another environment whose spaces match (default: refuse)",
    )


def _add_pretrain(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("pretrain", help="pre-train actor and critic from demonstrations (Algorithm 1)")
    p.add_argument("--demos", required=True, help="Minari dataset directory or local Minari id")
    # The target (--env, --algo, --preset, --seed) is named as training names it.
    target_spec = _train_arguments(only=_PRETRAIN_TARGET)
    target_spec.add_to(p)
    p.add_argument(
        "--out", required=True, help="model zip to write (loads with the algorithm's plain .load); logs go to OUT_tb/"
    )
    p.add_argument("--overwrite", action="store_true", help="replace --out if it exists (default: refuse)")
    _add_env_mismatch_option(p)
    spec = _pretrain_arguments()
    spec.add_to(p)
    p.set_defaults(run=_pretrain, pretrain_spec=spec, target_spec=target_spec)


def _pretrain(args: argparse.Namespace) -> int:
    from dgac import _io
    from dgac.experiments.runs.evaluation import evaluate, make_env
    from dgac.experiments.runs.teach import load_for_env, pretrain_model
    from dgac.experiments.runs.training import EVAL_SEED_OFFSET
    from dgac.pretraining import action_mse

    settings = args.pretrain_spec.build(args)
    target = args.target_spec.build(args)
    out = Path(args.out)
    tb = Path(str(out.with_suffix("")) + "_tb")
    # Before any work: a bad --out found after pre-training would lose all of it.
    _io.check_out_file(out, overwrite=args.overwrite)
    _io.check_out_dir(tb, what="the TensorBoard directory of --out")
    demos = load_for_env(args.demos, target.env_id, allow_env_mismatch=args.allow_env_mismatch)
    # One pre-training per --out at a time: the lock is in its TensorBoard directory,
    # and the check is repeated under it, for a run that finished meanwhile.
    with _io.run_lock(tb):
        _io.check_out_file(out, overwrite=args.overwrite)
        model, nets = pretrain_model(
            demos, target.env_id, settings, target.hyperparams, seed=target.seed, progress_bar=True,
            tensorboard_log=str(tb),
        )
        _io.save_zip(out, model.save)
    result = evaluate(model, make_env(target.env_id), episodes=5, seed=target.seed + EVAL_SEED_OFFSET)
    actor, critic = nets.actor_cost, nets.critic_cost
    _console().print(
        f"pre-trained {target.algo} on {demos.num_episodes} demonstrations ({demos.num_transitions} steps); saved {out}; "
        f"return before any {target.env_id} step: {_fmt(result.mean, result.std)} (5 episodes); "
        f"actor phase {actor.wall_s:.0f} s" + (f" ({actor.steps:,} E_pi steps)" if actor.steps else "")
        + f", action MSE on the demonstrations {action_mse(nets.actor, demos):.4g}; "
        + (
            f"actor behaviour-cloned, loss {nets.actor_losses[0]:.4g} -> {nets.actor_losses[-1]:.4g}; "
            if nets.actor_losses
            else ""
        )
        + (
            (
                f"{len(nets.clone_report.member_epochs)} clones joined, {nets.clone_report.epochs} epochs each "
                f"({nets.clone_report.steps} Adam steps), "
                if nets.clone_report.member_epochs
                else f"{nets.clone_report.epochs} epochs ({nets.clone_report.steps} Adam steps), "
            )
            + (
                f"chosen on {len(nets.clone_report.holdout_episodes)} held-out episodes; "
                if nets.clone_report.chosen
                else "as given; "
            )
            + (
                f"exploration std {min(nets.clone_report.exploration_std):.3g}-"
                f"{max(nets.clone_report.exploration_std):.3g} from the held-out error; "
                if nets.clone_report.exploration_std
                else ""
            )
            if nets.clone_report is not None
            else ""
        )
        + (
            f"critic phase {critic.wall_s:.0f} s ({critic.steps:,} E_v frames), "
            f"critic MSE {nets.critic_losses[0][0]:.4g} -> {nets.critic_losses[-1][1]:.4g}"
            if nets.critic_losses
            else "critic not pre-trained (--critic-epochs 0)"
        )
    )
    return 0


# ---------------------------------------------------------------------- train
_PRETRAIN_TARGET = ("env_id", "algo", "preset", "seed")
"""The fields of ``TrainSettings`` that ``dgac pretrain`` takes: what it pre-trains for."""


def _train_arguments(only: Sequence[str] | None = None) -> DataclassArguments:
    from dgac.experiments.runs.training import TrainSettings

    exclude = () if only is None else [f.name for f in dataclasses.fields(TrainSettings) if f.name not in only]
    return DataclassArguments(TrainSettings, renames={"env_id": "env"}, exclude=exclude, choices=_algo_choices())


def _add_train(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train in the target environment, from scratch or from --init")
    p.add_argument("--init", default=None, help="pre-trained model zip from 'dgac pretrain' (default: from scratch)")
    p.add_argument("--out", required=True, help="run directory (rerun the same command to resume)")
    p.add_argument(
        "--replay-demos",
        default=None,
        help="Minari dataset directory or id whose transitions seed the replay buffer (sac, td3; default: none)",
    )
    p.add_argument(
        "--demos",
        default=None,
        help="Minari dataset directory or id the --init policy was taught from, for anchors that use it (demo-bc)",
    )
    _add_env_mismatch_option(p, "--replay-demos and --demos")
    _add_trust_option(p, "the --init zip and the run's checkpoint")
    spec = _train_arguments()
    spec.add_to(p)
    p.set_defaults(run=_train, train_spec=spec, resumable=True)


def _print_progress(rows: list[dict[str, float]], title: str) -> None:
    from rich.table import Table

    table = Table(title=title)
    for name in ("env steps", "eval return", "wall time (s)"):
        table.add_column(name, justify="right")
    for row in rows:
        table.add_row(
            f"{int(row['timesteps'])}",
            _fmt(row["eval_mean_return"], row["eval_std_return"]),
            f"{row['wall_time_s']:.0f}",
        )
    _console().print(table)


def _train(args: argparse.Namespace) -> int:
    from dgac.experiments.runs.training import train

    settings = args.train_spec.build(args)
    result = train(
        settings,
        args.out,
        init=args.init,
        progress_bar=True,
        replay_demos=args.replay_demos,
        demos=args.demos,
        trust_model_file=args.trust_model_file,
        allow_env_mismatch=args.allow_env_mismatch,
    )
    _print_progress(result.progress, f"{settings.algo} on {settings.env_id} (seed {settings.seed})")
    _console().print(f"model: {result.model_path}; evaluations: {Path(args.out) / 'progress.csv'}")
    return 0


# ---------------------------------------------------------------------- teach
def _add_teach(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("teach", help="pretrain from demonstrations, then train in the target environment")
    p.add_argument("--demos", required=True, help="Minari dataset directory or local Minari id")
    p.add_argument("--out", required=True, help="run directory (rerun the same command to resume)")
    train_spec = _train_arguments()
    train_spec.add_to(p)
    pretrain_spec = _pretrain_arguments()
    pretrain_spec.add_to(p)
    p.add_argument(
        "--replay-demos",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="add the demonstrations' transitions to the replay buffer before training (sac, td3; default: %(default)s)",
    )
    _add_env_mismatch_option(p)
    _add_trust_option(p, "the run's pretrained.zip and checkpoint")
    p.set_defaults(run=_teach, train_spec=train_spec, pretrain_spec=pretrain_spec, resumable=True)


def _teach(args: argparse.Namespace) -> int:
    from rich.table import Table

    from dgac.experiments.runs.teach import TeachSettings, teach

    settings = TeachSettings(
        train=args.train_spec.build(args),
        pretrain=args.pretrain_spec.build(args),
        replay_demos=args.replay_demos,
    )
    result = teach(
        args.demos,
        settings,
        args.out,
        progress_bar=True,
        allow_env_mismatch=args.allow_env_mismatch,
        trust_model_file=args.trust_model_file,
    )
    ts = settings.train
    _print_progress(result.train.progress, f"dgac ({ts.algo}) on {ts.env_id} (seed {ts.seed})")
    table = Table(title=f"return before any {ts.env_id} step ({ts.eval_episodes} evaluation episodes)")
    table.add_column("policy")
    table.add_column("return", justify="right")
    table.add_row("dgac pre-trained", _fmt(result.pretrained_initial.mean, result.pretrained_initial.std))
    table.add_row(f"{ts.algo} from scratch", _fmt(result.scratch_initial.mean, result.scratch_initial.std))
    _console().print(table)
    final = result.train.progress[-1]
    _console().print(
        f"after {int(final['timesteps'])} steps: {_fmt(final['eval_mean_return'], final['eval_std_return'])}; "
        f"model: {result.train.model_path}"
    )
    return 0


# ------------------------------------------------------------------- evaluate
def _add_evaluate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="mean and std of a model's return (deterministic actions)")
    p.add_argument("model", help="SB3 / sb3-contrib model zip")
    _add_episode_options(p, episodes=10, verb="evaluate")
    _add_trust_option(p, "the model zip")
    p.set_defaults(run=_evaluate)


def _evaluate(args: argparse.Namespace) -> int:
    from dgac.algorithms.model_files import load_model
    from dgac.experiments.runs.evaluation import evaluate, make_env

    env = make_env(args.env)
    model = load_model(args.model, env=env, trust=args.trust_model_file)
    if model.observation_space.shape != env.observation_space.shape:
        raise DgacError(
            f"{args.model} takes observations of shape {model.observation_space.shape}, {args.env} gives "
            f"{env.observation_space.shape}; evaluate it on the environment it was trained for"
        )
    result = evaluate(model, env, episodes=args.episodes, seed=args.seed)
    _console().print(f"{args.env}: return {_fmt(result.mean, result.std)} over {args.episodes} episodes")
    return 0


# ----------------------------------------------------------------------- play
def _add_play(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("play", help="watch a model act, in a window or as a video (.gif, .mp4), on any rendering env")
    p.add_argument("model", help="SB3 / sb3-contrib model zip")
    _add_episode_options(p, episodes=1, verb="play")
    p.add_argument("--out", default=None, help="video to write, .gif or .mp4 (default: show a window)")
    p.add_argument("--max-steps", type=int, default=None, help="steps at most per episode (default: until it ends)")
    _add_trust_option(p, "the model zip")
    p.set_defaults(run=_play)


def _play(args: argparse.Namespace) -> int:
    from dgac.experiments.runs.play import play

    result = play(
        args.model,
        args.env,
        episodes=args.episodes,
        seed=args.seed,
        out=args.out,
        max_steps=args.max_steps,
        trust_model_file=args.trust_model_file,
    )
    returns = ", ".join(f"{r:.1f}" for r in result.returns)
    where = f"; wrote {result.out} ({result.frames} frames at {result.fps:g} fps)" if result.out else ""
    _console().print(f"{args.env}: return {returns} over {len(result.returns)} episode(s){where}")
    return 0


# --------------------------------------------------------------------- expert
def _expert_arguments() -> DataclassArguments:
    from dgac.experiments.runs.experts import ExpertSettings

    return DataclassArguments(ExpertSettings, renames={"env_id": "env"})


def _add_expert(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("expert", help="train an expert with SB3 (resumes from its last checkpoint)")
    p.add_argument("--out", required=True, help="expert directory (checkpoints, logs, expert.zip)")
    spec = _expert_arguments()
    spec.add_to(p)
    p.set_defaults(run=_expert, expert_spec=spec, resumable=True)


def _expert(args: argparse.Namespace) -> int:
    from dgac.experiments.runs.experts import train_expert

    path = train_expert(args.expert_spec.build(args), args.out, progress_bar=True)
    _console().print(f"expert: {path}")
    return 0


# ---------------------------------------------------------------------- package
def _add_package(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("package", help="record an expert's or a teacher's demonstrations and write them with a manifest")
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--expert-dir", default=None, help="directory written by 'dgac expert'")
    who.add_argument("--teacher", default=None, help="a registered teacher of the robot envs, e.g. 'ik'")
    _add_episode_options(p, episodes=20, verb="record")
    p.add_argument("--out", required=True, help="package directory (expert.zip for an expert, dataset/, manifest.json)")
    p.add_argument("--command", action="append", default=None, help="command to list in the manifest (repeatable)")
    p.add_argument("--note", default=None, help="a remark for the manifest, e.g. why this algorithm was used")
    p.add_argument("--model", choices=("final", "best"), default="final",
                   help="with --expert-dir: the model at the end of training (expert.zip), or the best-scoring "
                   "of 'dgac expert --eval-every' evaluations (best.zip)")
    _add_trust_option(p, "the expert's zip")
    p.set_defaults(run=_package)


def _package(args: argparse.Namespace) -> int:
    from dgac.experiments.demos.packaging import package_demos, package_teacher_demos

    common = {"env_id": args.env, "out_dir": args.out, "episodes": args.episodes, "seed": args.seed}
    if args.teacher is not None:
        if args.model != "final":
            raise DgacError("--model applies to --expert-dir only; a teacher has no saved models")
        manifest = package_teacher_demos(teacher=args.teacher, commands=args.command, note=args.note, **common)
    else:
        manifest = package_demos(
            expert_dir=args.expert_dir,
            commands=args.command,
            note=args.note,
            model=args.model,
            trust_model_file=args.trust_model_file,
            **common,
        )
    _console().print(
        f"packaged {args.episodes} episodes of {args.env} in {args.out}; {args.teacher or 'expert'} return "
        f"{_fmt(manifest['expert_mean_return'], manifest['expert_std_return'])}"
    )
    return 0


# ---------------------------------------------------------------------- bench
def _add_bench(sub: argparse._SubParsersAction) -> None:
    from dgac.experiments.bench.grid import BenchSettings

    p = sub.add_parser("bench", help="run a benchmark grid (envs x methods x algos x seeds) on Ray; resumable")
    p.add_argument("--name", default="mujoco", help="grid name: results go to RESULTS_ROOT/NAME (default: %(default)s)")
    p.add_argument("--results-root", default="benchmarks/results", help="committed result files (default: %(default)s)")
    p.add_argument("--runs-root", default="runs/bench", help="run directories, not committed (default: %(default)s)")
    p.add_argument("--cpus", type=int, default=None, help="CPUs of the local Ray instance (default: all)")
    p.add_argument("--cpus-per-run", type=int, default=1, help="CPUs (and torch threads) per run (default: %(default)s)")
    p.add_argument("--address", default=None, help="an existing Ray cluster to submit to (default: start Ray here)")
    _add_env_mismatch_option(p, "datasets")
    # One source per setting: actor_epochs gives K_pi; bc the cloning.
    exclude = ("pretrain.actor.epochs", "pretrain.bc")
    spec = DataclassArguments(BenchSettings, exclude=exclude)
    spec.add_to(p)
    p.set_defaults(run=_bench, bench_spec=spec, resumable=True)


def _bench(args: argparse.Namespace) -> int:
    from dgac.experiments.bench.dispatch import run_bench

    settings = args.bench_spec.build(args)
    console = _console()
    outcome = run_bench(
        settings,
        results_dir=Path(args.results_root) / args.name,
        runs_dir=Path(args.runs_root) / args.name,
        cpus=args.cpus,
        cpus_per_run=args.cpus_per_run,
        address=args.address,
        on_event=console.print,
        allow_env_mismatch=args.allow_env_mismatch,
    )
    if outcome.failed:
        raise DgacError(
            f"{len(outcome.failed)} run(s) failed ({', '.join(name for name, _ in outcome.failed)}); "
            "fix the cause and run the same command again to resume"
        )
    console.print(f"grid {args.name}: all runs finished; results in {Path(args.results_root) / args.name}")
    return 0


# --------------------------------------------------------------------- report
ROBOT_RESULTS = "benchmarks/results/robot"
"""Where ``dgac bench --name robot`` puts the robot grid's results."""


def _add_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="turn a grid's result files into REPORT.md and plots (deterministic)")
    p.add_argument("--results", default="benchmarks/results/mujoco", help="a grid's result directory (default: %(default)s)")
    p.add_argument("--out", default="benchmarks/REPORT.md", help="report to write (default: %(default)s)")
    p.add_argument("--figures", default=None, help="plot directory (default: OUT's directory/figures)")
    p.add_argument(
        "--robot-results",
        default=None,
        help=(f"the robot grid's result directory for the section 'Robot' (default: {ROBOT_RESULTS} if it exists; "
              "'none': no robot section)"),
    )
    p.add_argument(
        "--baseline-results",
        default=None,
        help=("another grid's result directory whose runs stand in for the methods this grid lacks on the tasks "
              "it has (a grid of dgac variants against the main grid's PPO and bc); default: none"),
    )
    p.add_argument(
        "--seeds", type=int, nargs="+", default=None,
        help="report only the runs of these seeds, of the grid and the baseline (default: every seed)",
    )
    p.add_argument(
        "--compare-results", default=None,
        help=("another grid's result directory whose runs of the same task, method and seed are set beside "
              "this grid's (a variant of dgac against the grid it varies); default: none"),
    )
    p.set_defaults(run=_report)


def _report(args: argparse.Namespace) -> int:
    from dgac.experiments.report.document import write_report

    out = Path(args.out)
    figures = Path(args.figures) if args.figures else out.parent / "figures"
    if args.robot_results == "none":
        robot = None
    else:
        robot = args.robot_results or (ROBOT_RESULTS if Path(ROBOT_RESULTS).is_dir() else None)
    written = write_report(
        args.results, out, figures, robot_results=robot, baseline_results=args.baseline_results, seeds=args.seeds,
        compare_results=args.compare_results,
    )
    _console().print(f"wrote {', '.join(str(p) for p in written)}")
    return 0


# ---------------------------------------------------------------------- robot
def _add_robot(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("robot", help="the humanoid: write its URDF, watch it act (PNG or GIF)")
    robot = p.add_subparsers(dest="robot_command", required=True, metavar="ROBOT_COMMAND")
    urdf = robot.add_parser("urdf", help="write the generated 53-joint humanoid URDF")
    urdf.add_argument("--out", required=True, help="URDF file to write")
    urdf.set_defaults(run=_robot_urdf)
    render = robot.add_parser("render", help="run one episode and write the camera image (.png) or animation (.gif)")
    render.add_argument("--env", default="dgac/InMoovReach-v1", help="robot environment (default: %(default)s)")
    who = render.add_mutually_exclusive_group()
    who.add_argument("--model", default=None, help="SB3 model zip to act (default: the robot holds its rest pose)")
    who.add_argument("--teacher", default=None, help="a registered teacher to act: 'ik' or 'keyboard'")
    render.add_argument("--out", required=True, help="image to write: .png (last frame) or .gif (every K-th step)")
    render.add_argument("--steps", type=int, default=100, help="steps to run (default: %(default)s)")
    render.add_argument("--every", type=int, default=4, help="steps between GIF frames (default: %(default)s)")
    render.add_argument("--seed", type=int, default=0, help="seed of the reset (default: %(default)s)")
    render.add_argument("--width", type=int, default=320, help="image width in pixels (default: %(default)s)")
    render.add_argument("--height", type=int, default=240, help="image height in pixels (default: %(default)s)")
    _add_trust_option(render, "the --model zip")
    render.set_defaults(run=_robot_render)


def _robot_urdf(args: argparse.Namespace) -> int:
    from dgac.robot import NUM_JOINTS, write_humanoid_urdf

    path = write_humanoid_urdf(args.out)
    _console().print(f"wrote the {NUM_JOINTS}-joint humanoid to {path}")
    return 0


def _robot_render(args: argparse.Namespace) -> int:
    from dgac.experiments.demos.teachers import render_robot

    path = render_robot(
        args.env,
        args.out,
        model=args.model,
        teacher=args.teacher,
        steps=args.steps,
        every=args.every,
        seed=args.seed,
        width=args.width,
        height=args.height,
        trust_model_file=args.trust_model_file,
    )
    _console().print(f"wrote {path} ({args.env}, {args.model or args.teacher or 'rest pose'}, {args.steps} steps)")
    return 0


# --------------------------------------------------------------------- studio
def _add_studio(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("studio", help="the teaching studio in the browser: demonstrate, teach, watch, correct the robot")
    p.add_argument("--host", default="127.0.0.1", help="interface to listen on (default: %(default)s, this machine only)")
    p.add_argument("--port", type=int, default=0, help="port to listen on (default: 0, a free one; the URL says which)")
    p.add_argument("--workspace", default="studio", help="folder for episodes, datasets and runs (default: %(default)s)")
    p.add_argument(
        "--action-noise",
        type=float,
        default=None,
        help="std of the DART noise the env adds to a person's recorded actions (the episode keeps the clean ones), "
        "share of half the action range; 0: none (default: 0.3, the IK teacher's; docs/studio.md)",
    )
    p.set_defaults(run=_studio)


def _studio(args: argparse.Namespace) -> int:
    try:
        from dgac.studio.server import serve
    except ImportError as exc:
        raise DgacError(f"the studio needs FastAPI and uvicorn ({exc}); pip install fastapi uvicorn websockets") from None

    try:
        noise = {} if args.action_noise is None else {"action_noise": args.action_noise}
        serve(host=args.host, port=args.port, workspace=args.workspace, **noise)
    except KeyboardInterrupt:
        # Ctrl-C is how the studio is stopped; every episode and run is already on disk.
        pass
    print("dgac studio: stopped", file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``dgac`` argument parser."""
    from dgac import __version__

    parser = argparse.ArgumentParser(
        prog="dgac", description="Demonstration-Guided Actor-Critic: teach RL agents from a few demonstrations."
    )
    parser.add_argument("--version", action="version", version=f"dgac {__version__}")
    parser.add_argument(
        "--threads", type=int, default=1, help="PyTorch CPU threads (default: %(default)s; small nets run best on 1)"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    commands = (_add_record, _add_pretrain, _add_train, _add_teach, _add_evaluate, _add_play, _add_expert, _add_package)
    for add in (*commands, _add_bench, _add_report, _add_robot, _add_studio):
        add(sub)
    return parser


_PYTHON_SHOWWARNING = warnings.showwarning


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int, *args: Any) -> None:
    """Print a :class:`DgacWarning` as one ``dgac: warning:`` line (no source line); others as Python does."""
    if issubclass(category, DgacWarning):
        print(f"dgac: warning: {message}", file=sys.stderr)
    else:
        _PYTHON_SHOWWARNING(message, category, filename, lineno, *args)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.threads < 1:
        print(f"dgac: error: --threads must be positive, got {args.threads}", file=sys.stderr)
        return 2
    import torch

    torch.set_num_threads(args.threads)
    # Minari nags about optional metadata and SB3 about full-batch sizes; neither is
    # actionable for a user of this CLI.
    warnings.filterwarnings("ignore", category=UserWarning, module=r"minari(\..*)?")
    warnings.filterwarnings("ignore", message=r".*mini-batch size.*")
    warnings.filterwarnings("ignore", message=r"rich is experimental")
    warnings.showwarning = _show_warning
    # A file-size limit (ulimit -f) kills the process with SIGXFSZ by default; ignored,
    # the write fails with EFBIG instead, which ends in the one-line error below.
    if hasattr(signal, "SIGXFSZ"):
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    try:
        return int(args.run(args))
    except DgacError as exc:
        print(f"dgac: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:
        # Writes that go through dgac._io say so themselves; this catches the others
        # (SB3's monitor file, TensorBoard, HDF5).
        from dgac._io import no_space_error

        full = no_space_error(exc)
        if full is None:
            raise
        where = f" writing {full.filename}" if full.filename else ""
        print(
            f"dgac: error: disk full or file too large{where}: {full.strerror or full}; "
            "free some space (or raise the file-size limit) and run the same command again",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        if getattr(args, "resumable", False):
            print("dgac: interrupted; run the same command again to resume", file=sys.stderr)
        else:
            print("dgac: interrupted before it finished; run it again to start over", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
