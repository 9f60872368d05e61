"""Train a Stable-Baselines3 agent on the gust task and score it like any gustctrl controller.

    OMP_NUM_THREADS=1 python examples/train_sb3.py [--timesteps 30000] [--plant linear]

The task is the package's gymnasium environment ``gustctrl/GustLift-v0`` (mid-chord pivot,
one gust per episode; observations are the last 20 vectors [C_dp at 10 taps, C_L, alpha],
actions alpha_ddot scaled to [-1, 1]). `make_vec_env` builds the vector environment as for
any gymnasium task; SB3's PPO with its default MLP trains on the fast linear plant (about a
minute for the default budget). The trained model is then wrapped in a plain object that
follows gustctrl's `Controller` protocol, so `gustctrl.evaluate` scores it on the seeded
evaluation cases next to a P controller, with no registration.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import gustctrl
from gustctrl.plant.observation import ObservationWindow


class SB3Controller:
    """A trained SB3 model as a gustctrl controller (the Controller protocol, no subclass)."""

    dt_control = 0.03  # the control step it was trained at

    def __init__(self, model: PPO, window: int = 20) -> None:
        self.model = model
        self.window = ObservationWindow(window, int(np.prod(model.observation_space.shape[1:])))
        self._fresh = True

    def reset(self) -> None:
        self._fresh = True

    def __call__(self, measurement) -> float:
        row = measurement.observation()
        obs = self.window.reset(row) if self._fresh else self.window.push(row)
        self._fresh = False
        action, _ = self.model.predict(obs, deterministic=True)
        return 10.0 * float(np.clip(action[0], -1.0, 1.0))  # [-1, 1] -> alpha_ddot

    def check_plant(self, plant) -> None:
        if abs(plant.dt_control - self.dt_control) > 1e-9:
            raise ValueError(f"trained at dt_control {self.dt_control}, plant has "
                             f"{plant.dt_control}")

    def bind(self, plant) -> None:
        self.check_plant(plant)

    def spec(self) -> dict:
        return {"type": "sb3-ppo"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timesteps", type=int, default=30_000)
    ap.add_argument("--plant", default="linear")
    ap.add_argument("--cases", default="single-15")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    gym.register_envs(gustctrl)  # import gustctrl registered the task; this says why it is imported
    envs = make_vec_env("gustctrl/GustLift-v0", n_envs=4, seed=args.seed,
                        env_kwargs={"plant": args.plant})
    model = PPO("MlpPolicy", envs, n_steps=256, batch_size=256, learning_rate=1e-3,
                seed=args.seed, verbose=0, device="cpu")
    model.learn(total_timesteps=args.timesteps)

    controllers = {"SB3 PPO (MLP)": SB3Controller(model), "P (Kp=20)": gustctrl.P(20.0),
                   "no control": gustctrl.NoControl()}
    for label, ctrl in controllers.items():
        res = gustctrl.evaluate(ctrl, args.cases, plant=args.plant, n_workers=1,
                                progress=False)
        print(f"{label:>14}: {res.mean['reward']:8.2f} +- {res.std['reward']:.2f} "
              f"on {args.cases} ({args.plant} plant)")


if __name__ == "__main__":
    main()
