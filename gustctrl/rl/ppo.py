"""Proximal policy optimisation for the gust task, in the style of CleanRL's ppo_continuous_action.

The rollouts (`make_vector_env`, `collect_rollout`, `LocalCollector`, in
`gustctrl.rl.rollout` and re-exported here) run the parallel environments for one
iteration; `compute_gae` turns the rewards into advantages and returns, `ppo_update`
makes the clipped-surrogate passes, and `Trainer` strings these together with
checkpointing, resume, transfer and the learning curve. The Trainer gets its rollouts from
a collector (`make_collector`): `LocalCollector` over a vector environment of this
machine, or, for ``ppo.vector = "ray"``, `gustctrl.rl.distributed.RayRolloutCollector`
over Ray actors; both return the same `Rollout` for the same seeds and policy.

This module is the paper's PPO. The research options beyond it are training variants
(`gustctrl.rl.variants`, named in the configuration's ``variants`` table), whose hooks the
Trainer calls at fixed points of an iteration: the rollout PPO learns from, whether the
update moves only the critic, before and after the advantages, the curve's extra columns,
whether the observation statistics are updated, and what a checkpoint keeps.

Conventions (paper Sec. II.B, Table II; CleanRL):

- Every iteration starts all ``num_envs`` environments from a fresh reset, with gusts
  seeded by (seed, iteration, env), and runs them ``num_steps`` control steps (default:
  one episode). The learning curve's "episode reward" of an iteration is the mean total
  reward of the first episode of every environment, as in the paper.
- gymnasium 1.x vector environments reset a finished sub-environment on the *next* call
  to ``step`` (NEXT_STEP autoreset): that call ignores the action and returns the first
  observation of the new episode with reward 0. Such steps are marked invalid and
  dropped from the loss; the value of the observation they were given (the last
  observation of the finished episode) is exactly the bootstrap value the preceding
  step needs when the episode ended at the time limit.
- The value is bootstrapped at time-limit truncation and at the end of the rollout, not at
  a pitch-limit termination. GAE never chains across episodes.
- Advantages are normalised per minibatch; the value loss is clipped only with
  ``ppo.clip_vloss`` (on by default, see `PPOConfig`); the global gradient norm is
  clipped; Adam with eps = 1e-5; orthogonal initialisation (`networks`).
- Actions are sampled in the normalised space; the environment clips them to [-1, 1], and
  the log-probability is that of the unclipped sample.
"""

from __future__ import annotations

import math
import random
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from gustctrl import __version__
from gustctrl.rl import curves
from gustctrl.rl.checkpoint import FORMAT, load_checkpoint, load_policy, save_checkpoint
from gustctrl.rl.config import PPOConfig, TrainConfig
from gustctrl.rl.networks import ActorCritic
from gustctrl.rl.rollout import (
    LocalCollector,
    Rollout,
    collect_rollout,
    draw_noise,
    make_vector_env,
    previous_steps,
)
from gustctrl.rl.seeding import env_seeds, stream_seed
from gustctrl.rl.variants import Variants

__all__ = [
    "LocalCollector",
    "Rollout",
    "Trainer",
    "collect_rollout",
    "compute_gae",
    "draw_noise",
    "flat_samples",
    "make_collector",
    "make_vector_env",
    "ppo_update",
    "score_samples",
]

CHECKPOINT_NAME = "checkpoint.pt"
CURVE_NAME = "learning_curve.csv"


def make_collector(config: TrainConfig) -> Any:
    """The rollout collector ``config.ppo.vector`` asks for (Ray's is imported only then)."""
    if config.ppo.vector == "ray":
        from gustctrl.rl.distributed import RayRolloutCollector

        return RayRolloutCollector(config.env, config.ppo.num_envs, config.ray,
                                   torch_threads=config.torch_threads)
    return LocalCollector(config.env, config.ppo.num_envs, config.ppo.vector)


