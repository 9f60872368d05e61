"""Expert pretraining (paper eq. pretraining): imitate a classical controller, then run PPO.

1. `collect_expert_data` runs an expert controller (any object with ``reset()`` and
   ``__call__(measurement) -> alpha_ddot``, e.g. ``controller_from_spec("p:kp=80")``)
   in the training environment and records, at every step, the observation window the
   policy would have seen and the action the expert took, in the policy's normalised
   action space and saturated as the plant applies it.
2. `pretrain_policy` sets the policy's observation statistics from the expert data, fits
   the policy mean to the expert actions by mean-squared error, and then (optionally)
   the value head alone to the expert's discounted returns, so the imitation is not
   disturbed by the value fit through a shared encoder.
3. `evaluate_policy` and `evaluate_controller` run the deterministic policy and the
   expert on the same gusts, so the report says how much of the expert's reward the
   imitation keeps.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

from gustctrl.env import GustLiftEnv
from gustctrl.plant.base import Measurement
from gustctrl.rl.config import PretrainConfig
from gustctrl.rl.networks import ActorCritic

__all__ = [
    "ExpertData",
    "PretrainReport",
    "collect_expert_data",
    "evaluate_controller",
    "evaluate_policy",
    "make_expert",
    "pretrain_policy",
    "run_episode",
]


def make_expert(spec: str | dict[str, Any]) -> Any:
    """A controller from a spec (``"p:kp=80"``) through `gustctrl.controllers`."""
    from gustctrl.controllers import controller_from_spec

    return controller_from_spec(spec)


@dataclass
class ExpertData:
    """Expert transitions: windows ``(M, N, F)``, actions ``(M, 1)`` in [-1, 1], returns ``(M,)``.

    The returns are discounted rewards-to-go within each episode (not bootstrapped at the
    time limit).
    """

    obs: np.ndarray
    actions: np.ndarray
    returns: np.ndarray
    episode_rewards: np.ndarray
    episode_cut: np.ndarray

    def __len__(self) -> int:
        return len(self.actions)


@dataclass
class PretrainReport:
    """What pretraining achieved (``*_mse`` in normalised action units, rmse in physical)."""

    samples: int
    epochs: int
    imitation_mse: float
    imitation_rmse_physical: float
    value_mse: float | None
    expert_mean_reward: float
    policy_mean_reward: float | None = None
    reward_ratio: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def run_episode(env: GustLiftEnv, act: Callable[[np.ndarray, Measurement], float],
                seed: int | None = None, gusts: Any = None) -> dict[str, Any]:
    """One episode where ``act(window, measurement)`` returns the normalised action."""
    obs, _ = env.reset(seed=seed, options=None if gusts is None else {"gusts": gusts})
    windows, actions, rewards = [], [], []
    done, cut = False, False
    while not done:
        a = float(act(obs, env.measurement))
        windows.append(obs)
        actions.append(a)
        obs, r, cut, truncated, _ = env.step(np.array([a], dtype=np.float32))
        rewards.append(r)
        done = cut or truncated
    return {"obs": np.stack(windows), "actions": np.array(actions),
            "rewards": np.array(rewards), "cut": bool(cut)}


def _expert_act(env: GustLiftEnv, expert: Any) -> Callable[[np.ndarray, Measurement], float]:
    def act(_: np.ndarray, m: Measurement) -> float:
        return float(np.clip(env.to_normalised(expert(m)), -1.0, 1.0))

    return act


def _policy_act(policy: ActorCritic) -> Callable[[np.ndarray, Measurement], float]:
    @torch.no_grad()
    def act(window: np.ndarray, _: Measurement) -> float:
        return float(torch.clamp(policy.action_mean(torch.as_tensor(window)[None]), -1, 1))

    return act


def _discounted(rewards: np.ndarray, gamma: float) -> np.ndarray:
    out = np.zeros_like(rewards)
    acc = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        acc = rewards[t] + gamma * acc
        out[t] = acc
    return out


def collect_expert_data(env: GustLiftEnv, expert: Any, seeds: list[int],
                        gamma: float = 0.99, progress: bool = False) -> ExpertData:
    """Run ``expert`` for one episode per seed; record windows, actions and returns.

    ``progress`` shows a tqdm bar over the episodes.
    """
    from tqdm.auto import tqdm

    check = getattr(expert, "bind", None) or getattr(expert, "check_plant", None)
    if check is not None:
        check(env.plant)
    act = _expert_act(env, expert)
    episodes = []
    for seed in tqdm(seeds, desc="expert episodes", disable=not progress, leave=False):
        expert.reset()
        episodes.append(run_episode(env, act, seed))
    return ExpertData(
        obs=np.concatenate([e["obs"] for e in episodes]).astype(np.float32),
        actions=np.concatenate([e["actions"] for e in episodes])[:, None].astype(np.float32),
        returns=np.concatenate([_discounted(e["rewards"], gamma) for e in episodes]).astype(
            np.float32),
        episode_rewards=np.array([e["rewards"].sum() for e in episodes]),
        episode_cut=np.array([e["cut"] for e in episodes]),
    )


def _fit(params: list[torch.nn.Parameter], loss_fn: Callable[[torch.Tensor], torch.Tensor],
         n: int, cfg: PretrainConfig, rng: np.random.Generator, bar: Any = None) -> None:
    opt = torch.optim.Adam(params, lr=cfg.learning_rate, eps=1e-5)
    n_batches = max(1, int(np.ceil(n / cfg.batch_size)))
    # Cosine decay to zero: the closed loop is sensitive to small gain errors, and the
    # last epochs at a small step size are what bring the imitation error down.
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs * n_batches)
    for _ in range(cfg.epochs):
        for idx in np.array_split(rng.permutation(n), n_batches):
            loss = loss_fn(torch.as_tensor(idx))
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
        if bar is not None:
            bar.update(1)


def pretrain_policy(policy: ActorCritic, data: ExpertData, cfg: PretrainConfig,
                    seed: int = 0, progress: bool = False) -> PretrainReport:
    """Fit ``policy`` to the expert data in place (see the module docstring).

    ``progress`` shows a tqdm bar over the epochs (of the action fit, then the value fit).
    """
    from tqdm.auto import tqdm

    if len(data) == 0:
        raise ValueError("pretraining needs at least one expert transition")
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    obs = torch.as_tensor(data.obs)
    target_a = torch.as_tensor(data.actions)
    target_v = torch.as_tensor(data.returns)
    policy.train()
    policy.normalizer.reset_statistics()
    policy.normalizer.update(obs[:, -1])

    actor_params = [p for n, p in policy.named_parameters()
                    if not n.startswith(("critic.", "critic_encoder.", "actor_logstd"))]
    bar = tqdm(total=cfg.epochs * (2 if cfg.fit_value else 1), desc="pretrain epochs",
               disable=not progress, leave=False)
    _fit(actor_params, lambda i: ((policy.action_mean(obs[i]) - target_a[i]) ** 2).mean(),
         len(data), cfg, rng, bar)
    value_mse = None
    if cfg.fit_value:
        with torch.no_grad():
            # Start the output at the mean return: the returns are O(10-100), far from the
            # initial output O(1), and Adam's steps of O(lr) would take long to get there.
            policy.critic[-1].bias.fill_(float(target_v.mean()))
        critic_params = [p for n, p in policy.named_parameters()
                         if n.startswith(("critic.", "critic_encoder."))]
        _fit(critic_params, lambda i: ((policy.get_value(obs[i]) - target_v[i]) ** 2).mean(),
             len(data), cfg, rng, bar)
    bar.close()
    with torch.no_grad():
        mse = float(((torch.clamp(policy.action_mean(obs), -1, 1) - target_a) ** 2).mean())
        if cfg.fit_value:
            value_mse = float(((policy.get_value(obs) - target_v) ** 2).mean())
    half = 0.5 * (policy.action_high - policy.action_low)
    return PretrainReport(
        samples=len(data), epochs=cfg.epochs, imitation_mse=mse,
        imitation_rmse_physical=float(np.sqrt(mse) * half), value_mse=value_mse,
        expert_mean_reward=float(data.episode_rewards.mean()),
    )


def evaluate_policy(policy: ActorCritic, env: GustLiftEnv, seeds: list[int]) -> np.ndarray:
    """Episode rewards of the deterministic (mean, clipped) policy, one episode per seed."""
    act = _policy_act(policy)
    return np.array([run_episode(env, act, s)["rewards"].sum() for s in seeds])


def evaluate_controller(controller: Any, env: GustLiftEnv, seeds: list[int]) -> np.ndarray:
    """Episode rewards of a classical controller on the same episodes as `evaluate_policy`."""
    act = _expert_act(env, controller)
    out = []
    for s in seeds:
        controller.reset()
        out.append(run_episode(env, act, s)["rewards"].sum())
    return np.array(out)
