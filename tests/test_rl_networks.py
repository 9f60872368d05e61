"""Tests of the actor-critic networks and the policy-owned observation statistics."""

from __future__ import annotations

import io
import warnings

import numpy as np
import onnxruntime
import pytest
import torch
from torch.distributions import Normal

from gustctrl.rl.config import NetworkConfig
from gustctrl.rl.networks import ActorCritic, SelfAttentionLayer
from gustctrl.rl.normalization import ObservationNormalizer
from gustctrl.rl.variants import Variants

torch.set_num_threads(1)
ENCODERS = ["transformer", "lstm", "mlp"]


def _policy(encoder="transformer", variants=None, **kw):
    torch.manual_seed(0)
    return ActorCritic(20, 12, NetworkConfig(encoder=encoder, **kw), variants=variants)


@pytest.mark.parametrize("encoder", ENCODERS)
def test_shapes_initial_std_and_near_zero_mean(encoder):
    p = _policy(encoder)
    x = torch.randn(64, 20, 12)
    a, logp, ent, v = p.get_action_and_value(x)
    assert a.shape == (64, 1) and logp.shape == ent.shape == v.shape == (64,)
    # The paper's initial std 1 of alpha_ddot: 0.1 in the normalised action space.
    assert torch.exp(p.actor_logstd).item() == pytest.approx(0.1)
    wide = ActorCritic(20, 12, NetworkConfig(encoder=encoder, init_action_std=10.0))
    assert torch.exp(wide.actor_logstd).item() == pytest.approx(1.0)
    assert p.action_mean(x).abs().max() < 0.1          # small last-layer init (CleanRL)
    expected = Normal(p.action_mean(x), 0.1).log_prob(a).sum(-1)
    torch.testing.assert_close(logp, expected)
    assert p(x).shape == (64, 1)


def test_paper_transformer_sizes():
    p = _policy()
    enc = p.encoder
    assert enc.out_size == 32 and len(enc.layers) == 2
    assert enc.layers[0].n_heads == 2 and enc.layers[0].d_head == 16
    hidden = [m.out_features for m in p.actor_mean if isinstance(m, torch.nn.Linear)]
    assert hidden == [32, 32, 1]
    assert [m.out_features for m in p.critic if isinstance(m, torch.nn.Linear)] == [32, 32, 1]


def test_forward_is_clipped_physical_mean():
    p = _policy()
    with torch.no_grad():
        p.actor_mean[-1].bias.fill_(3.0)        # mean far beyond the limit
    x = torch.randn(5, 20, 12)
    torch.testing.assert_close(p(x), torch.full((5, 1), 10.0))
    with torch.no_grad():
        p.actor_mean[-1].bias.fill_(0.25)
        p.actor_mean[-1].weight.zero_()
    torch.testing.assert_close(p(x), torch.full((5, 1), 2.5))


def test_attention_rows_sum_to_one_and_order_matters():
    layer = SelfAttentionLayer(32, 2, 64)
    att = layer.attention(torch.randn(3, 20, 32))
    assert att.shape == (3, 2, 20, 20)
    torch.testing.assert_close(att.sum(-1), torch.ones(3, 2, 20))
    p = _policy()
    x = torch.randn(4, 20, 12)
    # The positional encoding makes the belief depend on the order of the frames.
    assert not torch.allclose(p.action_mean(x), p.action_mean(x.flip(1)))


