"""Model-based refinement of a residual policy (beyond the paper): analytic reward
gradients through the plant's own closed-loop trajectories, corrected to first order by
the fitted linear model's sensitivity.

Why: on the quarter-chord plate PPO's exploration noise on alpha_ddot goes through the
PID loop into the lift, so PPO improves the noisy controller, not the deterministic one,
and a learned correction to a tuned PID stays below the PID (docs/training.md). Evolution
strategies explore in parameter space instead but, over the output layer only, found no
correction on three gusts. What does work for an open-loop action sequence is iterative
learning control: the fitted linear model predicts the gust response poorly but the
*sensitivity* of the measurements to the actions well, so "IBPM data plus the model's
response to a change of the actions" is an accurate local model. This module does the
same for a causal feedback policy.

One round, read top to bottom in `Refiner.run_round`:

1. Run the current policy deterministically on ``refine.cases_per_round`` fresh
   training-split gust cases (``train@<case_seed + round>:<family>-N``, never an
   evaluation case) on the run's plant, and the base law (the residual variant's P or
   PID, the policy with a zero correction) on the same cases, in one batched plant: the
   paired difference is the policy's real gain on cases it has not learnt from.
2. The surrogate of each case is its trajectory plus the linear response to a change of
   the actions, ``y(a) = y_data + H (a - a_data)`` (`surrogate_return`): ``H`` is the
   lower-triangular Toeplitz matrix of the fitted model's Markov parameters from the
   applied pitch acceleration to every entry of the observation vector
   (`observation_sensitivity`; the pressure jumps, the lift, alpha, alpha_dot, and the
   applied action itself). It is exact at the data's actions and first-order accurate
   near them; on the fitted linear plant itself it is exact everywhere.
   With ``refine.replay_rounds`` > 1 the surrogate also holds the episodes of the
   previous rounds (their data and their actions, exact there as well): the policy moves
   little per round, so they stay first-order accurate, and the gradient averages over
   more gust cases at no extra plant cost.
   With ``refine.sensitivity_scales`` the surrogate is an ensemble: the flow's entries
   of H (pressures and lift) scaled by each factor, the reward averaged over them. All
   members are exact at the data. Why: at quarter chord the PID's loop is within a few
   per cent of a period-two instability through the lift's instantaneous (added-mass)
   response to alpha_ddot, and a member with a larger response makes a correction that
   erodes that margin pay for it along the data's own trajectories.
3. ``refine.steps_per_round`` Adam steps on the surrogate's mean episode reward
   (`gustctrl.reward`), back-propagated through the closed loop: the policy reads its own
   surrogate windows, so the gradient sees how a correction now changes later
   observations and actions. The encoder and the actor head learn; the observation
   normaliser, the critic and the exploration noise are not used.

In reinforcement-learning terms this is model-based policy optimisation with analytic
gradients, on on-policy data of the true plant every round; in control terms, iterative
learning control of a feedback law. ``gustctrl train`` runs it after the configuration's
PPO iterations when the configuration has a ``refine`` section (`RefineConfig`), in
``OUT/refine`` (resumable round by round, like a PPO run).

Determinism: the same configuration and start give the same policy, bit for bit, on the
same machine and torch build, also across a kill and ``--resume``.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from gustctrl import __version__
from gustctrl.evaluation import parse_cases
from gustctrl.plant.linear import LinearPlant
from gustctrl.plant.observation import observation_vector
from gustctrl.reward import RewardConfig
from gustctrl.rl import curves
from gustctrl.rl.checkpoint import FORMAT, load_checkpoint, load_policy, save_checkpoint
from gustctrl.rl.config import TrainConfig
from gustctrl.rl.networks import ActorCritic
from gustctrl.rl.rollout import make_vector_env

__all__ = ["REFINE_DIR", "Refiner", "closed_loop_data", "observation_sensitivity",
           "refine", "surrogate_return"]

#: Where `gustctrl.rl.training.train` runs the refinement, inside the run's folder.
REFINE_DIR = "refine"
CHECKPOINT_NAME = "checkpoint.pt"
CURVE_NAME = "learning_curve.csv"

_FAMILY = {1: "single", 3: "three", 8: "eight"}


def observation_sensitivity(plant_meta: dict[str, Any], steps: int) -> np.ndarray:
    """The fitted linear model's Markov parameters, ``(steps, F)``: row ``i`` is the change
    of the observation vector ``i + 1`` measurements after a unit change of one applied
    pitch acceleration (row 0: the measurement at the end of that control step), in the
    layout of `gustctrl.plant.observation` for ``plant_meta``."""
    extras = list(plant_meta.get("observation_extras") or [])
    # a unit pulse leaves alpha ramping: no pitch limit may cut a sensitivity short
    plant = LinearPlant(pivot=float(plant_meta["pivot"]), model="fitted",
                        dt_control=float(plant_meta["dt_control"]),
                        sensor_positions=list(plant_meta["sensor_positions"]),
                        alpha_limit=1e9)
    plant.reset()  # at rest, no gust: the measurements are the pulse's response alone
    return np.stack([observation_vector(plant.step(1.0 if k == 0 else 0.0)[0], extras)
                     for k in range(steps)])


@torch.no_grad()
def closed_loop_data(policies: list[ActorCritic], env: Any, gusts: list) -> dict[str, np.ndarray]:
    """Deterministic episodes on the vector environment ``env`` (``len(policies) *
    len(gusts)`` slots): slot ``k`` runs ``policies[k // len(gusts)]`` on ``gusts[k %
    len(gusts)]`` until every slot has finished its episode.

    Returns ``Y`` (the observation vectors, ``(K, T + 1, F)``, row 0 at reset), ``a``
    (the normalised actions sent, ``(K, T)``), ``returns`` and ``cut`` (the episode ended
    at the pitch limit; its later rows are not that episode's).
    """
    n = len(gusts)
    obs, _ = env.reset(options={"gusts": list(gusts) * len(policies)})
    ys, acts = [obs[:, -1].copy()], []
    total = np.zeros(len(obs))
    done = np.zeros(len(obs), dtype=bool)
    cut = np.zeros(len(obs), dtype=bool)
    while not done.all():
        x = torch.as_tensor(obs, dtype=torch.float32)
        a = torch.cat([p.action_mean(x[i * n:(i + 1) * n]) for i, p in enumerate(policies)])
        a = torch.clamp(a, -1.0, 1.0).numpy().reshape(-1)
        obs, r, term, trunc, _ = env.step(a)
        total += np.where(done, 0.0, r)
        cut |= term & ~done
        done |= term | trunc
        ys.append(obs[:, -1].copy())
        acts.append(a)
    return {"Y": np.stack(ys, 1), "a": np.stack(acts, 1), "returns": total, "cut": cut}


def surrogate_return(policy: ActorCritic, Y: torch.Tensor, A: torch.Tensor, H: torch.Tensor,
                     cl_index: int, reward: RewardConfig,
                     horizon: int | None = None) -> torch.Tensor:
    """Mean episode reward of ``policy`` on the surrogates of the episodes ``Y`` (``(n, T +
    1, F)`` observation vectors) driven by the physical applied actions ``A`` (``(n, T)``),
    differentiable in the policy's parameters.

    The policy's window is rebuilt from the surrogate's vectors as
    `gustctrl.plant.observation.ObservationWindow` does (the first vector fills it); the
    pitch-limit penalty is not modelled (episodes that hit it are left out of the data).
    With a ``horizon``, the surrogate restarts from the data every ``horizon`` steps (the
    window, the previous action and the actions so far are the data's again): a change
    of the actions then reaches at most ``horizon`` steps ahead, where the linear
    sensitivity is trusted, not the whole episode. It is exact at the data either way.
    """
    n, t1, f = Y.shape
    win = Y[:, :1].expand(n, policy.window, f)
    acts: list[torch.Tensor] = []
    total = torch.zeros(n)
    prev = torch.zeros(n)
    lags = torch.arange(1 - policy.window, 1)
    for k in range(t1 - 1):
        if horizon and k and k % horizon == 0:
            acts = list(A[:, :k].unbind(1))
            prev = A[:, k - 1]
            win = Y[:, torch.clamp(lags + k, min=0)]
        a = policy(win)[:, 0]                       # physical, clamped to the limits
        acts.append(a)
        change = torch.stack(acts, 1) - A[:, :k + 1]
        y = Y[:, k + 1] + change @ H[:k + 1].flip(0)
        total = total + 1.0 - ((y[:, cl_index] - reward.cl_ref) / reward.cl_scale) ** 2 \
            - torch.abs(a - prev) / reward.action_scale
        prev = a
        win = torch.cat([win[:, 1:], y[:, None]], 1)
    return total.mean()


def _zero_correction(policy: ActorCritic) -> None:
    with torch.no_grad():
        policy.actor_mean[-1].weight.zero_()
        policy.actor_mean[-1].bias.zero_()


class Refiner:
    """A resumable refinement in ``out_dir``, from the policy checkpoint ``start``.

    After every round it writes ``checkpoint.pt`` (atomically: the policy, the optimiser,
    the round and the curve), ``learning_curve.csv`` (``learning_curve.png`` at the end,
    `plot`) and, every ``refine.save_every``
    rounds, the round's policy under ``policies/`` (a policy checkpoint, as
    ``policy:checkpoint=`` reads).
    """

    def __init__(self, config: TrainConfig, out_dir: str | Path, start: str | Path, *,
                 _saved: dict[str, Any] | None = None) -> None:
        if config.refine is None:
            raise ValueError(f"config {config.name!r} has no refine section")
        self.config, self.cfg = config, config.refine
        self.out_dir = Path(out_dir)
        torch.set_num_threads(config.torch_threads)
        state = _saved if _saved is not None else load_checkpoint(start)
        self.plant_meta = dict(state["plant_meta"])
        self.policy = load_policy(state).eval()
        if self.policy.base_law(torch.zeros(1, self.policy.window, self.policy.obs_size)) is None:
            raise ValueError("refine needs a residual policy (variants.residual): the base "
                             "law is what the refinement is measured against")
        if self.cfg.zero_correction and _saved is None:
            _zero_correction(self.policy)
        # the base law is the policy with a zero output layer: its output does not depend
        # on the encoder, so a resumed refinement rebuilds it from its own policy
        self.base = copy.deepcopy(self.policy)
        _zero_correction(self.base)
        self.params = [q for name, q in self.policy.named_parameters()
                       if name.startswith(("encoder.", "actor_mean."))]
        for q in self.params:  # load_policy hands out a frozen, deployable policy
            q.requires_grad_(True)
        self.optimizer = torch.optim.Adam(self.params, lr=self.cfg.learning_rate)
        self.round = 0
        self.curve: list[dict[str, float]] = []
        self.start = str(start)
        # the surrogate episodes of the last ``replay_rounds`` rounds, oldest first
        self.replay: list[tuple[torch.Tensor, torch.Tensor]] = []
        self._env: Any = None
        self._H: torch.Tensor | None = None

    @classmethod
    def resume(cls, config: TrainConfig, out_dir: str | Path) -> Refiner:
        """Continue the refinement saved in ``out_dir`` where it stopped (its own
        checkpoint is all it needs: the start need not exist any more)."""
        state = load_checkpoint(Path(out_dir) / CHECKPOINT_NAME)
        saved = state["refine"]
        refiner = cls(config, out_dir, saved["start"], _saved=state)
        refiner.optimizer.load_state_dict(saved["optimizer_state"])
        refiner.round = int(saved["round"])
        refiner.curve = [dict(row) for row in saved["curve"]]
        replay = saved.get("replay", [])  # absent in checkpoints of single-round surrogates
        for item in replay:
            Y, A = item.get("Y"), item.get("A")
            if not (isinstance(Y, torch.Tensor) and isinstance(A, torch.Tensor) and Y.ndim == 3
                    and A.shape == (*Y.shape[:1], Y.shape[1] - 1)
                    and Y.shape[2] == refiner.policy.obs_size):
                raise ValueError(f"{Path(out_dir) / CHECKPOINT_NAME}: its replay episodes "
                                 "do not fit the policy")
        refiner.replay = [(item["Y"], item["A"]) for item in replay]
        return refiner

    # -- one round ----------------------------------------------------------------------
    def run_round(self) -> dict[str, float]:
        t0 = time.perf_counter()
        cfg, n = self.cfg, self.cfg.cases_per_round
        if self._env is None:
            self._env = make_vector_env(self.config.env, 2 * n, "batched")
        rnd = self.round + 1
        cases = f"train@{cfg.case_seed + rnd}:{_FAMILY[self.config.env.n_gusts]}-{n}"
        data = closed_loop_data([self.policy, self.base], self._env,
                                [c.gusts for c in parse_cases(cases)])
        ret, ret_base = data["returns"][:n], data["returns"][n:]
        keep = ~data["cut"][:n]
        half = float(self.policy.action_half.reshape(-1)[0])
        mid = float(self.policy.action_mid.reshape(-1)[0])
        Y = torch.as_tensor(data["Y"][:n][keep], dtype=torch.float32)
        A = torch.as_tensor(mid + half * data["a"][:n][keep], dtype=torch.float32)
        self.replay = [*self.replay, (Y, A)][-cfg.replay_rounds:]
        Y = torch.cat([y for y, _ in self.replay])
        A = torch.cat([a for _, a in self.replay])
        if self._H is None or self._H.shape[0] != Y.shape[1] - 1:
            self._H = torch.as_tensor(observation_sensitivity(self.plant_meta, Y.shape[1] - 1),
                                      dtype=torch.float32)
        cl_index = len(self.plant_meta["sensor_positions"])
        # the flow's entries (pressures and lift, up to cl_index) of H are the model's;
        # alpha, alpha_dot and the action are kinematics, exact at any scale
        flow = torch.zeros(self._H.shape[1])
        flow[:cl_index + 1] = 1.0
        Hs = [self._H * (1.0 + (scale - 1.0) * flow) for scale in cfg.sensitivity_scales]
        values = []
        self.policy.train()
        for _ in range(cfg.steps_per_round):
            self.optimizer.zero_grad()
            value = sum(surrogate_return(self.policy, Y, A, H, cl_index,
                                         self.config.env.reward, cfg.horizon)
                        for H in Hs) / len(Hs)
            (-value).backward()
            torch.nn.utils.clip_grad_norm_(self.params, cfg.max_grad_norm)
            self.optimizer.step()
            values.append(float(value.detach()))
        self.policy.eval()
        diff = ret - ret_base
        self.round = rnd
        row = {"round": rnd, "mean_reward": float(ret.mean()),
               "base_reward": float(ret_base.mean()), "difference": float(diff.mean()),
               "wins": int((diff > 0).sum()), "cut": int((~keep).sum()),
               "surrogate_start": values[0], "surrogate_end": values[-1],
               "wall_s": time.perf_counter() - t0}
        self.curve.append(row)
        self.save()
        return row

    def train(self, rounds: int | None = None, progress: bool = False) -> list[dict[str, float]]:
        """Run until ``rounds`` (default ``refine.rounds``) rounds have been done."""
        from gustctrl.progress import progress_bar as tqdm

        target = self.cfg.rounds if rounds is None else int(rounds)
        with tqdm(total=target, initial=self.round, disable=not progress,
                  desc=f"{self.config.name} refine", unit="round") as bar:
            while self.round < target:
                row = self.run_round()
                bar.set_postfix(gain=f"{row['difference']:+.3f}", refresh=False)
                bar.update()
        return self.curve

    # -- persistence --------------------------------------------------------------------
    def policy_checkpoint(self, **extra: Any) -> dict[str, Any]:
        """The current policy as a policy checkpoint (what ``policy:checkpoint=`` reads)."""
        return {"format": FORMAT, "gustctrl_version": __version__,
                "policy_spec": self.policy.spec(), "policy_state": self.policy.state_dict(),
                "plant_meta": dict(self.plant_meta), "config": self.config.to_dict(),
                "iteration": self.config.ppo.iterations, "refine_round": self.round, **extra}

    def save(self) -> None:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        save_checkpoint(self.out_dir / CHECKPOINT_NAME, self.policy_checkpoint(refine={
            "round": self.round, "start": self.start, "curve": self.curve,
            "optimizer_state": self.optimizer.state_dict(),
            "replay": [{"Y": y, "A": a} for y, a in self.replay] if self.cfg.replay_rounds > 1
            else []}))
        if self.round % self.cfg.save_every == 0 or self.round == self.cfg.rounds:
            save_checkpoint(self.out_dir / "policies" / f"round_{self.round:04d}.pt",
                            self.policy_checkpoint())
        curves.write_curve_csv(self.out_dir / CURVE_NAME, self.curve)

    def plot(self) -> Path:
        """``learning_curve.png`` of the rounds so far (`gustctrl.rl.curves.plot_refine_curve`)."""
        return curves.plot_refine_curve(self.out_dir / CURVE_NAME,
                                        self.out_dir / "learning_curve.png",
                                        title=f"{self.config.name}: refinement")

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None


def refine(config: TrainConfig, out_dir: str | Path, start: str | Path, *,
           rounds: int | None = None, progress: bool = False) -> Refiner:
    """Run (or continue, if ``out_dir`` holds one) the refinement of ``config.refine``
    from the policy checkpoint ``start``; returns the closed `Refiner`."""
    out = Path(out_dir)
    refiner = (Refiner.resume(config, out) if (out / CHECKPOINT_NAME).is_file()
               else Refiner(config, out, start))
    try:
        refiner.train(rounds, progress=progress)
        if refiner.curve:
            refiner.plot()
    finally:
        refiner.close()
    return refiner
