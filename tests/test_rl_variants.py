"""The training-variant machinery (`gustctrl.rl.variants`): the registry and its checks, the
translation of the flat keys of older configurations and checkpoints, and a plug-in
registered from outside the package reaching the PPO loop. Each variant's own behaviour
is tested beside its subject: residual (test_rl_residual), exploration (test_rl_noise),
critic and warm-up (test_rl_networks, test_rl_ppo), returns (test_rl_return_scaling,
test_rl_ppo)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import torch

from gustctrl.rl import TrainConfig, load_checkpoint, load_policy
from gustctrl.rl.ppo import Trainer
from gustctrl.rl.variants import LEGACY_KEYS, REGISTRY, Variant, Variants, register
from gustctrl.rl.variants.base import translate_legacy

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[1]
SMALL = {"name": "variants", "seed": 2,
         "env": {"plant": "linear", "n_gusts": 1, "episode_steps": 12},
         "ppo": {"num_envs": 2, "iterations": 2, "update_epochs": 1, "num_minibatches": 2}}
PID = ("pid:kp=5.425375041170585,ki=285.46830835943086,kd=0.04611685804459731,tf=0.03,"
       "kt=33.333333333333336")

#: One non-default value of every flat key, and the variant table it means.
FLAT = {("network", "residual_kp"): (50.0, {"residual": {"kp": 50.0, "pid": ""}}),
        ("network", "residual_pid"): (PID, {"residual": {"kp": 0.0, "pid": PID}}),
        ("network", "noise_correlation"): (0.9, {"exploration": {"correlation": 0.9,
                                                                 "exogenous": False}}),
        ("network", "critic_state"): (True, {"critic": {"state": True, "noise": False}}),
        ("ppo", "critic_warmup_iterations"): (1, {"critic_warmup": {"iterations": 1}}),
        ("ppo", "update_obs_norm"): (False, {"frozen_obs_norm": {}}),
        ("ppo", "scale_rewards"): (True, {"reward_scaling": {}}),
        ("ppo", "advantage_lambda"): (0.5, {"advantage_lambda": {"gae_lambda": 0.5}})}
#: The defaults the flat keys had: an old file that lists them all has no variant.
OLD_DEFAULTS = {("network", "residual_kp"): 0.0, ("network", "residual_pid"): "",
                ("network", "noise_correlation"): 0.0, ("network", "critic_noise"): False,
                ("network", "critic_state"): False, ("ppo", "critic_warmup_iterations"): 0,
                ("ppo", "update_obs_norm"): True, ("ppo", "scale_rewards"): False,
                ("ppo", "advantage_lambda"): None, ("ppo", "exogenous_noise"): False}


def _with(flat: dict[tuple[str, str], object]) -> dict:
    data = {**SMALL, "network": {}, "ppo": dict(SMALL["ppo"])}
    for (section, key), value in flat.items():
        data[section][key] = value
    return data


def test_the_legacy_table_covers_the_old_switches():
    assert set(OLD_DEFAULTS) == set(LEGACY_KEYS)
    assert {name for name, _ in LEGACY_KEYS.values()} == set(REGISTRY)


@pytest.mark.parametrize("key", sorted(FLAT))
def test_each_flat_key_becomes_its_variant(key):
    value, want = FLAT[key]
    cfg = TrainConfig.from_dict(_with({key: value}))
    assert cfg.variants == want
    saved = cfg.to_dict()
    assert key[1] not in saved[key[0]]                      # written in the new form
    assert TrainConfig.from_dict(saved) == cfg              # which loads back the same


def test_an_old_file_with_every_key_at_its_default_has_no_variants():
    cfg = TrainConfig.from_dict(_with(OLD_DEFAULTS))
    assert cfg.variants == {}
    assert cfg == TrainConfig.from_dict(SMALL)


def test_switches_that_need_each_other_translate_together():
    cfg = TrainConfig.from_dict(_with({("network", "noise_correlation"): 0.9,
                                       ("network", "critic_noise"): True,
                                       ("ppo", "exogenous_noise"): True}))
    assert cfg.variants == {"critic": {"state": False, "noise": True},
                            "exploration": {"correlation": 0.9, "exogenous": True}}
    # exogenous scoring without correlated noise changed nothing before, and still does not
    assert TrainConfig.from_dict(_with({("ppo", "exogenous_noise"): True})).variants == {}
    with pytest.raises(ValueError, match=r"variants\.critic\.noise needs correlated"):
        TrainConfig.from_dict(_with({("network", "critic_noise"): True}))


def test_a_flat_override_sets_the_variant_and_a_default_one_drops_it():
    cfg = TrainConfig.from_dict({**SMALL, "variants": {"exploration": {"correlation": 0.9}}})
    assert cfg.override(**{"network.noise_correlation": 0.5}).variants["exploration"] == {
        "correlation": 0.5, "exogenous": False}
    assert cfg.override(**{"network.noise_correlation": 0.0}).variants == {}
    assert cfg.override(**{"variants.exploration.exogenous": True}).variants[
        "exploration"]["exogenous"] is True
    # the caller's tables are left alone (translate_legacy itself works in place)
    data = _with({("network", "residual_kp"): 5.0})
    TrainConfig.from_dict(data)
    assert data["network"] == {"residual_kp": 5.0}
    sections = {"network": {"residual_kp": 5.0}}
    assert translate_legacy(sections, None) == {"residual": {"kp": 5.0}}
    assert sections == {"network": {}}


def test_unknown_names_keys_and_bad_values_are_refused_by_name():
    for variants, match in (({"residul": {}}, r"unknown variant 'residul'; known: \["),
                            ({"critic": {"stat": True}}, r"variants\.critic: unknown key"),
                            ({"critic": {"state": "yes"}},
                             r"variants\.critic\.state must be true or false"),
                            ({"critic": []}, r"variants\.critic must be a table"),
                            ({"critic_warmup": {"iterations": 2}},
                             r"variants\.critic_warmup\.iterations must be an integer from 1 "
                             r"to ppo\.iterations - 1 \(1\), got 2"),
                            ({"critic_warmup": {"iterations": 0}},
                             r"variants\.critic_warmup\.iterations must be an integer >= 1")):
        with pytest.raises(ValueError, match=match):
            TrainConfig.from_dict({**SMALL, "variants": variants})


def test_the_spec_is_canonical_and_only_policy_variants_travel_with_the_policy():
    v = Variants({"critic_warmup": {"iterations": 1}, "residual": {"kp": 3}})
    assert list(v.spec()) == [n for n in REGISTRY if n in v.spec()]
    assert v.spec()["residual"] == {"kp": 3, "pid": ""}
    assert v.policy_part().spec() == {"residual": {"kp": 3, "pid": ""}}
    assert "residual" in v and "critic" not in v and v.get("critic") is None
    empty = Variants()
    obs = torch.zeros(2, 3, 4)
    assert empty.base_law(None, obs) is None and empty.critic_size(None) == 0
    assert empty.noise_conditional(obs, obs) == (None, None)
    assert not empty.critic_only(0) and not empty.freezes_obs_norm(0)
    assert empty.state_dict() == {} and empty.update_stats() == {}


def _expected_variants(config: dict) -> dict:
    """The variant table the flat keys of a saved config mean, worked out by hand (a
    config saved after the refactor carries its table, complete)."""
    if config.get("variants"):
        return config["variants"]
    net, ppo = config.get("network", {}), config.get("ppo", {})
    out: dict = {}
    if net.get("residual_kp") or net.get("residual_pid"):
        out["residual"] = {"kp": net.get("residual_kp", 0.0), "pid": net.get("residual_pid", "")}
    if net.get("noise_correlation"):
        out["exploration"] = {"correlation": net["noise_correlation"],
                              "exogenous": ppo.get("exogenous_noise", False)}
    if net.get("critic_state") or net.get("critic_noise"):
        out["critic"] = {"state": net.get("critic_state", False),
                         "noise": net.get("critic_noise", False)}
    if ppo.get("critic_warmup_iterations"):
        out["critic_warmup"] = {"iterations": ppo["critic_warmup_iterations"]}
    if ppo.get("update_obs_norm") is False:
        out["frozen_obs_norm"] = {}
    if ppo.get("scale_rewards"):
        out["reward_scaling"] = {}
    if ppo.get("advantage_lambda") is not None:
        out["advantage_lambda"] = {"gae_lambda": ppo["advantage_lambda"]}
    return out


CHECKPOINTS = sorted(str(p.relative_to(ROOT)) for p in [
    *(ROOT / "controllers").glob("*/*.pt"), *(ROOT / "lab" / "runs").glob("*/checkpoint.pt")])


@pytest.mark.parametrize("path", CHECKPOINTS)
def test_the_config_saved_in_an_old_checkpoint_means_the_same(path):
    state = load_checkpoint(ROOT / path)
    cfg = TrainConfig.from_dict(state["config"])
    assert cfg.variants == _expected_variants(state["config"])
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    # the policy's own spec (flat keys of its network config) builds the same network
    policy = load_policy(state)
    for name in ("residual", "critic"):
        spec = policy.variants.spec().get(name)
        if name == "residual" and "derived_from" in state:
            # `gustctrl controllers smooth` set the filter after training, and says so
            assert spec.pop("smooth") is True
        assert spec == cfg.variants.get(name), name
    assert policy.variants.spec().get("exploration", {}).get("correlation") == \
        cfg.variants.get("exploration", {}).get("correlation")
    window = torch.zeros(1, policy.window, policy.obs_size)
    assert ("residual" in cfg.variants) == (policy.base_law(window) is not None)


def test_lab_configs_all_load():
    for path in sorted((ROOT / "lab" / "configs").glob("*.json")):
        TrainConfig.from_dict(json.loads(path.read_text()))


@dataclass
class _Counter(Variant):
    """A variant from outside the package: counts the iterations it saw in the curve."""

    name = "test_counter"
    step: int = 1
    seen: int = field(default=0, init=False)

    def update_stats(self) -> dict[str, float]:
        self.seen += self.step
        return {"counted": float(self.seen)}


def test_a_registered_variant_reaches_the_ppo_loop(tmp_path):
    register(_Counter)
    try:
        cfg = TrainConfig.from_dict({**SMALL, "variants": {"test_counter": {"step": 3}}})
        trainer = Trainer(cfg, tmp_path / "run")
        trainer.train()
        trainer.close()
        assert [row["counted"] for row in trainer.curve] == [3.0, 6.0]
        assert cfg.variants == {"test_counter": {"step": 3}}
        assert trainer.state()["config"]["variants"] == {"test_counter": {"step": 3}}
    finally:
        REGISTRY.pop("test_counter")