def test_normalizer_matches_numpy_over_batches():
    norm = ObservationNormalizer(3, clip=100.0)
    rng = np.random.default_rng(0)
    batches = [rng.normal([1, -2, 5], [0.5, 3, 0.1], size=(n, 3)) for n in (7, 50, 1, 200)]
    for b in batches:
        norm.update(b)
    allx = np.concatenate(batches)
    np.testing.assert_allclose(norm.mean.numpy(), allx.mean(0), rtol=1e-12)
    np.testing.assert_allclose(norm.var.numpy(), allx.var(0), rtol=1e-10)
    z = norm(torch.as_tensor(allx, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(z.mean(0), 0, atol=1e-5)
    np.testing.assert_allclose(z.std(0), 1, rtol=1e-4)
    with pytest.raises(ValueError, match="NaN or inf"):
        norm.update(np.array([[np.nan, 0, 0]]))
    assert norm.count.item() == len(allx)          # the refused batch changed nothing


def test_normalizer_clip_and_disabled():
    norm = ObservationNormalizer(2, clip=3.0)
    norm.update(np.array([[0.0, 0.0], [2.0, 2.0]]))
    assert norm(torch.tensor([[100.0, -100.0]])).tolist() == [[3.0, -3.0]]
    off = ObservationNormalizer(2, enabled=False)
    off.update(np.ones((4, 2)) * 7)
    x = torch.tensor([[5.0, 6.0]])
    assert torch.equal(off(x), x)


def test_statistics_travel_in_the_state_dict():
    p = _policy()
    p.normalizer.update(np.random.default_rng(1).normal(3.0, 2.0, size=(500, 12)))
    q = ActorCritic.from_spec(p.spec())
    x = torch.randn(6, 20, 12) * 2 + 3
    assert not torch.allclose(p.get_value(x), q.get_value(x))
    q.load_state_dict(p.state_dict())
    torch.testing.assert_close(p(x), q(x))
    torch.testing.assert_close(p.get_value(x), q.get_value(x))


def test_separate_critic_encoder_and_value_head_reset():
    p = _policy(shared_encoder=False)
    assert p.critic_encoder is not None
    x = torch.randn(8, 20, 12)
    actor_before, value_before = p.action_mean(x).clone(), p.get_value(x).clone()
    p.reset_value_head()
    torch.testing.assert_close(p.action_mean(x), actor_before)
    assert not torch.allclose(p.get_value(x), value_before)


def test_config_validation_names_the_field():
    with pytest.raises(ValueError, match="divisible"):
        ActorCritic(20, 12, NetworkConfig(d_model=30, n_heads=4))
    with pytest.raises(ValueError, match=r"network\.encoder"):
        ActorCritic(20, 12, NetworkConfig(encoder="gru"))
    with pytest.raises(ValueError, match="action_high"):
        ActorCritic(20, 12, action_low=1.0, action_high=-1.0)


@pytest.mark.parametrize("encoder", ENCODERS)
def test_onnx_export_with_symbolic_batch(encoder):
    p = _policy(encoder).eval()
    p.normalizer.update(np.random.default_rng(2).normal(1.0, 3.0, size=(100, 12)))
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(p, (torch.randn(2, 20, 12),), buf, dynamo=False,
                          input_names=["obs"], output_names=["alpha_ddot"],
                          dynamic_axes={"obs": {0: "batch"}, "alpha_ddot": {0: "batch"}})
    session = onnxruntime.InferenceSession(buf.getvalue())
    for batch in (1, 7):
        x = torch.randn(batch, 20, 12) * 3
        out = session.run(None, {"obs": x.numpy()})[0]
        np.testing.assert_allclose(out, p(x).detach().numpy(), atol=1e-5)


def test_critic_state_reaches_the_value_head_only():
    from gustctrl.envs.task import CRITIC_STATE_SIZE

    p = _policy(variants={"critic": {"state": True}})
    assert p.critic_state_size == CRITIC_STATE_SIZE
    x = torch.randn(8, 20, 12)
    s1, s2 = torch.zeros(8, CRITIC_STATE_SIZE), torch.randn(8, CRITIC_STATE_SIZE)
    assert not torch.allclose(p.get_value(x, s1), p.get_value(x, s2))
    noise = torch.randn(8, 1)
    a1, lp1, _, v1 = p.get_action_and_value(x, noise=noise, state=s1)
    a2, lp2, _, v2 = p.get_action_and_value(x, noise=noise, state=s2)
    torch.testing.assert_close(a1, a2)
    torch.testing.assert_close(lp1, lp2)
    assert not torch.allclose(v1, v2)
    with pytest.raises(ValueError, match="critic state"):
        p.get_value(x)
    with pytest.raises(ValueError, match="critic state"):
        p.get_value(x, s1[:, :3])
    # the variant rebuilds the head (and only the head)
    q = _policy()
    mean = q.action_mean(x).clone()
    q.variants = Variants({"critic": {"state": True}})
    q.reset_value_head()
    assert q.critic_state_size and q.get_value(x, s2).shape == (8,)
    torch.testing.assert_close(q.action_mean(x), mean)
    assert {id(t) for t in q.critic_parameters()} == {
        id(t) for n, t in q.named_parameters() if n.startswith("critic.")}
