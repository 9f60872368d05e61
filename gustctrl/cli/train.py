"""``gustctrl train``, ``gustctrl pretrain`` and ``gustctrl curves``: the RL training commands.

    gustctrl train CONFIG [--resume] [--from CHECKPOINT] [--iterations N] [--out DIR]
                          [--dtype float32|float64] [--device DEV] [--ray local|auto|ADDRESS]
    gustctrl pretrain CONFIG [--expert SPEC] [--episodes N] [--out DIR]
    gustctrl curves CSV [CSV ...] --out PNG [--label NAME ...]

CONFIG is a JSON or TOML `TrainConfig` (the paper's are in ``configs/``), or the name of
one there (``gustctrl train quarter_single_scratch``). The output
directory defaults to ``runs/<config name>-seed<seed>``. ``--ray`` collects the rollouts
on Ray actors (the config's ``ray`` section says how many and their resources) while the
learner and the checkpoints stay in this process; see docs/cluster.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gustctrl.cli import _args
from gustctrl.cli._common import add_ray_arg
from gustctrl.errors import UsageError


def _out_dir(args: argparse.Namespace, cfg) -> Path:
    return Path(args.out) if args.out else Path("runs") / f"{cfg.name}-seed{cfg.seed}"


def _load(args: argparse.Namespace):
    from gustctrl.rl.config import load_config

    overrides = {}
    if getattr(args, "seed", None) is not None:
        overrides["seed"] = args.seed
    if getattr(args, "expert", None):
        overrides["pretrain.expert"] = args.expert
    if getattr(args, "episodes", None):
        overrides["pretrain.episodes"] = args.episodes
    cfg = load_config(args.config, **overrides)
    plant_options = {k: v for k in ("dtype", "device")
                     if (v := getattr(args, k, None)) is not None}
    if plant_options:
        from dataclasses import replace

        cfg = replace(cfg, env=replace(cfg.env, plant_kwargs={**cfg.env.plant_kwargs,
                                                               **plant_options}))
        cfg.validate()
    return cfg


def run_train(args: argparse.Namespace) -> int:
    from gustctrl.rl.distributed import RolloutError
    from gustctrl.rl.ppo import CHECKPOINT_NAME
    from gustctrl.rl.training import train

    execution = None
    try:
        if args.ray is not None:
            from gustctrl.cluster import connect

            connect(args.ray, option="--ray")
            execution = {"ppo.vector": "ray", "ray.address": args.ray}
        if args.device is not None:  # also on a resume without CONFIG
            execution = {**(execution or {}), "env.plant_kwargs.device": args.device}
        if args.resume and args.config is None:
            if not args.out:
                raise UsageError("--resume without CONFIG needs --out DIR")
            cfg, out = None, Path(args.out)
        else:
            if args.config is None:
                raise UsageError("CONFIG is required (or --resume --out DIR)")
            cfg = _load(args)
            out = _out_dir(args, cfg)
        resume = args.resume
        if resume and cfg is not None and not (out / CHECKPOINT_NAME).is_file():
            # One command line starts a run and continues it (restart scripts, nohup);
            # a bare --resume --out DIR still needs a run to be there.
            print(f"gustctrl train: no checkpoint in {out}; starting a new run there "
                  "(--resume continues it)", file=sys.stderr)
            resume = False
        if resume:
            trainer = train(cfg, out, resume=True, iterations=args.iterations,
                            progress=not args.quiet, execution=execution)
        else:
            trainer = train(cfg, out, from_checkpoint=args.from_checkpoint,
                            iterations=args.iterations, progress=not args.quiet,
                            execution=execution)
    except RolloutError as exc:
        if args.debug:
            raise
        print(f"gustctrl train: error: {' '.join(str(exc).split())}; the last finished "
              "iteration is checkpointed, continue with --resume", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        if args.debug:
            raise
        print("gustctrl train: interrupted; the last finished iteration is checkpointed, "
              "continue with --resume", file=sys.stderr)
        return 130
    last = trainer.curve[-1] if trainer.curve else {}
    summary = {"out": str(out), "iteration": trainer.iteration,
               "mean_reward": last.get("mean_reward")}
    if trainer.config.refine is not None:
        from gustctrl.rl.checkpoint import load_checkpoint
        from gustctrl.rl.refine import CHECKPOINT_NAME as REFINED
        from gustctrl.rl.refine import REFINE_DIR

        refined = out / REFINE_DIR / REFINED
        if refined.is_file():
            summary.update(refined_policy=str(refined),
                           refine_round=load_checkpoint(refined)["refine_round"])
    print(json.dumps(summary))
    return 0


def run_pretrain(args: argparse.Namespace) -> int:
    from gustctrl.rl.training import pretrain

    cfg = _load(args)
    if cfg.pretrain is None:
        from dataclasses import replace

        from gustctrl.rl.config import PretrainConfig

        cfg = replace(cfg, pretrain=PretrainConfig()).validate()
    out = _out_dir(args, cfg)
    out.mkdir(parents=True, exist_ok=True)
    _, report = pretrain(cfg, out, eval_episodes=args.eval_episodes, progress=not args.quiet)
    print(json.dumps({"out": str(out / "pretrained.pt"), **report.to_dict()}, indent=2))
    return 0


def run_curves(args: argparse.Namespace) -> int:
    from gustctrl.rl.curves import plot_learning_curves

    labels = args.label or [Path(c).parent.name or Path(c).stem for c in args.csv]
    if len(labels) != len(args.csv):
        print("gustctrl curves: give one --label per CSV (equal labels are averaged as seeds)",
              file=sys.stderr)
        return 2
    groups: dict[str, list[str]] = {}
    for label, path in zip(labels, args.csv, strict=True):
        groups.setdefault(label, []).append(path)
    try:
        path = plot_learning_curves(groups, args.out, window=args.window, title=args.title,
                                    ylim=args.ylim)
    except (ValueError, FileNotFoundError) as exc:
        print(f"gustctrl curves: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    print(path)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train a PPO policy (optionally pretrained or transferred)",
                       description="Train the transformer PPO agent of the paper from a "
                       "configuration file; checkpoints after every iteration.")
    p.add_argument("config", nargs="?", default=None,
                   help="JSON or TOML training config, or the name of a recipe in configs/ "
                   "(e.g. quarter_single_scratch)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out (or the config's default directory); "
                   "with CONFIG and no run there yet, start it")
    p.add_argument("--from", dest="from_checkpoint", default=None, metavar="CHECKPOINT",
                   help="start from this checkpoint's policy (transfer; see the config's init)")
    p.add_argument("--iterations", type=_args.limited("iterations"), default=None, metavar="N",
                   help="stop when the run has done N iterations in all (default: the "
                   "config's ppo.iterations; the run's config is not changed)")
    p.add_argument("--out", default=None, metavar="DIR", help="output directory")
    p.add_argument("--seed", type=_args.non_negative_int, default=None,
                   help="override the config's seed")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--dtype", choices=["float32", "float64"], default=None,
                   help="precision of the IBPM plant's flow fields (sets "
                   "env.plant_kwargs.dtype; float32 trains about twice as fast)")
    p.add_argument("--device", type=_args.torch_device, default=None,
                   help="where the IBPM plant's fields live: cpu or cuda[:N] "
                   "(sets env.plant_kwargs.device; may change when a run is resumed)")
    add_ray_arg(p, "collect the rollouts on Ray actors (ppo.vector = 'ray')")
    p.set_defaults(func=run_train)

    p = sub.add_parser("pretrain", help="imitate an expert controller (paper eq. pretraining)",
                       description="Collect expert episodes on the training environment, fit "
                       "the policy to them and report the imitation error; writes "
                       "pretrained.pt for `gustctrl train --from`.")
    p.add_argument("config", help="JSON or TOML training config")
    p.add_argument("--expert", default=None, metavar="SPEC", help="expert controller, e.g. p:kp=80")
    p.add_argument("--episodes", type=_args.limited("episodes"), default=None,
                   help="expert episodes to collect")
    p.add_argument("--eval-episodes", type=_args.limited("episodes"), default=16,
                   help="episodes to compare the imitation with the expert on (default 16)")
    p.add_argument("--out", default=None, metavar="DIR", help="output directory")
    p.add_argument("--seed", type=_args.non_negative_int, default=None,
                   help="override the config's seed")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run_pretrain)

    p = sub.add_parser("curves", help="plot learning curves (mean/std over seeds, moving average)")
    p.add_argument("csv", nargs="+", help="learning_curve.csv files")
    p.add_argument("--out", required=True, metavar="PNG")
    p.add_argument("--label", action="append", default=None,
                   help="label per CSV, in order; equal labels are averaged as seeds")
    p.add_argument("--window", type=_args.limited("curve_window"), default=50,
                   help="moving-average window (default 50)")
    p.add_argument("--title", default=None)
    p.add_argument("--ylim", type=_args.range_pair, default=None, metavar="LO,HI",
                   help="reward axis range, e.g. --ylim=-200,100 (a scratch run's first "
                   "iterations otherwise squash the rest)")
    p.set_defaults(func=run_curves)
