"""PPO rollouts on Ray actors: the same `Rollout` as a local vector env, from a cluster.

``ppo.vector = "ray"`` (or ``gustctrl train CONFIG --ray ADDRESS``) makes the `Trainer`
collect its rollouts with a `RayRolloutCollector`. The ``num_envs`` environments are
split into contiguous blocks of env indices (`RayConfig.blocks`), one block per actor;
each actor (`RolloutWorker`) builds its environments once with
``make_vector_env(env, n, ray.vector)`` and keeps them. Every iteration the learner

1. puts the policy's state dict (weights and observation statistics, which live in the
   policy as buffers) into the object store once, and draws the iteration's action noise
   exactly as a local rollout would (`gustctrl.rl.rollout.draw_noise`);
2. sends each actor that state, the reset seeds of its env indices and its env columns of
   the noise; the actor runs `collect_rollout` and returns its segment as numpy arrays;
3. joins the segments along the env axis, in env order.

The update, the observation statistics and the checkpoints stay with the learner, so a Ray
run computes what the local run computes from the same seeds: the gusts of env e are
seeded by (seed, iteration, e) wherever e runs, and the action noise of env e is the e-th
column of the learner's draws. The one difference is float rounding in the policy's
batched inference, which may depend on the batch size (an actor evaluates its block, the
local run all envs at once); see docs/cluster.md.

Faults: a segment whose actor dies (its process killed, its node lost) or, with
``ray.timeout_s``, takes too long, is collected again, with the same inputs, by a new
actor in the same slot, at most ``ray.max_retries`` times per iteration. Beyond that the
iteration fails with a `RolloutError`: the run stops at its last checkpoint instead of
training on a short batch, and ``--resume`` continues it.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import fields
from typing import Any

import numpy as np
import torch

from gustctrl.cluster import connect, require_ray
from gustctrl.rl.config import EnvConfig, RayConfig
from gustctrl.rl.networks import ActorCritic
from gustctrl.rl.rollout import Rollout, collect_rollout, draw_noise, make_vector_env

__all__ = ["RayRolloutCollector", "RolloutError", "RolloutWorker", "join_segments"]

log = logging.getLogger(__name__)


class RolloutError(RuntimeError):
    """A rollout segment could not be collected (its actors kept dying)."""


def _segment(rollout: Rollout) -> dict[str, np.ndarray]:
    """A rollout as plain numpy arrays (what crosses the object store cheaply)."""
    out = {}
    for f in fields(Rollout):
        value = getattr(rollout, f.name)
        out[f.name] = value.numpy() if isinstance(value, torch.Tensor) else np.asarray(value)
    return out


def join_segments(segments: list[dict[str, np.ndarray]]) -> Rollout:
    """The rollout of all envs from per-block segments given in env order.

    Step-major arrays ``(num_steps, n, ...)`` join along axis 1; per-env ones
    (``next_value``, the first-episode statistics) along axis 0.
    """
    parts = {}
    for f in fields(Rollout):
        arrays = [s[f.name] for s in segments]
        axis = 0 if f.name == "next_value" or f.name.startswith("episode_") else 1
        joined = np.concatenate(arrays, axis=axis)  # a fresh, writable array
        parts[f.name] = joined if f.name.startswith("episode_") else torch.from_numpy(joined)
    return Rollout(**parts)


class RolloutWorker:
    """The body of one rollout actor: a block of environments and a policy to run on them.

    A plain class, so that it can be tested without Ray; `RayRolloutCollector` runs it as
    an actor (``ray.remote(RolloutWorker)``).

    Parameters
    ----------
    env_config : EnvConfig
        The run's environment.
    num_envs : int
        Size of this actor's block.
    vector : str or None
        Vector-env mode its environments are built with (`make_vector_env`; None: the
        batched plant on IBPM, sync otherwise).
    torch_threads : int
        Threads of the policy's inference (the learner's ``torch_threads``).
    """

    def __init__(self, env_config: EnvConfig, num_envs: int, vector: str | None = None,
                 torch_threads: int = 1) -> None:
        torch.set_num_threads(torch_threads)
        self.envs = make_vector_env(env_config, num_envs, vector)
        self.policy: ActorCritic | None = None
        self._spec: dict[str, Any] | None = None

    def pid(self) -> int:
        """The process id (for fault tests and diagnostics)."""
        return os.getpid()

    def env_attr(self, name: str) -> list[Any]:
        """Attribute ``name`` of every environment of the block, in env order."""
        return list(self.envs.get_attr(name))

    def load(self, spec: dict[str, Any], state: dict[str, torch.Tensor]) -> None:
        """Take the learner's policy: built once per spec, its state loaded every time."""
        if self.policy is None or spec != self._spec:
            self.policy, self._spec = ActorCritic.from_spec(spec), spec
        self.policy.load_state_dict(state)

    def collect(self, spec: dict[str, Any], state: dict[str, torch.Tensor], num_steps: int,
                seeds: list[int], noise: np.ndarray) -> dict[str, np.ndarray]:
        """Run the policy ``(spec, state)`` on the block with ``seeds`` and ``noise``."""
        self.load(spec, state)
        rollout = collect_rollout(self.envs, self.policy, num_steps, seeds,
                                  noise=torch.from_numpy(np.array(noise)))
        return _segment(rollout)

    def close(self) -> None:
        self.envs.close()


