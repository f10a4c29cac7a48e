"""Diffusion actor: schedules vs. the paper's closed forms, sampler bounds,
gradient flow, reproducibility, and the fast Mish."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from agents import DiffusionActor, diffusion_coefficients, make_beta_schedule, mish

torch.set_num_threads(1)


def test_vp_schedule_matches_eq32_by_hand() -> None:
    T, bmin, bmax = 4, 0.1, 10.0
    expected = [1.0 - math.exp(-bmin / T - (2 * t - 1) / (2 * T * T) * (bmax - bmin)) for t in range(1, T + 1)]
    np.testing.assert_allclose(make_beta_schedule("vp", T, bmin, bmax), expected, rtol=1e-12)
    # Spot value worked out on paper: t=1 exponent = -0.025 - 1/32*9.9 = -0.334375.
    assert make_beta_schedule("vp", T, bmin, bmax)[0] == pytest.approx(1 - math.exp(-0.334375), rel=1e-12)


def test_posterior_variance_formula_and_first_step_zero() -> None:
    for name in ("vp", "linear", "cosine"):
        betas = make_beta_schedule(name, 4)
        c = diffusion_coefficients(betas)
        abar, prod = [], 1.0
        for b in betas:
            prod *= 1.0 - b
            abar.append(prod)
        abar_prev = [1.0] + abar[:-1]
        expected = [(1 - abar_prev[i]) / (1 - abar[i]) * betas[i] for i in range(4)]
        np.testing.assert_allclose(c["alpha_bars"], abar, rtol=1e-12)
        np.testing.assert_allclose(c["posterior_variances"], expected, rtol=1e-12)
        assert c["posterior_variances"][0] == 0.0


def test_schedules_are_valid_variances() -> None:
    for name in ("vp", "linear", "cosine"):
        for T in (1, 2, 4, 10, 100, 1000):
            b = make_beta_schedule(name, T)
            assert b.shape == (T,) and np.all(b > 0) and np.all(b <= 0.999 + 1e-12), (name, T)
    # For T=1000 "linear" is DDPM's schedule, unscaled.
    np.testing.assert_allclose(make_beta_schedule("linear", 1000)[[0, -1]], [1e-4, 2e-2])


def test_invalid_arguments_name_the_field() -> None:
    with pytest.raises(ValueError, match="schedule.*'sigmoid'"):
        DiffusionActor(3, 2, schedule="sigmoid")
    with pytest.raises(ValueError, match="denoising_steps.*0"):
        DiffusionActor(3, 2, denoising_steps=0)
    with pytest.raises(ValueError, match="schedule"):
        make_beta_schedule("nope", 4)


@pytest.mark.parametrize("schedule", ["vp", "linear", "cosine"])
@pytest.mark.parametrize("T", [1, 2, 4, 10])
def test_sampler_output_within_bounds(schedule: str, T: int) -> None:
    torch.manual_seed(0)
    actor = DiffusionActor(6, 3, denoising_steps=T, schedule=schedule, action_low=-0.5, action_high=2.0)
    obs = torch.randn(512, 6) * 100.0  # large states push eps far from N(0, 1)
    with torch.no_grad():
        a = actor(obs)
    assert a.shape == (512, 3) and torch.isfinite(a).all()
    assert a.min() >= -0.5 and a.max() <= 2.0


@pytest.mark.parametrize("T", [1, 4])
def test_gradients_reach_every_parameter(T: int) -> None:
    torch.manual_seed(0)
    actor = DiffusionActor(5, 3, denoising_steps=T)
    # Small-ish inputs so the clamps stay inactive and every path carries gradient.
    actor(torch.randn(64, 5) * 0.1).sum().backward()
    for name, p in actor.named_parameters():
        assert p.grad is not None, name
        assert p.grad.abs().sum() > 0, name


def _textbook_chain(actor: DiffusionActor, obs: torch.Tensor, x0_bound: float, seed: int) -> torch.Tensor:
    """Algorithm 1 re-implemented with the concatenating reference network and the textbook eq. (39) formulas, every
    x0 estimate clamped to +-``x0_bound``: the chain's last x, before any output map."""
    B, A, T = obs.shape[0], actor.act_dim, actor.T
    betas = make_beta_schedule("vp", T)
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(B, A, generator=g)
    abar = np.cumprod(1 - betas)
    for t in range(T, 0, -1):
        eps = actor.eps_net(x, torch.full((B,), t), obs)
        ab, ab_prev, beta = abar[t - 1], (abar[t - 2] if t > 1 else 1.0), betas[t - 1]
        x0 = ((x - math.sqrt(1 - ab) * eps) / math.sqrt(ab)).clamp(-x0_bound, x0_bound)
        mu = math.sqrt(ab_prev) * beta / (1 - ab) * x0 + math.sqrt(1 - beta) * (1 - ab_prev) / (1 - ab) * x
        var = (1 - ab_prev) / (1 - ab) * beta
        x = mu + math.sqrt(var) * torch.randn(B, A, generator=g) if t > 1 else mu
    return x