def compute_gae(rewards: torch.Tensor, values: torch.Tensor, terminated: torch.Tensor,
                truncated: torch.Tensor, valid: torch.Tensor, next_value: torch.Tensor,
                gamma: float, gae_lambda: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimates and value targets for a NEXT_STEP-autoreset rollout.

    ``delta_t = r_t + gamma (1 - terminated_t) V_{t+1} - V_t`` and
    ``A_t = delta_t + gamma lambda (1 - done_t) A_{t+1}``, where V_{t+1} is the value of
    the observation returned by step t: ``values[t + 1]`` (for an autoreset step, the value
    of the finished episode's last observation) or ``next_value`` after the last step.
    Invalid (autoreset) steps get zero advantage and never enter another step's estimate.
    """
    num_steps = rewards.shape[0]
    advantages = torch.zeros_like(rewards)
    last = torch.zeros_like(next_value)
    for t in reversed(range(num_steps)):
        v_next = next_value if t == num_steps - 1 else values[t + 1]
        not_terminated = 1.0 - terminated[t].float()
        not_done = 1.0 - (terminated[t] | truncated[t]).float()
        delta = rewards[t] + gamma * not_terminated * v_next - values[t]
        last = (delta + gamma * gae_lambda * not_done * last) * valid[t].float()
        advantages[t] = last
    return advantages, advantages + values


def flat_samples(rollout: Rollout) -> dict[str, torch.Tensor]:
    """The valid steps of ``rollout`` as flat ``(batch, ...)`` tensors, each beside its
    predecessor (`previous_steps`), which `score_samples` reads."""
    keep = rollout.valid.reshape(-1)
    prev_obs, prev_actions, fresh = previous_steps(rollout)

    def flat(x: torch.Tensor, *shape: int) -> torch.Tensor:
        return x.reshape(-1, *shape)[keep]

    obs_shape = rollout.obs.shape[2:]
    return {"obs": flat(rollout.obs, *obs_shape), "actions": flat(rollout.actions, 1),
            "logprobs": flat(rollout.logprobs), "values": flat(rollout.values),
            "states": flat(rollout.critic_states, rollout.critic_states.shape[-1]),
            "offsets": flat(rollout.noise_offsets, 1), "scales": flat(rollout.noise_scales, 1),
            "prev_obs": flat(prev_obs, *obs_shape), "prev_actions": flat(prev_actions, 1),
            "fresh": flat(fresh)}


def score_samples(policy: ActorCritic, samples: dict[str, torch.Tensor], idx: torch.Tensor
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Log-probability, entropy and value of the samples ``idx`` under ``policy``.

    The value head reads the rollout's state (`ActorCritic.critic_input`). The action's
    distribution carries the exploration offset the policy's variants score it with
    (`Variants.score_offsets`: the rollout's, unless the ``exploration`` variant is
    exogenous).
    """
    state = policy.critic_input(samples["states"][idx], samples["offsets"][idx])
    offsets = policy.variants.score_offsets(policy, samples, idx)
    _, logprob, entropy, value = policy.get_action_and_value(
        samples["obs"][idx], samples["actions"][idx], state=state, noise_offset=offsets,
        noise_scale=samples["scales"][idx])
    return logprob, entropy, value


def ppo_update(policy: ActorCritic, optimizer: torch.optim.Optimizer, rollout: Rollout,
               advantages: torch.Tensor, returns: torch.Tensor, cfg: PPOConfig,
               rng: np.random.Generator, critic_only: bool = False) -> dict[str, float]:
    """``cfg.update_epochs`` passes of clipped-surrogate PPO over the valid samples.

    With ``critic_only`` the loss is the value loss alone and only
    `ActorCritic.critic_parameters` move (the ``critic_warmup`` variant).
    """
    samples = flat_samples(rollout)
    b_logprobs, b_values = samples["logprobs"], samples["values"]
    keep = rollout.valid.reshape(-1)
    b_adv = advantages.reshape(-1)[keep]
    b_returns = returns.reshape(-1)[keep]
    batch = b_logprobs.shape[0]
    n_mb = min(cfg.num_minibatches, batch)

    params = policy.critic_parameters() if critic_only else list(policy.parameters())
    clipfracs, approx_kl = [], torch.tensor(0.0)
    pg_loss = v_loss = entropy_loss = torch.tensor(0.0)
    for _ in range(cfg.update_epochs):
        for mb in np.array_split(rng.permutation(batch), n_mb):
            mb = torch.as_tensor(mb)
            newlogprob, entropy, newvalue = score_samples(policy, samples, mb)
            logratio = newlogprob - b_logprobs[mb]
            ratio = logratio.exp()
            with torch.no_grad():
                approx_kl = ((ratio - 1) - logratio).mean()
                clipfracs.append(((ratio - 1.0).abs() > cfg.clip_coef).float().mean().item())

            mb_adv = b_adv[mb]
            if cfg.norm_adv and len(mb) > 1:
                mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std() + 1e-8)
            pg_loss = torch.max(
                -mb_adv * ratio, -mb_adv * torch.clamp(ratio, 1 - cfg.clip_coef, 1 + cfg.clip_coef)
            ).mean()

            if cfg.clip_vloss:
                v_unclipped = (newvalue - b_returns[mb]) ** 2
                v_clipped = b_values[mb] + torch.clamp(newvalue - b_values[mb],
                                                       -cfg.clip_coef, cfg.clip_coef)
                v_loss = 0.5 * torch.max(v_unclipped, (v_clipped - b_returns[mb]) ** 2).mean()
            else:
                v_loss = 0.5 * ((newvalue - b_returns[mb]) ** 2).mean()

            entropy_loss = entropy.mean()
            loss = (cfg.vf_coef * v_loss if critic_only else
                    pg_loss - cfg.ent_coef * entropy_loss + cfg.vf_coef * v_loss)
            optimizer.zero_grad()
            # Gradients only for ``params``: the others keep grad None, which Adam skips
            # (moments and all), so a warm-up leaves the policy exactly as it was.
            grads = torch.autograd.grad(loss, params, allow_unused=True)
            for p, g in zip(params, grads, strict=True):
                p.grad = g
            nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
            optimizer.step()
        if cfg.target_kl is not None and approx_kl > cfg.target_kl:
            break

    y_pred, y_true = b_values.numpy(), b_returns.numpy()
    var_y = np.var(y_true)
    explained = float("nan") if var_y == 0 else float(1 - np.var(y_true - y_pred) / var_y)
    return {
        "policy_loss": pg_loss.item(), "value_loss": v_loss.item(),
        "entropy": entropy_loss.item(), "approx_kl": approx_kl.item(),
        "clipfrac": float(np.mean(clipfracs)) if clipfracs else 0.0,
        "explained_variance": explained, "batch": batch,
    }


class Trainer:
    """A resumable PPO run writing to ``out_dir``.

    Build a fresh run with ``Trainer(config, out_dir)`` (optionally with an initial policy
    from pretraining or transfer, see `Trainer.initial_policy`), or continue one with
    `Trainer.resume`. `train` runs iterations until ``config.ppo.iterations``; after every
    iteration it writes ``checkpoint.pt`` (atomically), ``learning_curve.csv`` and the
    policy of that iteration under ``policies/``: the last ``keep_policies`` are kept, and
    every ``milestone_every``-th for good, so that a long run can still be evaluated at
    earlier iterations (a policy is ~110 KB; 200 iterations keep 20 milestones).
    """

    keep_policies = 5
    milestone_every = 10

    def __init__(self, config: TrainConfig, out_dir: str | Path,
                 policy: ActorCritic | None = None,
                 optimizer_state: dict[str, Any] | None = None,
                 extra: dict[str, Any] | None = None) -> None:
        self.config = config.validate()
        self.out_dir = Path(out_dir)
        torch.set_num_threads(config.torch_threads)
        seed = config.seed
        random.seed(seed)
        torch.manual_seed(seed)

        self.variants = Variants(config.variants)
        self.variants.start(config)
        self.collector = make_collector(config)
        self.plant_meta = dict(self.collector.env_attr("plant_meta")[0])
        self.num_steps = config.ppo.num_steps or int(self.collector.env_attr("episode_steps")[0])
        if policy is None:
            policy = ActorCritic.for_plant(self.plant_meta, config.network, self.variants)
        # The policy's variants must shape it as the run's do (a resumed old checkpoint,
        # a transfer, pretraining); it then samples and is scored as the run says.
        policy.variants.transfer_to(self.variants.policy_part(), "the given policy", True)
        policy.variants = self.variants.policy_part()
        check_policy_fits(policy, self.plant_meta)
        self.policy = policy.train()
        for p in self.policy.parameters():
            p.requires_grad_(True)
        self.optimizer = torch.optim.Adam(self.policy.parameters(),
                                          lr=config.ppo.learning_rate, eps=1e-5)
        if optimizer_state is not None:
            self.optimizer.load_state_dict(optimizer_state)
            for group in self.optimizer.param_groups:
                group["lr"] = config.ppo.learning_rate
        self.rng = np.random.default_rng(stream_seed(seed, "update"))
        self.generator = torch.Generator().manual_seed(stream_seed(seed, "torch"))
        self.iteration = 0
        self.global_step = 0
        self.curve: list[dict[str, float]] = []
        self.extra = dict(extra or {})
        self._writer = None

    # -- construction -------------------------------------------------------------------
    @classmethod
    def resume(cls, out_dir: str | Path, execution: dict[str, Any] | None = None) -> Trainer:
        """Continue the run saved in ``out_dir`` exactly where it stopped.

        ``execution`` changes how the run is executed, not what it computes: dotted
        overrides of ``ppo.vector``, ``env.plant_kwargs.device`` and the ``ray`` section
        (see `execution_overrides`).
        """
        state = load_checkpoint(Path(out_dir) / CHECKPOINT_NAME)
        config = TrainConfig.from_dict(state["config"])
        if execution:
            config = config.override(**execution_overrides(execution))
        trainer = cls(config, out_dir, policy=load_policy(state),
                      optimizer_state=state["optimizer_state"], extra=state.get("extra"))
        trainer.iteration = int(state["iteration"])
        trainer.global_step = int(state["global_step"])
        trainer.curve = [dict(row) for row in state["curve"]]
        rng = state["rng"]
        version, internal, gauss = rng["python"]
        random.setstate((version, tuple(internal), gauss))
        torch.set_rng_state(rng["torch"])
        trainer.rng.bit_generator.state = rng["update"]
        trainer.generator.set_state(rng["generator"])
        trainer.variants.load_state_dict(state, str(out_dir))
        return trainer

    @staticmethod
    def initial_policy(config: TrainConfig, checkpoint: str | Path,
                       plant_meta: dict[str, Any] | None = None
                       ) -> tuple[ActorCritic, dict[str, Any] | None]:
        """Policy (and optimiser state) to start a new run from ``checkpoint`` (transfer).

        What is kept follows ``config.init``: the value head, the observation statistics,
        the log-std and the optimiser state can each be reset.
        """
        state = load_checkpoint(checkpoint)
        policy = load_policy(state)
        init = config.init
        if plant_meta is not None:
            check_policy_fits(policy, plant_meta)
        # The run's variants: a base law must be the checkpoint's; how the run explores is
        # the run's choice (the policy's function does not depend on it); a value head
        # that reads otherwise is replaced (`Variant.on_transfer`).
        run = Variants(config.variants).policy_part()
        new_head = policy.variants.transfer_to(run, str(checkpoint), init.keep_value_head)
        policy.variants = run
        if new_head or not init.keep_value_head:
            policy.reset_value_head()
        if not init.keep_obs_norm:
            policy.normalizer.reset_statistics()
        if not init.keep_log_std:
            # the run's exploration std, not the one the checkpoint's network started with
            policy.config = replace(policy.config,
                                    init_action_std=config.network.init_action_std)
            with torch.no_grad():
                policy.actor_logstd.fill_(policy.initial_log_std())
        opt = state.get("optimizer_state") if init.keep_optimizer else None
        if init.keep_optimizer and opt is None:
            raise ValueError(f"init.keep_optimizer is set, but {checkpoint} holds no optimiser "
                             "state (a pretrained policy); set keep_optimizer = false")
        if init.keep_optimizer and not init.keep_value_head:
            raise ValueError("init.keep_optimizer needs keep_value_head: the optimiser's moments "
                             "belong to the old value head")
        return policy, opt

    # -- one iteration ------------------------------------------------------------------
    def run_iteration(self) -> dict[str, float]:
        cfg = self.config.ppo
        start = time.perf_counter()
        if cfg.anneal_lr:
            frac = 1.0 - self.iteration / cfg.iterations
            for group in self.optimizer.param_groups:
                group["lr"] = frac * cfg.learning_rate
        seeds = env_seeds(self.config.seed, "rollout", self.iteration, cfg.num_envs)
        rollout = self.collector.collect(self.policy, self.num_steps, seeds, self.generator)
        t_rollout = time.perf_counter() - start
        # what PPO learns from; `rollout` keeps the task's rewards for the curve
        learn = self.variants.learning_rollout(self, rollout)
        critic_only = self.variants.critic_only(self.iteration)
        self.variants.before_advantages(self, learn)
        advantages, returns = self.gae(learn)
        advantages = self.variants.advantages(self, learn, advantages)
        stats = ppo_update(self.policy, self.optimizer, learn, advantages, returns, cfg,
                           self.rng, critic_only=critic_only)
        stats.update(self.variants.update_stats())
        if not self.variants.freezes_obs_norm(self.iteration):
            # After the update, so the stored log-probs belong to the policy that acted.
            self.policy.normalizer.update(rollout.obs[rollout.valid][:, -1])

        self.iteration += 1
        self.global_step += rollout.n_valid
        finished = ~np.isnan(rollout.episode_returns)
        ep = rollout.episode_returns[finished]
        row = {
            "iteration": self.iteration,
            "episodes": self.iteration,
            "env_steps": self.global_step,
            "mean_reward": float(ep.mean()) if ep.size else float("nan"),
            "std_reward": float(ep.std()) if ep.size else float("nan"),
            "min_reward": float(ep.min()) if ep.size else float("nan"),
            "max_reward": float(ep.max()) if ep.size else float("nan"),
            "finished": int(finished.sum()),
            "cut_fraction": float(rollout.episode_cut[finished].mean()) if ep.size else 0.0,
            "mean_length": float(rollout.episode_lengths[finished].mean()) if ep.size else 0.0,
            **{k: float(v) for k, v in stats.items()},
            "action_std": float(torch.exp(self.policy.actor_logstd.detach()).mean()),
            "learning_rate": float(self.optimizer.param_groups[0]["lr"]),
            "rollout_s": t_rollout,
            "update_s": time.perf_counter() - start - t_rollout,
        }
        self.curve.append(row)
        self.save()
        self._log_tensorboard(row)
        return row

    def gae(self, rollout: Rollout, gae_lambda: float | None = None
            ) -> tuple[torch.Tensor, torch.Tensor]:
        """`compute_gae` of ``rollout`` with the run's gamma and ``gae_lambda`` (default
        ``ppo.gae_lambda``): advantages and value targets."""
        cfg = self.config.ppo
        return compute_gae(rollout.rewards, rollout.values, rollout.terminated,
                           rollout.truncated, rollout.valid, rollout.next_value, cfg.gamma,
                           cfg.gae_lambda if gae_lambda is None else gae_lambda)

    def train(self, iterations: int | None = None, progress: bool = False,
              callback: Any = None) -> list[dict[str, float]]:
        """Run until ``iterations`` (default ``config.ppo.iterations``) have been done.

        ``callback(trainer, row)`` is called after every iteration (checkpointed by then);
        when it returns True the run stops there, e.g. once a held-out score reaches a
        target (``benchmarks/time_to_controller.py``).
        """
        target = self.config.ppo.iterations if iterations is None else int(iterations)
        from gustctrl.progress import progress_bar as tqdm

        with tqdm(total=target, initial=self.iteration, disable=not progress,
                  desc=self.config.name, unit="it") as bar:
            while self.iteration < target:
                row = self.run_iteration()
                bar.set_postfix(reward=f"{row['mean_reward']:.2f}",
                                cut=f"{row['cut_fraction']:.2f}", refresh=False)
                bar.update()
                if callback is not None and callback(self, row) is True:
                    break
        return self.curve

    # -- persistence -------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "gustctrl_version": __version__,
            "config": self.config.to_dict(),
            "iteration": self.iteration,
            "global_step": self.global_step,
            "policy_spec": self.policy.spec(),
            "policy_state": self.policy.state_dict(),
            "optimizer_state": self.optimizer.state_dict(),
            "plant_meta": self.plant_meta,
            "rng": {
                "python": random.getstate(),
                "torch": torch.get_rng_state(),
                "update": self.rng.bit_generator.state,
                "generator": self.generator.get_state(),
                "env_seed_base": self.config.seed,
            },
            "curve": self.curve,
            "extra": self.extra,
            **self.variants.state_dict(),
        }

    def save(self) -> None:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        state = self.state()
        save_checkpoint(self.out_dir / CHECKPOINT_NAME, state)
        policies = self.out_dir / "policies"
        save_checkpoint(policies / f"iter_{self.iteration:05d}.pt", policy_state(
            self.policy, self.plant_meta, self.config, iteration=self.iteration))
        for old in sorted(policies.glob("iter_*.pt"))[: -self.keep_policies]:
            number = old.stem.removeprefix("iter_")
            if not (number.isdigit() and int(number) % self.milestone_every == 0):
                old.unlink()
        curves.write_curve_csv(self.out_dir / CURVE_NAME, self.curve)
        (self.out_dir / "config.json").write_text(self.config.to_json())

    def plot(self, path: str | Path | None = None) -> Path:
        path = Path(path or self.out_dir / "learning_curve.png")
        return curves.plot_learning_curves({self.config.name: [self.out_dir / CURVE_NAME]}, path)

    def close(self) -> None:
        self.collector.close()
        if self._writer is not None:
            self._writer.close()

    def _log_tensorboard(self, row: dict[str, float]) -> None:
        if not self.config.tensorboard:
            return
        if self._writer is None:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:
                self.config = replace(self.config, tensorboard=False)
                return
            self._writer = SummaryWriter(str(self.out_dir / "tensorboard"))
        for key, value in row.items():
            if isinstance(value, float) and math.isfinite(value):
                self._writer.add_scalar(f"train/{key}", value, int(row["iteration"]))


