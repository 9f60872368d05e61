"""Actor-critic networks over an observation window (paper Sec. II.B, Fig. pomdp_transformer).

An encoder turns the raw window ``(batch, N, F)`` into a belief vector; a policy head maps
it to the mean of a Gaussian over the normalised action and a value head to V(s).

- `TransformerEncoder`: linear embedding to ``d_model``, positional encoding, post-norm
  self-attention encoder layers; the output of the last (newest) token is the belief. The
  attention is written out with matmuls and a softmax instead of
  ``nn.TransformerEncoderLayer`` so that the same arithmetic runs in training, in
  ``torch.no_grad`` rollouts (no fused fast path to switch off) and in an ONNX graph.
- `LSTMEncoder`: an LSTM over the frames; the last output is the belief.
- `MLPEncoder`: the flattened window through an MLP.

`ActorCritic` holds the observation normaliser, so the path raw window -> action has
no preprocessing outside the module, and no data-dependent Python control flow. The
policy's training variants (`gustctrl.rl.variants`: a residual base law under the mean,
what the value head reads beyond the window, correlated exploration) are hooks it calls;
what a critic reads beyond the window is given to `ActorCritic.get_value` and
`ActorCritic.get_action_and_value` as ``state`` (`ActorCritic.critic_input`); the policy
path never reads it.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import torch
from torch import nn
from torch.distributions import Normal

from gustctrl.rl.config import NetworkConfig
from gustctrl.rl.normalization import ObservationNormalizer
from gustctrl.rl.variants import Variants, translate_legacy
from gustctrl.rl.variants.residual import meta_action_index

__all__ = [
    "ActorCritic",
    "LSTMEncoder",
    "MLPEncoder",
    "TransformerEncoder",
    "make_encoder",
    "meta_action_index",
]


def layer_init(layer: nn.Linear, std: float = math.sqrt(2.0), bias: float = 0.0) -> nn.Linear:
    """Orthogonal weights and constant bias (CleanRL's initialisation)."""
    nn.init.orthogonal_(layer.weight, std)
    nn.init.constant_(layer.bias, bias)
    return layer


def _mlp(sizes: list[int], out: int | None = None, out_std: float = 1.0) -> nn.Sequential:
    """ReLU MLP through ``sizes``; an optional linear output layer with its own init scale."""
    layers: list[nn.Module] = []
    for a, b in itertools.pairwise(sizes):
        layers += [layer_init(nn.Linear(a, b)), nn.ReLU()]
    if out is not None:
        layers.append(layer_init(nn.Linear(sizes[-1], out), std=out_std))
    return nn.Sequential(*layers)


def sinusoidal_encoding(length: int, d_model: int) -> torch.Tensor:
    """The fixed positional encoding of Vaswani et al. (2017), shape ``(length, d_model)``."""
    pos = torch.arange(length, dtype=torch.float32)[:, None]
    freq = torch.exp(torch.arange(0, d_model, 2, dtype=torch.float32) * (-math.log(1e4) / d_model))
    pe = torch.zeros(length, d_model)
    pe[:, 0::2] = torch.sin(pos * freq)
    pe[:, 1::2] = torch.cos(pos * freq)[:, : d_model // 2]
    return pe


class SelfAttentionLayer(nn.Module):
    """One post-norm transformer encoder layer: x = LN(x + MHA(x)); x = LN(x + FF(x))."""

    def __init__(self, d_model: int, n_heads: int, dim_feedforward: int) -> None:
        super().__init__()
        self.n_heads, self.d_head = n_heads, d_model // n_heads
        self.qkv = nn.Linear(d_model, 3 * d_model)
        self.proj = nn.Linear(d_model, d_model)
        self.ff = nn.Sequential(
            nn.Linear(d_model, dim_feedforward), nn.ReLU(), nn.Linear(dim_feedforward, d_model)
        )
        self.norm1 = nn.LayerNorm(d_model)
        self.norm2 = nn.LayerNorm(d_model)
        nn.init.xavier_uniform_(self.qkv.weight)
        nn.init.zeros_(self.qkv.bias)

    def attention(self, x: torch.Tensor) -> torch.Tensor:
        """Multi-head self-attention weights, shape ``(batch, heads, N, N)`` (for inspection)."""
        q, k, _ = self._heads(x)
        return torch.softmax(q @ k.transpose(-2, -1) / math.sqrt(self.d_head), dim=-1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        q, k, v = self._heads(x)
        att = torch.softmax(q @ k.transpose(-2, -1) / math.sqrt(self.d_head), dim=-1)
        h = (att @ v).transpose(1, 2).reshape(x.shape)
        x = self.norm1(x + self.proj(h))
        return self.norm2(x + self.ff(x))

    def _heads(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        n = x.shape[1]
        qkv = self.qkv(x).reshape(-1, n, 3, self.n_heads, self.d_head).permute(2, 0, 3, 1, 4)
        return qkv[0], qkv[1], qkv[2]


class TransformerEncoder(nn.Module):
    """Embedding + positional encoding + encoder layers; belief = the newest token's output."""

    def __init__(self, window: int, obs_size: int, d_model: int = 32, n_layers: int = 2,
                 n_heads: int = 2, dim_feedforward: int = 64,
                 positional: str = "sinusoidal") -> None:
        super().__init__()
        if d_model % n_heads:
            raise ValueError(f"d_model ({d_model}) must be divisible by n_heads ({n_heads})")
        self.out_size = d_model
        self.embed = layer_init(nn.Linear(obs_size, d_model), std=1.0)
        pe = sinusoidal_encoding(window, d_model)
        if positional == "learned":
            self.pos = nn.Parameter(0.1 * pe)
        elif positional == "sinusoidal":
            self.register_buffer("pos", pe)
        else:
            raise ValueError(f"positional must be 'sinusoidal' or 'learned', got {positional!r}")
        self.layers = nn.ModuleList(
            SelfAttentionLayer(d_model, n_heads, dim_feedforward) for _ in range(n_layers)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.embed(x) + self.pos
        for layer in self.layers:
            h = layer(h)
        return h[:, -1]


class LSTMEncoder(nn.Module):
    """An LSTM over the window's frames, oldest first; belief = the last output."""

    def __init__(self, window: int, obs_size: int, hidden: int = 32, layers: int = 1) -> None:
        super().__init__()
        self.out_size = hidden
        self.lstm = nn.LSTM(obs_size, hidden, num_layers=layers, batch_first=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out, _ = self.lstm(x)
        return out[:, -1]


class MLPEncoder(nn.Module):
    """The flattened window through a ReLU MLP (no notion of order beyond the flattening)."""

    def __init__(self, window: int, obs_size: int, hidden: tuple[int, ...] = (64, 32)) -> None:
        super().__init__()
        self.out_size = hidden[-1]
        self.net = _mlp([window * obs_size, *hidden])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x.flatten(1))


def make_encoder(config: NetworkConfig, window: int, obs_size: int) -> nn.Module:
    """The encoder named by ``config.encoder``; it has an ``out_size`` attribute."""
    if config.encoder == "transformer":
        return TransformerEncoder(window, obs_size, config.d_model, config.n_layers,
                                  config.n_heads, config.dim_feedforward, config.positional)
    if config.encoder == "lstm":
        return LSTMEncoder(window, obs_size, config.lstm_hidden, config.lstm_layers)
    if config.encoder == "mlp":
        return MLPEncoder(window, obs_size, config.mlp_hidden)
    raise ValueError(f"encoder must be 'transformer', 'lstm' or 'mlp', got {config.encoder!r}")


class ActorCritic(nn.Module):
    """Gaussian actor and value critic over a raw observation window.

    Parameters
    ----------
    window, obs_size : int
        Input shape ``(N, F)`` of one observation window.
    config : NetworkConfig
        Architecture.
    action_low, action_high : float
        Physical action limits; the policy acts in [-1, 1] mapped linearly onto them.
    cl_index : int, optional
        Column of C_L in the observation vector (default ``obs_size - 2``: the paper's
        [C_dp(1..n), C_L, alpha] without extras); read by the ``residual`` variant.
    action_index : int, optional
        Column of the applied action (the observation extra ``"action"``); needed by the
        ``residual`` variant's PID, whose velocity form starts from it.
    variants : Variants or dict, optional
        The policy's training variants (those that travel with it, `Variants.policy_part`).

    Notes
    -----
    `forward` is the deployable path: raw window -> normalisation -> encoder -> policy mean
    -> clip to [-1, 1] -> physical alpha_ddot, shape ``(batch, 1)``. With a ``residual``
    variant the policy mean is its fixed law on the raw window plus the network's output
    (both in the normalised action space).
    """

    def __init__(self, window: int, obs_size: int, config: NetworkConfig | None = None,
                 action_low: float = -10.0, action_high: float = 10.0,
                 cl_index: int | None = None, action_index: int | None = None,
                 variants: Variants | dict[str, Any] | None = None) -> None:
        super().__init__()
        config = config or NetworkConfig()
        config.validate()
        self.variants = Variants(variants).policy_part()
        if not action_high > action_low:
            raise ValueError(f"action_high ({action_high}) must exceed action_low ({action_low})")
        self.cl_index = int(obs_size) - 2 if cl_index is None else int(cl_index)
        if not 0 <= self.cl_index < int(obs_size):
            raise ValueError(f"cl_index must lie in [0, {int(obs_size) - 1}], got {cl_index!r}")
        self.config, self.window, self.obs_size = config, int(window), int(obs_size)
        self.action_index = None if action_index is None else int(action_index)
        self.action_low, self.action_high = float(action_low), float(action_high)
        self.normalizer = ObservationNormalizer(obs_size, clip=config.obs_clip,
                                                enabled=config.normalize_obs)
        self.encoder = make_encoder(config, window, obs_size)
        self.critic_encoder = (
            None if config.shared_encoder else make_encoder(config, window, obs_size)
        )
        hidden = [self.encoder.out_size, *config.head_hidden]
        self.actor_mean = _mlp(hidden, 1, out_std=0.01)
        self.variants.setup_policy(self)
        self.critic = self._value_head()
        self.register_buffer("action_mid", torch.tensor(0.5 * (action_high + action_low)))
        self.register_buffer("action_half", torch.tensor(0.5 * (action_high - action_low)))
        self.actor_logstd = nn.Parameter(torch.full((1, 1), self.initial_log_std()))

    # -- building blocks ------------------------------------------------------------------
    @property
    def critic_state_size(self) -> int:
        """Length of the state the value head reads beside the window (0: none; the
        ``critic`` variant's environment state and carried-over exploration noise)."""
        return self.variants.critic_size(self)

    def critic_input(self, env_state: torch.Tensor, noise_offset: torch.Tensor | None
                     ) -> torch.Tensor | None:
        """The state this value head reads, ``(batch, critic_state_size)``, or None.

        ``env_state`` is `gustctrl.envs.task.critic_state`, ``(batch, CRITIC_STATE_SIZE)``;
        ``noise_offset`` the exploration carried over from the previous step (``(batch,
        1)``, normalised action units, as the ``exploration`` variant gives it; None: none,
        as for an expert's or a deterministic policy's actions).
        """
        parts = self.variants.critic_parts(self, env_state, noise_offset)
        return torch.cat([p.to(torch.float32) for p in parts], dim=-1) if parts else None

    def _value_head(self) -> nn.Sequential:
        return _mlp([self.encoder.out_size + self.critic_state_size, *self.config.head_hidden],
                    1, out_std=1.0)

    def _beliefs(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = self.normalizer(obs)
        belief = self.encoder(x)
        return belief, belief if self.critic_encoder is None else self.critic_encoder(x)

    def _value(self, belief_v: torch.Tensor, state: torch.Tensor | None) -> torch.Tensor:
        if self.critic_state_size:
            if state is None or state.shape != (*belief_v.shape[:-1], self.critic_state_size):
                raise ValueError(
                    f"this critic reads a critic state (variants.critic): "
                    f"give one of "
                    f"shape {(*belief_v.shape[:-1], self.critic_state_size)}, got "
                    f"{None if state is None else tuple(state.shape)}")
            belief_v = torch.cat([belief_v, state.to(belief_v.dtype)], dim=-1)
        return self.critic(belief_v).squeeze(-1)

    def _mean(self, obs: torch.Tensor, belief_pi: torch.Tensor) -> torch.Tensor:
        mean = self.variants.correction(self, obs, self.actor_mean(belief_pi))
        law = self.base_law(obs)
        return mean if law is None else mean + law

    def base_law(self, obs: torch.Tensor) -> torch.Tensor | None:
        """The fixed law of a ``residual`` variant in the normalised action space,
        ``(batch, 1)``: the policy mean less the network's correction (None: none)."""
        return self.variants.base_law(self, obs)

    def actor_belief(self, obs: torch.Tensor) -> torch.Tensor:
        """What the actor head reads for raw windows ``obs``: the normalised windows
        through the (policy) encoder."""
        return self.encoder(self.normalizer(obs))

    def action_mean(self, obs: torch.Tensor) -> torch.Tensor:
        """Policy mean in the normalised action space, ``(batch, 1)``."""
        return self._mean(obs, self.actor_belief(obs))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Deterministic physical action alpha_ddot for a raw window batch, ``(batch, 1)``."""
        a = torch.clamp(self.action_mean(obs), -1.0, 1.0)
        return self.action_mid + self.action_half * a

    def get_value(self, obs: torch.Tensor, state: torch.Tensor | None = None) -> torch.Tensor:
        """V of raw windows ``obs`` (and critic states ``state``, if the critic reads them)."""
        _, belief_v = self._beliefs(obs)
        return self._value(belief_v, state)

    def get_action_and_value(
        self, obs: torch.Tensor, action: torch.Tensor | None = None,
        generator: torch.Generator | None = None, noise: torch.Tensor | None = None,
        state: torch.Tensor | None = None, noise_offset: torch.Tensor | None = None,
        noise_scale: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Sample (or score) normalised actions: (action, log-prob, entropy, value).

        A sampled action is ``mean + std * noise``, with standard normal ``noise`` of shape
        ``(batch, 1)`` drawn from ``generator`` unless given (drawn elsewhere, as by a
        rollout actor that must reproduce the learner's draws). ``state`` is the critic
        state, for a critic that reads it. ``noise_offset`` and ``noise_scale`` (``(batch,
        1)``, given by the rollout) make the distribution N(mean + noise_offset, (noise_scale
        * std)^2), the conditional of correlated exploration given the previous step's noise
        (the ``exploration`` variant).
        """
        belief_pi, belief_v = self._beliefs(obs)
        mean = self._mean(obs, belief_pi)
        std = self.action_std().expand_as(mean)
        if noise_offset is not None:
            mean = mean + noise_offset
        if noise_scale is not None:
            std = std * noise_scale
        dist = Normal(mean, std)
        if action is None:
            if noise is None:
                noise = torch.randn(mean.shape, generator=generator)
            action = mean + std * noise
        return (action, dist.log_prob(action).sum(-1), dist.entropy().sum(-1),
                self._value(belief_v, state))

    def action_std(self) -> torch.Tensor:
        """The exploration noise's (stationary) standard deviation in the normalised action
        space, ``(1, 1)``."""
        return torch.exp(self.actor_logstd)

    def critic_parameters(self) -> list[nn.Parameter]:
        """The parameters only the value estimate depends on: the value head and a
        separate critic encoder (a shared encoder belongs to the policy too)."""
        return [p for n, p in self.named_parameters()
                if n.startswith(("critic.", "critic_encoder."))]

    # -- transfer and persistence ---------------------------------------------------------
    def initial_log_std(self) -> float:
        """Log-std in the normalised action space for ``config.init_action_std`` (physical)."""
        return math.log(self.config.init_action_std / float(self.action_half))

    def reset_value_head(self) -> None:
        """Re-initialise the value head (and a separate critic encoder) for a new task,
        reading what the policy's variants now say (`critic_input`)."""
        head = self._value_head()
        if head[0].in_features != self.critic[0].in_features:
            self.critic = head
        else:
            self.critic.load_state_dict(head.state_dict())
        if self.critic_encoder is not None:
            new = make_encoder(self.config, self.window, self.obs_size)
            self.critic_encoder.load_state_dict(new.state_dict())

    def spec(self) -> dict[str, Any]:
        """Constructor arguments, enough to rebuild the module before loading a state dict."""
        from dataclasses import asdict

        return {"window": self.window, "obs_size": self.obs_size,
                "config": asdict(self.config), "action_low": self.action_low,
                "action_high": self.action_high, "cl_index": self.cl_index,
                "action_index": self.action_index, "variants": self.variants.spec()}

    @classmethod
    def for_plant(cls, plant_meta: dict[str, Any], config: NetworkConfig | None = None,
                  variants: Variants | dict[str, Any] | None = None) -> ActorCritic:
        """A new policy for the environment that ``plant_meta`` describes
        (`gustctrl.plant.observation.plant_meta`): its window, observation size and action
        limits, with C_L read after the pressure taps."""
        lo, hi = plant_meta["action_limits"]
        variants = Variants(variants).policy_part()
        variants.check_plant(plant_meta)
        return cls(plant_meta["window"], plant_meta["observation_size"], config, lo, hi,
                   cl_index=len(plant_meta["sensor_positions"]),
                   action_index=meta_action_index(plant_meta), variants=variants)

    @classmethod
    def from_spec(cls, spec: dict[str, Any]) -> ActorCritic:
        # Specs saved before cl_index (action_index) existed have no residual law (PID);
        # specs saved before the variants hold their switches as flat keys of the config.
        config = dict(spec["config"])
        sections = {"network": config}
        variants = translate_legacy(sections, spec.get("variants"))
        return cls(spec["window"], spec["obs_size"], NetworkConfig(**config),
                   spec["action_low"], spec["action_high"], spec.get("cl_index"),
                   spec.get("action_index"), variants)