def test_chain_matches_manual_reference() -> None:
    """The paper's sampler: the textbook chain with x0 clamped to the bounds, the output clamped too."""
    torch.manual_seed(0)
    actor = DiffusionActor(4, 2, denoising_steps=3, schedule="vp")
    obs = torch.randn(7, 4)
    expected = _textbook_chain(actor, obs, 1.0, seed=5).clamp(-1, 1)
    got = actor(obs, generator=torch.Generator().manual_seed(5))
    torch.testing.assert_close(got, expected, atol=1e-5, rtol=1e-5)


def test_tanh_output_is_the_chain_in_the_pre_image_squashed_into_the_bounds() -> None:
    """``output="tanh"``: the textbook chain with x0 clamped at +-3 and no final clamp, then the affine tanh map onto
    [low, high]."""
    torch.manual_seed(0)
    low, high = -0.5, 2.0
    actor = DiffusionActor(4, 2, denoising_steps=3, action_low=low, action_high=high, output="tanh")
    obs = torch.randn(7, 4)
    expected = low + (high - low) * (torch.tanh(_textbook_chain(actor, obs, 3.0, seed=5)) + 1) / 2
    got = actor(obs, generator=torch.Generator().manual_seed(5))
    torch.testing.assert_close(got, expected, atol=1e-5, rtol=1e-5)


def test_a_saturated_tanh_output_keeps_its_gradient_where_the_clamp_loses_it() -> None:
    """At T = 1 the action is the x0 estimate ``(x - sqrt(1 - abar) eps) / sqrt(abar)``.  With the noise predictor
    made a constant (its last layer's weight 0, its bias set from the chain's own draw of x) that estimate is 2 in
    every channel: the paper's clamp gives 1 and no gradient to the bias, tanh gives tanh(2) and the gradient
    ``-sqrt(1 - abar) / sqrt(abar) (1 - tanh(2)^2)`` per channel, worked by hand."""
    abar = 1.0 - make_beta_schedule("linear", 1)[0]
    x = torch.randn(1, 3, generator=torch.Generator().manual_seed(5))
    bias = (x[0] - math.sqrt(abar) * 2.0) / math.sqrt(1.0 - abar)
    obs = torch.randn(1, 5)
    grads = {}
    for output in ("clamp", "tanh"):
        torch.manual_seed(0)
        actor = DiffusionActor(5, 3, denoising_steps=1, schedule="linear", output=output)
        last = actor.eps_net.mid[3]
        with torch.no_grad():
            last.weight.zero_()
            last.bias.copy_(bias)
        out = actor(obs, generator=torch.Generator().manual_seed(5))
        out.sum().backward()
        grads[output] = (out.detach(), last.bias.grad.clone())
    out, grad = grads["clamp"]
    assert torch.all(out == 1.0) and torch.all(grad == 0.0)
    out, grad = grads["tanh"]
    torch.testing.assert_close(out, torch.full((1, 3), math.tanh(2.0)), atol=1e-5, rtol=0)
    expected = -math.sqrt(1.0 - abar) / math.sqrt(abar) * (1.0 - math.tanh(2.0) ** 2)
    torch.testing.assert_close(grad, torch.full((3,), expected), atol=1e-5, rtol=1e-4)
    with pytest.raises(ValueError, match="output.*'sigmoid'"):
        DiffusionActor(5, 3, output="sigmoid")