#: Dotted config keys, besides the ``ray`` section, that say how a run executes.
EXECUTION_KEYS = ("ppo.vector", "env.plant_kwargs.device")


def execution_overrides(changes: dict[str, Any]) -> dict[str, Any]:
    """``changes`` if it names only execution settings (`EXECUTION_KEYS`, ``ray.*``).

    Those decide where the rollouts run, not what they compute, so a run may be resumed
    under other ones; anything else would make it another run.
    """
    bad = [k for k in changes if k not in EXECUTION_KEYS and not k.startswith("ray.")]
    if bad:
        raise ValueError(f"only {', '.join(EXECUTION_KEYS)} and ray.* may change when a run "
                         f"is resumed, not {sorted(bad)}")
    return dict(changes)


def policy_state(policy: ActorCritic, plant_meta: dict[str, Any], config: TrainConfig | None,
                 **extra: Any) -> dict[str, Any]:
    """A policy-only checkpoint (what `PolicyController` and the exporter need)."""
    return {
        "format": FORMAT, "gustctrl_version": __version__,
        "policy_spec": policy.spec(), "policy_state": policy.state_dict(),
        "plant_meta": dict(plant_meta),
        "config": None if config is None else config.to_dict(), **extra,
    }


def check_policy_fits(policy: ActorCritic, plant_meta: dict[str, Any]) -> None:
    """Refuse a policy whose input shape or action limits differ from the environment's."""
    want = (plant_meta["window"], plant_meta["observation_size"])
    if (policy.window, policy.obs_size) != want:
        raise ValueError(f"the policy reads windows of shape {(policy.window, policy.obs_size)}, "
                         f"the environment produces {want}")
    limits = [policy.action_low, policy.action_high]
    if not np.allclose(limits, plant_meta["action_limits"]):
        raise ValueError(f"the policy's action limits {limits} differ from the plant's "
                         f"{plant_meta['action_limits']}")
    policy.variants.check_fits(policy, plant_meta)

