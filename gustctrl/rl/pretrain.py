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
4. `collect_dagger_data` (DAgger, Ross et al. 2011; ``pretrain.dagger_rounds``) lets the
   fitted policy drive while the expert, fed every measurement of that trajectory, labels
   each step with what it would have done. A closed loop drifts from the expert's states
   as soon as the imitation is imperfect, and a stateful expert (a PID's integral) is most
   sensitive to that; these labels teach the policy the way back from where it drifts.

Each function takes a `GustLiftEnv` (one episode after another) or a
`gustctrl.envs.vector.GustLiftVectorEnv` (``num_envs`` episodes at a time on one batched
plant, each with its own copy of a stateful expert); both run through one episode loop
(`_vector_episodes`), a single environment as a vector of one
(`gustctrl.envs.vector.as_vector_env`). Sub-environment i of the vector sees
what a single environment seeded alike sees, so both give the same episodes, to the
round-off of the batched solver.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from gustctrl.envs.single import GustLiftEnv
from gustctrl.envs.vector import GustLiftVectorEnv, as_vector_env
from gustctrl.plant.base import Measurement
from gustctrl.rl.config import PretrainConfig
from gustctrl.rl.networks import ActorCritic

__all__ = [
    "ExpertData",
    "PretrainReport",
    "collect_dagger_data",
    "collect_expert_data",
    "evaluate_controller",
    "evaluate_policy",
    "make_expert",
    "pretrain_policy",
    "run_episode",
    "run_episodes",
]

#: An actor: ``act(window, measurement)`` returns the normalised action to apply, or a pair
#: (action to apply, action to record as the label) when another controller labels the step.
Act = Callable[[np.ndarray, Measurement], "float | tuple[float, float]"]


def make_expert(spec: str | dict[str, Any]) -> Any:
    """A controller from a spec (``"p:kp=80"``) through `gustctrl.controllers`."""
    from gustctrl.controllers import controller_from_spec

    return controller_from_spec(spec)


@dataclass
class ExpertData:
    """Expert transitions: windows ``(M, N, F)``, actions ``(M, 1)`` in [-1, 1], returns
    ``(M,)`` and the environment's critic states ``(M, CRITIC_STATE_SIZE)``.

    The returns are discounted rewards-to-go within each episode (not bootstrapped at the
    time limit).
    """

    obs: np.ndarray
    actions: np.ndarray
    returns: np.ndarray
    episode_rewards: np.ndarray
    episode_cut: np.ndarray
    critic_states: np.ndarray

    def __len__(self) -> int:
        return len(self.actions)

    def concat(self, other: ExpertData) -> ExpertData:
        """These transitions followed by ``other``'s."""
        return ExpertData(*(np.concatenate([getattr(self, f.name), getattr(other, f.name)])
                            for f in fields(self)))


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
    dagger_rounds: int = 0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _drive_and_label(out: float | tuple[float, float]) -> tuple[float, float]:
    return (float(out[0]), float(out[1])) if isinstance(out, tuple) else (float(out),
                                                                          float(out))


def run_episode(env: GustLiftEnv | GustLiftVectorEnv, act: Act, seed: int | None = None,
                gusts: Any = None) -> dict[str, Any]:
    """One episode where ``act(window, measurement)`` returns the normalised action (or
    the pair applied, recorded; see `Act`), with the gusts of ``seed`` or ``gusts``."""
    return _vector_episodes(as_vector_env(env), lambda: act, [seed], [gusts])[0]


def run_episodes(env: GustLiftEnv | GustLiftVectorEnv, make_act: Callable[[], Act],
                 seeds: Sequence[int], progress: bool = False,
                 desc: str = "episodes") -> list[dict[str, Any]]:
    """One episode per seed, each acted on by a fresh ``make_act()`` (see `run_episode`),
    ``num_envs`` at a time (a single environment is a vector of one,
    `gustctrl.envs.vector.as_vector_env`). ``progress`` shows a tqdm bar."""
    from gustctrl.progress import progress_bar as tqdm

    vec = as_vector_env(env)
    out: list[dict[str, Any]] = []
    with tqdm(total=len(seeds), desc=desc, disable=not progress, leave=False) as bar:
        n = vec.num_envs
        for start in range(0, len(seeds), n):
            chunk = [int(s) for s in seeds[start:start + n]]
            out.extend(_vector_episodes(vec, make_act, chunk))
            bar.update(len(chunk))
    return out


def _vector_episodes(env: gym.vector.VectorEnv, make_act: Callable[[], Act],
                     seeds: list[int | None], gusts: list[Any] | None = None
                     ) -> list[dict[str, Any]]:
    """The episodes of ``seeds`` (at most ``num_envs``; their gusts, or ``gusts`` where
    given) side by side on the vector: the episode loop of pretraining."""
    n, k = env.num_envs, len(seeds)
    # A batch steps all its plates: the slots past the chunk run too, on seeds of their
    # own, and what they do is dropped.
    pad = [None if None in seeds else max(seeds) + 1 + i for i in range(n - k)]
    options = None if gusts is None else {"gusts": list(gusts) + [None] * (n - k)}
    obs, info = env.reset(seed=seeds + pad, options=options)
    acts = [make_act() for _ in range(k)]
    rec: list[dict[str, Any]] = [{"obs": [], "actions": [], "rewards": [], "cut": False,
                                  "critic_states": []} for _ in range(k)]
    running = np.ones(k, dtype=bool)
    while running.any():
        measurements = env.measurements
        a = np.zeros(n, dtype=np.float32)
        for i in np.flatnonzero(running):
            a[i], label = _drive_and_label(acts[i](obs[i], measurements[i]))
            rec[i]["obs"].append(obs[i])
            rec[i]["actions"].append(label)
            rec[i]["critic_states"].append(info["critic_state"][i].copy())
        obs, r, terminated, truncated, info = env.step(a[:, None])
        for i in np.flatnonzero(running):
            rec[i]["rewards"].append(r[i])
            if terminated[i] or truncated[i]:
                running[i] = False
                rec[i]["cut"] = bool(terminated[i])
    return [{"obs": np.stack(e["obs"]), "actions": np.array(e["actions"]),
             "rewards": np.array(e["rewards"]), "cut": e["cut"],
             "critic_states": np.stack(e["critic_states"])} for e in rec]


def _expert_acts(env: GustLiftEnv | GustLiftVectorEnv, expert: Any) -> Callable[[], Act]:
    """A factory of expert actors: each gets its own reset copy of ``expert`` (checked
    against the plant first), so concurrent episodes do not share controller state."""
    check = getattr(expert, "bind", None) or getattr(expert, "check_plant", None)
    if check is not None:
        check(as_vector_env(env).plants)

    def make() -> Act:
        own = copy.deepcopy(expert)
        own.reset()

        def act(_: np.ndarray, m: Measurement) -> float:
            return float(np.clip(env.to_normalised(own(m)), -1.0, 1.0))

        return act

    return make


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


def collect_expert_data(env: GustLiftEnv | GustLiftVectorEnv, expert: Any, seeds: list[int],
                        gamma: float = 0.99, progress: bool = False) -> ExpertData:
    """Run ``expert`` for one episode per seed; record windows, actions and returns.

    ``progress`` shows a tqdm bar over the episodes.
    """
    episodes = run_episodes(env, _expert_acts(env, expert), seeds, progress,
                            desc="expert episodes")
    return _as_data(episodes, gamma)


def collect_dagger_data(env: GustLiftEnv | GustLiftVectorEnv, expert: Any,
                        policy: ActorCritic, seeds: list[int], gamma: float = 0.99,
                        progress: bool = False) -> ExpertData:
    """One episode per seed driven by the deterministic ``policy``, each step labelled
    with the action of ``expert`` (a fresh copy per episode, fed every measurement of the
    episode, so a stateful expert's state follows the trajectory the policy drives).

    The returns and episode rewards are the policy's.
    """
    experts, drive = _expert_acts(env, expert), _policy_act(policy)

    def make() -> Act:
        label = experts()

        def act(window: np.ndarray, m: Measurement) -> tuple[float, float]:
            return drive(window, m), label(window, m)

        return act

    return _as_data(run_episodes(env, make, seeds, progress, desc="DAgger episodes"), gamma)


def _as_data(episodes: list[dict[str, Any]], gamma: float) -> ExpertData:
    return ExpertData(
        obs=np.concatenate([e["obs"] for e in episodes]).astype(np.float32),
        actions=np.concatenate([e["actions"] for e in episodes])[:, None].astype(np.float32),
        returns=np.concatenate([_discounted(e["rewards"], gamma) for e in episodes]).astype(
            np.float32),
        episode_rewards=np.array([e["rewards"].sum() for e in episodes]),
        episode_cut=np.array([e["cut"] for e in episodes]),
        critic_states=np.concatenate([e["critic_states"] for e in episodes]).astype(np.float32),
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


def _imitation_loss(mean: torch.Tensor, target: torch.Tensor, kind: str) -> torch.Tensor:
    """Mean squared imitation error (`gustctrl.rl.config.PretrainConfig.loss`); the
    targets are normalised and saturated, so exactly +-1 where the expert is at a limit."""
    if kind == "saturation":
        # at a limit, only a mean short of it is an error; past it the plant clips anyway
        mean = torch.where(target >= 1.0, torch.clamp(mean, max=1.0),
                           torch.where(target <= -1.0, torch.clamp(mean, min=-1.0), mean))
    return ((mean - target) ** 2).mean()


def _rows(x: torch.Tensor | None, i: torch.Tensor) -> torch.Tensor | None:
    return None if x is None else x[i]


def pretrain_policy(policy: ActorCritic, data: ExpertData, cfg: PretrainConfig,
                    seed: int = 0, progress: bool = False) -> PretrainReport:
    """Fit ``policy`` to the expert data in place (see the module docstring).

    ``progress`` shows a tqdm bar over the epochs (of the action fit, then the value fit).
    """
    from gustctrl.progress import progress_bar as tqdm

    if len(data) == 0:
        raise ValueError("pretraining needs at least one expert transition")
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    obs = torch.as_tensor(data.obs)
    # The expert's actions carry no exploration noise (offset None).
    states = policy.critic_input(torch.as_tensor(data.critic_states), None)
    target_a = torch.as_tensor(data.actions)
    target_v = torch.as_tensor(data.returns)
    policy.train()
    policy.normalizer.reset_statistics()
    policy.normalizer.update(obs[:, -1])

    critic = {id(p) for p in policy.critic_parameters()}
    actor_params = [p for n, p in policy.named_parameters()
                    if id(p) not in critic and n != "actor_logstd"]
    bar = tqdm(total=cfg.epochs * (2 if cfg.fit_value else 1), desc="pretrain epochs",
               disable=not progress, leave=False)
    _fit(actor_params, lambda i: _imitation_loss(policy.action_mean(obs[i]), target_a[i],
                                                  cfg.loss),
         len(data), cfg, rng, bar)
    value_mse = None
    if cfg.fit_value:
        with torch.no_grad():
            # Start the output at the mean return: the returns are O(10-100), far from the
            # initial output O(1), and Adam's steps of O(lr) would take long to get there.
            policy.critic[-1].bias.fill_(float(target_v.mean()))
        _fit(policy.critic_parameters(),
             lambda i: ((policy.get_value(obs[i], _rows(states, i)) - target_v[i]) ** 2).mean(),
             len(data), cfg, rng, bar)
    bar.close()
    with torch.no_grad():
        mse = float(((torch.clamp(policy.action_mean(obs), -1, 1) - target_a) ** 2).mean())
        if cfg.fit_value:
            value_mse = float(((policy.get_value(obs, states) - target_v) ** 2).mean())
    half = 0.5 * (policy.action_high - policy.action_low)
    return PretrainReport(
        samples=len(data), epochs=cfg.epochs, imitation_mse=mse,
        imitation_rmse_physical=float(np.sqrt(mse) * half), value_mse=value_mse,
        expert_mean_reward=float(data.episode_rewards.mean()),
    )


def evaluate_policy(policy: ActorCritic, env: GustLiftEnv | GustLiftVectorEnv,
                    seeds: list[int], progress: bool = False) -> np.ndarray:
    """Episode rewards of the deterministic (mean, clipped) policy, one episode per seed."""
    act = _policy_act(policy)
    episodes = run_episodes(env, lambda: act, seeds, progress, desc="policy episodes")
    return np.array([e["rewards"].sum() for e in episodes])


def evaluate_controller(controller: Any, env: GustLiftEnv | GustLiftVectorEnv,
                        seeds: list[int], progress: bool = False) -> np.ndarray:
    """Episode rewards of a classical controller on the same episodes as `evaluate_policy`."""
    episodes = run_episodes(env, _expert_acts(env, controller), seeds, progress,
                            desc="expert episodes")
    return np.array([e["rewards"].sum() for e in episodes])