def test_seeded_reproducibility() -> None:
    torch.manual_seed(0)
    actor = DiffusionActor(5, 3, denoising_steps=4)
    obs = torch.randn(32, 5)
    a1 = actor(obs, generator=torch.Generator().manual_seed(123))
    a2 = actor(obs, generator=torch.Generator().manual_seed(123))
    a3 = actor(obs, generator=torch.Generator().manual_seed(124))
    assert torch.equal(a1, a2)
    assert not torch.equal(a1, a3)  # the chain really is stochastic


def test_fast_mish_matches_builtin_forward_and_backward() -> None:
    x = torch.cat([torch.linspace(-50, 50, 20001), torch.tensor([-1e4, -100.0, 100.0, 1e4, 0.0])])
    x1 = x.clone().requires_grad_()
    x2 = x.clone().requires_grad_()
    y1, y2 = mish(x1), F.mish(x2)
    y1.sum().backward()
    y2.sum().backward()
    assert torch.isfinite(y1).all() and torch.isfinite(x1.grad).all()
    torch.testing.assert_close(y1, y2, atol=1e-6, rtol=1e-6)
    torch.testing.assert_close(x1.grad, x2.grad, atol=1e-6, rtol=1e-6)
    # Against float64 ground truth as well, not just the builtin.
    xd = x.double()
    torch.testing.assert_close(
        y1.double(), xd * torch.tanh(torch.log1p(torch.exp(-xd.abs())) + xd.clamp(min=0)), atol=1e-6, rtol=1e-6
    )


def test_mish_without_gradients_takes_the_rational_form_and_matches_float64() -> None:
    # Large enough for the no-grad rational path; the extremes check the e^x clamp and both tails.
    x = torch.cat(
        [
            torch.linspace(-50, 50, 20001),
            torch.tensor([-1e4, -100.0, -87.0, -20.0, 0.0, 9.0, 19.99, 20.0, 20.01, 88.0, 100.0, 1e4]),
        ]
    )
    xd = x.double()
    truth = xd * torch.tanh(torch.log1p(torch.exp(-xd.abs())) + xd.clamp(min=0))
    with torch.no_grad():
        fast = mish(x)
    assert torch.isfinite(fast).all()
    torch.testing.assert_close(fast.double(), truth, atol=1e-6, rtol=1e-6)
    with_grad = mish(x.clone().requires_grad_())  # the composed form, as autograd needs it
    torch.testing.assert_close(fast, with_grad.detach(), atol=1e-6, rtol=1e-6)
    with torch.inference_mode():  # acting: the same values as under no_grad
        assert torch.equal(mish(x), fast)
    assert torch.isnan(mish(torch.full((5000,), float("nan")))).all()


def test_first_call_in_inference_mode_does_not_break_later_gradients() -> None:
    """The sampler caches the step embedding; made under act()'s inference mode it must still be
    usable (saved for backward) by a later update."""
    torch.manual_seed(0)
    actor = DiffusionActor(5, 3, denoising_steps=3)
    obs = torch.randn(8, 5)
    with torch.inference_mode():
        actor(obs, generator=torch.Generator().manual_seed(0))
    actor(obs, generator=torch.Generator().manual_seed(0)).sum().backward()
    assert all(p.grad is not None for p in actor.eps_net.time_mlp.parameters())


def test_per_dimension_bounds_and_bounds_from_a_loaded_state_dict() -> None:
    torch.manual_seed(0)
    obs = torch.randn(256, 4) * 100.0  # pushes samples to the bounds
    actor = DiffusionActor(4, 3, action_low=[-0.5, -1.0, 0.0], action_high=[0.5, 2.0, 0.1])
    with torch.no_grad():
        a = actor(obs, generator=torch.Generator().manual_seed(0))
    assert torch.all(a >= torch.tensor([-0.5, -1.0, 0.0])) and torch.all(a <= torch.tensor([0.5, 2.0, 0.1]))
    uniform = DiffusionActor(4, 3)  # [-1, 1]: clamps with scalars
    uniform.load_state_dict(actor.state_dict())  # ... until a state dict brings per-dimension bounds
    with torch.no_grad():
        assert torch.equal(uniform(obs, generator=torch.Generator().manual_seed(0)), a)
