"""What ``gustctrl pretrain`` and ``gustctrl train`` run: pretraining, transfer, PPO, resume.

A new run starts its policy from, in this order of precedence: a checkpoint given with
``from_checkpoint`` or ``config.init.checkpoint`` (transfer; ``config.init`` says what to
keep), a warm-start stage when ``config.warm_start`` is set (a cheaper run first, in
``OUT/warm_start``, whose policy is then transferred), expert pretraining when
``config.pretrain`` is set, or a fresh initialisation. A
resumed run continues from ``out_dir/checkpoint.pt`` with the configuration saved there.
When ``config.refine`` is set, the finished PPO run is then refined
(`gustctrl.rl.refine`) in ``OUT/refine``, which a resume also continues.
Both hold the output directory for the whole run (`gustctrl.rl.rundir.own_run_dir`), so
a second process on the same directory is refused instead of overwriting the first.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from gustctrl.rl.checkpoint import save_checkpoint
from gustctrl.rl.config import InitConfig, TrainConfig, warm_start_stage
from gustctrl.rl.networks import ActorCritic
from gustctrl.rl.ppo import (
    CHECKPOINT_NAME,
    Trainer,
    execution_overrides,
    make_vector_env,
    policy_state,
)
from gustctrl.rl.pretrain import (
    PretrainReport,
    collect_dagger_data,
    collect_expert_data,
    evaluate_controller,
    evaluate_policy,
    make_expert,
    pretrain_policy,
)
from gustctrl.rl.refine import REFINE_DIR, refine
from gustctrl.rl.rundir import own_run_dir
from gustctrl.rl.seeding import env_seeds, stream_seed

__all__ = ["PRETRAINED_NAME", "WARM_START_DIR", "pretrain", "train"]

PRETRAINED_NAME = "pretrained.pt"
#: Where a run with a ``warm_start`` section trains its first stage (inside its own folder).
WARM_START_DIR = "warm_start"


def pretrain(config: TrainConfig, out_dir: str | Path | None = None,
             eval_episodes: int = 16, progress: bool = False
             ) -> tuple[ActorCritic, PretrainReport]:
    """Imitate ``config.pretrain.expert`` on the training environment.

    The expert data come from the "pretrain" seed stream, round 0; DAgger round r
    (``pretrain.dagger_rounds``) drives episodes of round 3 + r. The report compares the
    deterministic policy with the expert on ``eval_episodes`` other episodes (round 1).
    The episodes run side by side on a vector environment (at most ``ppo.num_envs`` at a
    time; on the IBPM plant one batched solver, in the plant's configured precision).
    With ``out_dir`` the policy is saved as ``pretrained.pt`` with ``pretrain_report.json``.
    ``progress`` shows tqdm bars over the expert episodes and the fit's epochs.
    """
    cfg = config.validate().pretrain
    if cfg is None:
        raise ValueError("the configuration has no 'pretrain' section")
    with own_run_dir(out_dir) if out_dir is not None else contextlib.nullcontext():
        return _pretrain(config, cfg, out_dir, eval_episodes, progress)


def _pretrain(config: TrainConfig, cfg: Any, out_dir: str | Path | None, eval_episodes: int,
              progress: bool) -> tuple[ActorCritic, PretrainReport]:
    torch.set_num_threads(config.torch_threads)
    env = _episode_env(config, cfg.episodes)
    expert = make_expert(cfg.expert)
    data = collect_expert_data(env, expert, env_seeds(config.seed, "pretrain", 0, cfg.episodes),
                               cfg.gamma, progress=progress)
    meta = env.plant_meta
    env.close()
    torch.manual_seed(config.seed)
    policy = ActorCritic.for_plant(meta, config.network, config.variants)
    fit_seed = stream_seed(config.seed, "pretrain", 2)
    report = pretrain_policy(policy, data, cfg, seed=fit_seed, progress=progress)
    expert_reward = report.expert_mean_reward
    for r in range(cfg.dagger_rounds):
        env = _episode_env(config, cfg.episodes)
        seeds = env_seeds(config.seed, "pretrain", 3 + r, cfg.episodes)
        data = data.concat(collect_dagger_data(env, expert, policy, seeds, cfg.gamma,
                                               progress=progress))
        env.close()
        report = pretrain_policy(policy, data, cfg, progress=progress,
                                 seed=stream_seed(config.seed, "pretrain", 2, r + 1))
    report.expert_mean_reward = expert_reward
    report.dagger_rounds = cfg.dagger_rounds
    if eval_episodes > 0:
        seeds = env_seeds(config.seed, "pretrain", 1, eval_episodes)
        env = _episode_env(config, eval_episodes)
        policy_rewards = evaluate_policy(policy, env, seeds, progress=progress)
        expert_rewards = evaluate_controller(expert, env, seeds, progress=progress)
        env.close()
        report.expert_mean_reward = float(np.mean(expert_rewards))
        report.policy_mean_reward = float(np.mean(policy_rewards))
        report.reward_ratio = report.policy_mean_reward / report.expert_mean_reward
    if out_dir is not None:
        out = Path(out_dir)
        save_checkpoint(out / PRETRAINED_NAME, policy_state(
            policy, meta, config, pretrain_report=report.to_dict()))
        (out / "pretrain_report.json").write_text(json.dumps(report.to_dict(), indent=2))
    return policy, report


def _episode_env(config: TrainConfig, episodes: int) -> Any:
    """Where pretraining runs ``episodes`` episodes: a vector environment of at most
    ``ppo.num_envs`` plates on one batch of plants (one batched solver call per step on
    the IBPM plant; the linear plants stepped one after another, as a single environment
    would, with the same episodes)."""
    return make_vector_env(config.env, min(episodes, config.ppo.num_envs), "batched")


def train(config: TrainConfig | None, out_dir: str | Path, *, resume: bool = False,
          from_checkpoint: str | Path | None = None, iterations: int | None = None,
          progress: bool = False,
          callback: Callable[[Trainer, dict[str, float]], Any] | None = None,
          execution: dict[str, Any] | None = None) -> Trainer:
    """Run (or continue) a training run in ``out_dir``; returns the closed `Trainer`.

    ``iterations`` is where to stop, counted from the start of the run (default the
    configured ``ppo.iterations``); it does not change the run's configuration, so a
    later resume continues towards ``ppo.iterations``. When resuming, ``config`` may be
    None (the run's own is used); a given one must equal the run's, apart from
    ``ppo.iterations`` and how the run is executed (``ppo.vector``, the ``ray`` section
    and ``env.plant_kwargs.device``, which are taken from it). ``execution`` overrides
    those execution settings (dotted keys, e.g. ``{"ppo.vector": "ray", "ray.address":
    "auto"}``). ``callback(trainer, row)`` runs after every iteration; returning True
    stops the run there (`Trainer.train`).

    Raises
    ------
    gustctrl.rl.rundir.RunDirectoryBusy
        Another process is running in ``out_dir``.
    """
    if resume and not Path(out_dir).is_dir():  # before the lock would create it
        raise FileNotFoundError(f"nothing to resume: {out_dir} does not exist")
    with own_run_dir(out_dir):
        return _train(config, Path(out_dir), resume, from_checkpoint, iterations, progress,
                      callback, execution)


def _train(config: TrainConfig | None, out: Path, resume: bool,
           from_checkpoint: str | Path | None, iterations: int | None, progress: bool,
           callback: Callable[[Trainer, dict[str, float]], Any] | None,
           execution: dict[str, Any] | None) -> Trainer:
    if resume:
        if from_checkpoint is not None:
            raise ValueError("give either resume or from_checkpoint, not both")
        if not (out / CHECKPOINT_NAME).is_file():
            raise FileNotFoundError(f"nothing to resume: {out / CHECKPOINT_NAME} does not exist")
        changes = {} if config is None else {"ppo.vector": config.ppo.vector, **{
            f"ray.{k}": v for k, v in config.to_dict()["ray"].items()}}
        if config is not None and "device" in config.env.plant_kwargs:
            changes["env.plant_kwargs.device"] = config.env.plant_kwargs["device"]
        trainer = Trainer.resume(out, execution={**changes, **(execution or {})})
        if config is not None:
            try:
                _check_same_run(config, trainer.config)
            except ValueError:
                trainer.close()
                raise
    else:
        if config is None:
            raise ValueError("a new run needs a configuration")
        if execution:
            config = config.override(**execution_overrides(execution))
        if (out / CHECKPOINT_NAME).exists():
            raise FileExistsError(f"{out} already holds a run; resume it or choose another "
                                  "output directory")
        if from_checkpoint is None and config.init.checkpoint is None \
                and config.warm_start is not None:
            from_checkpoint = _warm_start(config, out, progress)
        if from_checkpoint is not None:
            config = replace(config, init=replace(config.init or InitConfig(),
                                                  checkpoint=str(from_checkpoint)))
        config = config.validate()
        policy, optimizer_state, extra = None, None, {}
        if config.init.checkpoint is not None:
            policy, optimizer_state = Trainer.initial_policy(config, config.init.checkpoint)
            extra["init"] = config.init.checkpoint
        elif config.pretrain is not None:
            out.mkdir(parents=True, exist_ok=True)
            policy, report = pretrain(config, out, progress=progress)
            extra["pretrain"] = report.to_dict()
        trainer = Trainer(config, out, policy, optimizer_state, extra)
    try:
        trainer.train(iterations, progress=progress, callback=callback)
        if trainer.curve:
            trainer.plot()
    finally:
        trainer.close()
    if trainer.config.refine is not None and trainer.iteration >= trainer.config.ppo.iterations:
        refine(trainer.config, out / REFINE_DIR, out / CHECKPOINT_NAME, progress=progress)
    return trainer


def _warm_start(config: TrainConfig, out: Path, progress: bool) -> Path:
    """Run (or finish, after a kill) ``config``'s warm-start stage in ``OUT/warm_start``;
    the checkpoint whose policy starts the run proper."""
    stage, folder = warm_start_stage(config), out / WARM_START_DIR
    resume = (folder / CHECKPOINT_NAME).is_file()
    trainer = train(None if resume else stage, folder, resume=resume,
                    iterations=stage.ppo.iterations, progress=progress)
    if trainer.iteration < stage.ppo.iterations:
        raise RuntimeError(f"the warm-start stage in {folder} stopped at iteration "
                           f"{trainer.iteration} of {stage.ppo.iterations}")
    return folder / CHECKPOINT_NAME


def _check_same_run(given: TrainConfig, saved: TrainConfig) -> None:
    a, b = given.to_dict(), saved.to_dict()
    for d in (a, b):  # where the stopping point and the execution may differ
        d["ppo"].pop("iterations")
        d["ppo"].pop("vector")
        d.pop("ray")
        d["env"]["plant_kwargs"].pop("device", None)
    if a != b:
        diff = sorted(_diff(a, b))
        raise ValueError(f"the configuration differs from the run being resumed in {diff}; "
                         "resume without CONFIG, or start a new run in another directory")


def _diff(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in set(a) | set(b):
            out += _diff(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    return [] if a == b else [prefix.rstrip(".")]
