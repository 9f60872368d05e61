"""The residual policy (beyond the paper): a fixed P or PID law under the policy mean.

``"variants": {"residual": {"kp": 50}}`` puts the P law ``kp * C_L`` (the newest lift of
the window, physical alpha_ddot) under the policy: its mean is that law plus what the
network adds, so that a new policy starts as that P controller (the network's last layer
starts at zero) and learns a correction to it (residual policy learning, Silver et al.
2018; Johannink et al. 2019), and a window unlike any seen in training still gets the P
law's answer plus a bounded correction.

``{"residual": {"pid": "pid:kp=...,ki=...,kd=...,tf=...,kt=33.333333333333336"}}`` puts a
PID under the policy instead, whose back-calculation is full (kt = 1/dt_control) and whose
reference is 0, so that the PID is a function of the window: its velocity form
a_{k-1} + w @ (the window's lifts) (`gustctrl.controllers.PID.window_weights`), with
a_{k-1} the applied action the window holds (``env.observation_extras`` must list
``"action"``). A new policy is that PID (exactly from its second step on); the network
learns a correction to it. The exported controller carries the PID in these weights, with
no state of its own. (Flat keys of older configurations: ``network.residual_kp``,
``network.residual_pid``.)

``"smooth": true`` averages the correction with the one the network gives for the window
one step earlier (the window shifted by one, its oldest entry repeated; at an episode's
start the two are the same): a two-step mean has no gain at period two. Why: at quarter
chord the tuned PID's loop is within a few per cent of a period-two instability through
the lift's instantaneous (added-mass) response to alpha_ddot, and a correction that acts
at period two can tip it into a limit cycle on long episodes. Still a function of the
window, so the exported controller has no state either.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torch import nn

from gustctrl.rl.variants.base import Variant, Variants, in_range, register, require

__all__ = ["Residual", "meta_action_index"]


def meta_action_index(plant_meta: dict[str, Any]) -> int | None:
    """Column of the applied action in the observation vector of ``plant_meta``: after
    [C_dp(1..n), C_L, alpha] at its place among the extras; None if it is not one."""
    extras = list(plant_meta.get("observation_extras") or [])
    if "action" not in extras:
        return None
    return len(plant_meta["sensor_positions"]) + 2 + extras.index("action")


@register
@dataclass
class Residual(Variant):
    """A fixed base law under the policy: the P gain ``kp`` or the PID spec ``pid``."""

    name = "residual"
    on_policy = True

    kp: float = 0.0
    pid: str = ""
    smooth: bool = False

    def params(self) -> dict[str, Any]:
        # without the filter, the table (and every saved spec) is what it was before it
        out = super().params()
        if not self.smooth:
            out.pop("smooth")
        return out

    def validate(self) -> None:
        require(isinstance(self.smooth, bool), f"{self.where}.smooth must be true or false, "
                f"got {self.smooth!r}")
        in_range(self.where, "kp", self.kp, 0.0, 1e4)
        require(isinstance(self.pid, str), f"{self.where}.pid must be a PID spec string, "
                f"got {self.pid!r}")
        require(not (self.kp and self.pid), f"{self.where}.kp and {self.where}.pid are two "
                "base laws: set one")
        self.base_pid()

    def is_noop(self) -> bool:
        return not self.kp and not self.pid

    def check(self, variants: Variants, config: Any) -> None:
        require(not self.is_noop(), f"{self.where} needs a base law: set kp or pid")

    def base_pid(self) -> Any:
        """The `gustctrl.controllers.PID` of ``pid`` (None without one), checked to be a
        function of the observation window; ValueError naming the key if not."""
        if not self.pid:
            return None
        from gustctrl.controllers import PID, controller_from_spec

        try:
            pid = controller_from_spec(self.pid)
            if not isinstance(pid, PID):
                raise ValueError(f"it is a {pid.type_name!r} spec, not a pid")
            pid.window_weights(2)
        except (ValueError, TypeError, KeyError) as exc:
            raise ValueError(f"{self.where}.pid {self.pid!r}: {exc}") from None
        return pid

    # -- the policy ---------------------------------------------------------------------
    def check_plant(self, plant_meta: dict[str, Any]) -> None:
        pid = self.base_pid()
        if pid is not None and abs(pid.dt_control - float(plant_meta["dt_control"])) > 1e-12:
            raise ValueError(f"{self.where}.pid has dt_control {pid.dt_control:g}, the "
                             f"plant's control step is {plant_meta['dt_control']:g}")

    def setup_policy(self, policy: Any) -> None:
        pid = self.base_pid()
        if pid is not None:
            if policy.action_index is None or not 0 <= policy.action_index < policy.obs_size:
                raise ValueError(f"{self.where}.pid reads the applied action: list "
                                 "\"action\" in env.observation_extras")
            if policy.action_index == policy.cl_index:
                raise ValueError(f"action_index and cl_index are both {policy.cl_index}")
            # the PID's weights on the window's lifts: a buffer rebuilt from the variant,
            # not saved (state dicts of earlier policies lack it), and a constant of the
            # exported ONNX graph
            policy.register_buffer("pid_weights", torch.as_tensor(
                pid.window_weights(policy.window), dtype=torch.float32), persistent=False)
        # A new residual policy is its base law exactly: CleanRL's 0.01 output scale would
        # add an offset of ~0.1 alpha_ddot, which costs ~0.1 of reward on three gusts.
        # The last layer still learns (its gradient is the features, not zero).
        nn.init.zeros_(policy.actor_mean[-1].weight)

    def check_fits(self, policy: Any, plant_meta: dict[str, Any]) -> None:
        n_sensors = len(plant_meta.get("sensor_positions", []))
        if policy.cl_index != n_sensors:
            raise ValueError(f"the policy's residual law reads C_L in column "
                             f"{policy.cl_index}, the environment puts it in column {n_sensors}")
        if self.pid:
            if policy.action_index != meta_action_index(plant_meta):
                raise ValueError(f"the policy's residual PID reads the applied action in "
                                 f"column {policy.action_index}, the environment puts it in "
                                 f"column {meta_action_index(plant_meta)}")

    def base_law(self, policy: Any, obs: torch.Tensor) -> torch.Tensor:
        """The P law, or the PID's velocity form, in the normalised action space on the
        raw (not normalised) window, ``(batch, 1)``."""
        if self.pid:
            lifts = obs[..., :, policy.cl_index].to(policy.pid_weights.dtype)
            law = (obs[..., -1, policy.action_index:policy.action_index + 1].to(lifts.dtype)
                   + (lifts @ policy.pid_weights).unsqueeze(-1))
        else:
            law = self.kp * obs[..., -1, policy.cl_index:policy.cl_index + 1]
        return (law.to(policy.action_half.dtype) - policy.action_mid) / policy.action_half

    def correction(self, policy: Any, obs: torch.Tensor, mean: torch.Tensor) -> torch.Tensor:
        if not self.smooth:
            return mean
        earlier = torch.cat([obs[..., :1, :], obs[..., :-1, :]], dim=-2)
        return 0.5 * (mean + policy.actor_mean(policy.actor_belief(earlier)))

    @classmethod
    def on_transfer(cls, old: Variant | None, new: Variant | None, checkpoint: str,
                    keep_value_head: bool) -> bool:
        # The network's output is a correction to its base law: under another law it would
        # mean something else, so the run must keep the checkpoint's.
        def law(v: Variant | None) -> str:
            return "none" if v is None else str(v.params())

        if law(old) != law(new):
            raise ValueError(f"variants.residual is {law(new)} but the policy of {checkpoint} "
                             f"was trained with {law(old)}; set variants.residual to the "
                             "checkpoint's")
        return False