class RayRolloutCollector:
    """Collects PPO rollouts on Ray actors, one per block of env indices.

    The interface is `gustctrl.rl.rollout.LocalCollector`'s: `env_attr`, `collect`, `close`.

    Parameters
    ----------
    env_config : EnvConfig
        The run's environment.
    num_envs : int
        All environments, split by ``ray_config.blocks``.
    ray_config : RayConfig
        Actors, their resources, the address, retries and timeout.
    torch_threads : int
        Threads of each actor's policy inference.
    """

    def __init__(self, env_config: EnvConfig, num_envs: int, ray_config: RayConfig,
                 torch_threads: int = 1) -> None:
        ray = require_ray("ppo.vector = 'ray'")
        connect(ray_config.address, option="ray.address")
        self.config = ray_config
        self.blocks = ray_config.blocks(num_envs)
        self.num_envs = num_envs
        # Restarts are done here, not by Ray (max_restarts = 0): the collector knows which
        # segment a dead actor owed and sends it to the new one with the same inputs.
        self._actor_cls = ray.remote(RolloutWorker).options(
            num_cpus=ray_config.num_cpus, num_gpus=ray_config.num_gpus, max_restarts=0)
        self._args = (env_config, ray_config.vector, torch_threads)
        self.restarts = 0
        self.actors = [self._start(block) for block in self.blocks]
        self._wait_started(self.actors)

    def _start(self, block: range) -> Any:
        env_config, vector, threads = self._args
        return self._actor_cls.remote(env_config, len(block), vector, threads)

    def _wait_started(self, actors: list[Any]) -> None:
        """Wait until ``actors`` have built their envs; an error if the cluster cannot host them.

        An actor that finds no free resources waits for them without end, so this wait has
        a limit (``ray.start_timeout_s``); a broken environment fails here, too.
        """
        import ray
        from ray.exceptions import GetTimeoutError

        timeout = self.config.start_timeout_s
        try:
            ray.get([a.pid.remote() for a in actors], timeout=timeout)
        except GetTimeoutError:
            for actor in actors:
                ray.kill(actor, no_restart=True)
            free = ray.available_resources()
            raise RolloutError(
                f"could not start {len(actors)} rollout actor(s) with ray.num_cpus = "
                f"{self.config.num_cpus} and ray.num_gpus = {self.config.num_gpus} each within "
                f"ray.start_timeout_s = {timeout} s (free now: {free.get('CPU', 0)} CPUs, "
                f"{free.get('GPU', 0)} GPUs)") from None

    def env_attr(self, name: str) -> list[Any]:
        """Attribute ``name`` of every environment, in env order."""
        import ray

        per_actor = ray.get([a.env_attr.remote(name) for a in self.actors])
        return [value for values in per_actor for value in values]

    def pids(self) -> list[int]:
        """Process ids of the actors, by slot."""
        import ray

        return ray.get([a.pid.remote() for a in self.actors])

    def _submit(self, slot: int, spec: dict[str, Any], state: Any, num_steps: int,
                seeds: list[int], noise: np.ndarray) -> Any:
        block = self.blocks[slot]
        return self.actors[slot].collect.remote(
            spec, state, num_steps, seeds[block.start:block.stop],
            noise[:, block.start:block.stop])

    def _replace(self, slot: int, reason: str) -> None:
        import ray

        block = self.blocks[slot]
        log.warning("rollout actor %d (envs %d-%d) lost: %s; starting a new one", slot,
                    block.start, block.stop - 1, reason)
        try:
            ray.kill(self.actors[slot], no_restart=True)
        except Exception:  # already gone: nothing to stop
            pass
        self.actors[slot] = self._start(block)
        self.restarts += 1
        self._wait_started([self.actors[slot]])

    def collect(self, policy: ActorCritic, num_steps: int, seeds: list[int],
                generator: torch.Generator | None = None) -> Rollout:
        """The rollout of all envs, as `collect_rollout` on one vector env would give it."""
        import ray
        from ray.exceptions import RayActorError

        if len(seeds) != self.num_envs:
            raise ValueError(f"{len(seeds)} seeds for {self.num_envs} environments")
        noise = draw_noise(generator, num_steps, self.num_envs).numpy()
        # One copy of the weights in the object store for all actors (the broadcast).
        state = ray.put({k: v.detach().cpu() for k, v in policy.state_dict().items()})
        spec = policy.spec()
        args = (spec, state, num_steps, seeds, noise)
        timeout = self.config.timeout_s
        pending = {self._submit(slot, *args): slot for slot in range(len(self.blocks))}
        started = dict.fromkeys(pending.values(), time.monotonic())
        failures = dict.fromkeys(started, 0)
        segments: dict[int, dict[str, np.ndarray]] = {}
        while pending:
            wait = None
            if timeout is not None:
                wait = max(0.0, min(started[s] for s in pending.values()) + timeout
                           - time.monotonic())
            done, _ = ray.wait(list(pending), num_returns=1, timeout=wait)
            lost: list[tuple[int, str]] = []
            for ref in done:
                slot = pending.pop(ref)
                try:
                    segments[slot] = ray.get(ref)
                except RayActorError as exc:
                    lost.append((slot, f"{type(exc).__name__}: {str(exc).splitlines()[0]}"))
            if not done and timeout is not None:
                now = time.monotonic()
                for ref, slot in list(pending.items()):
                    if now - started[slot] >= timeout:
                        pending.pop(ref)
                        lost.append((slot, f"no segment within ray.timeout_s = {timeout} s"))
            for slot, reason in lost:
                failures[slot] += 1
                if failures[slot] > self.config.max_retries:
                    block = self.blocks[slot]
                    raise RolloutError(
                        f"rollout segment of envs {block.start}-{block.stop - 1} failed "
                        f"{failures[slot]} times (ray.max_retries = {self.config.max_retries});"
                        f" last: {reason}")
                self._replace(slot, reason)
                pending[self._submit(slot, *args)] = slot
                started[slot] = time.monotonic()
        return join_segments([segments[slot] for slot in range(len(self.blocks))])

    def close(self) -> None:
        """Stop the actors (Ray itself stays up for whoever initialised it)."""
        import ray

        for actor in self.actors:
            try:
                ray.kill(actor, no_restart=True)
            except Exception:  # already gone
                pass
        self.actors = []
