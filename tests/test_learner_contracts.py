"""What the TD3-family learners promise beyond their update equations: a config error names its field and value,
seeds give distinct and reproducible streams, the documented defaults hold, a checkpoint resumes exactly (in
memory too), and Adam takes its first step of size lr.  Fast (mutation testing's subset)."""

import re

import numpy as np
import pytest
import torch

import agents.td3 as td3
from agents.buffer import ReplayBuffer
from agents.multi_agent import CTDETD3, IndependentTD3, SwarmActors, make_multi_agent
from agents.networks import MLPActor
from agents.td3 import TD3, TD3Config, make_gdmtd3, make_td3, make_transformer_td3

K, D, S, A = 3, 4, 5, 2  # UAVs, observation, global state and action sizes
SMALL = {"learning_starts": 0, "batch_size": 2, "actor_hidden": (8,), "critic_hidden": (8,)}


def mlp_actor(in_dim, out_dim):
    return MLPActor(in_dim, out_dim, (8,))


def multi(setting, seed=3, algo="td3", share=True, **changes):
    return make_multi_agent(setting, algo, K, D, S, A, seed=seed, share=share, overrides={**SMALL, **changes})


def observation(n, rng):
    return rng.normal(size=(n, S)), rng.normal(size=(n, K, D))


def flat_params(module):
    return torch.cat([p.detach().reshape(-1) for p in module.parameters()])


def demonstrations(n, rng):
    o, nxt = observation(n, rng), observation(n, rng)
    return o, rng.uniform(-1, 1, (n, K, A)), np.ones(n), nxt, np.zeros(n)


# ------------------------------------------------------------------ TD3Config validation
@pytest.mark.parametrize(
    "field, value, why",
    [
        ("gamma", -0.1, "must be in [0, 1]"),
        ("gamma", 1.01, "must be in [0, 1]"),
        ("tau", 0.0, "must be in (0, 1]"),
        ("tau", 1.5, "must be in (0, 1]"),
        ("actor_lr", 0.0, "must be > 0"),
        ("critic_lr", -1e-3, "must be > 0"),
        ("batch_size", 0, "must be an integer >= 1"),
        ("batch_size", True, "must be an integer >= 1"),
        ("policy_delay", 2.5, "must be an integer >= 1"),
        ("learning_starts", -1, "must be an integer >= 0"),
        ("critic_warmup", True, "must be an integer >= 0"),
        ("bc_decay_updates", 0.5, "must be an integer >= 0"),
        ("demo_fraction", 1.0, "must be in [0, 1)"),
        ("noise_scale", (1.0, -0.5), "must be a tuple of numbers >= 0"),
        ("noise_scale", (True,), "must be a tuple of numbers >= 0"),
        ("residual_scale", (-0.5,), "must be a tuple of numbers >= 0"),
        ("residual_shift", (-1.5,), "must be a tuple of numbers >= -1"),
        ("policy_noise", -0.1, "must be >= 0"),
        ("bc_weight", -1.0, "must be >= 0"),
        ("actor_hidden", (), "must be a non-empty tuple of positive ints"),
        ("critic_hidden", (8, 0), "must be a non-empty tuple of positive ints"),
        ("actor_hidden", (8, 1.5), "must be a non-empty tuple of positive ints"),
    ],
)
def test_a_bad_config_value_is_refused_naming_the_field_the_value_and_the_rule(field, value, why):
    with pytest.raises(ValueError, match=re.escape(f"TD3Config.{field}={value!r}: {why}")):
        TD3Config(**{field: value})


@pytest.mark.parametrize(
    "field, value",
    [
        ("gamma", 0.0),
        ("gamma", 1.0),
        ("tau", 1.0),
        ("actor_hidden", (1,)),
        ("residual_shift", (-1.0, -0.5)),  # a one-sided reach below the base
        ("noise_scale", (0, 2)),
        ("policy_noise", 0.0),
        ("learning_starts", 0),
        ("policy_delay", 1),
    ],
)
def test_the_ranges_edges_are_accepted(field, value):
    cfg = TD3Config(**{field: value})
    assert getattr(cfg, field) == (tuple(float(v) for v in value) if isinstance(value, tuple) else value)


# ------------------------------------------------------------------ Adam
def test_adams_first_step_moves_every_parameter_by_lr_times_the_gradients_sign():
    """Adam (Kingma & Ba 2015) at step 1: m_hat = g, v_hat = g^2, so the step is lr g / (|g| + eps)."""
    w = torch.nn.Parameter(torch.tensor([0.5, -2.0, 3.0]))
    opt = td3._adam([w], lr=0.01)
    w.grad = torch.tensor([4.0, -1e-3, 0.25])
    opt.step()
    g = torch.tensor([4.0, -1e-3, 0.25])
    torch.testing.assert_close(w.detach(), torch.tensor([0.5, -2.0, 3.0]) - 0.01 * g / (g.abs() + 1e-8))


def test_adam_steps_follow_kingma_and_bas_recursion_on_the_fused_fast_path_too():
    """Steps 2-4 run on the fast path (``_FusedAdam``): m = b1 m + (1 - b1) g, v = b2 v + (1 - b2) g^2,
    w -= lr (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps), worked in float64 beside it; a reload in between."""
    grads = [[4.0, -1e-3, 0.25], [-1.0, 2.0, 0.5], [3.0, 3.0, -0.1], [0.2, -4.0, 1.0]]
    lr, b1, b2, eps = 0.01, 0.9, 0.999, 1e-8
    w = torch.nn.Parameter(torch.tensor([0.5, -2.0, 3.0]))
    opt = td3._adam([w], lr=lr)
    ref, m, v = np.array([0.5, -2.0, 3.0]), np.zeros(3), np.zeros(3)
    for t, g in enumerate(grads, start=1):
        if t == 3:
            opt.load_state_dict(opt.state_dict())  # the fast path gathers its tensors again
        w.grad = torch.tensor(g)
        opt.step()
        g = np.array(g)
        m, v = b1 * m + (1 - b1) * g, b2 * v + (1 - b2) * g * g
        ref = ref - lr * (m / (1 - b1**t)) / (np.sqrt(v / (1 - b2**t)) + eps)
        np.testing.assert_allclose(w.detach().numpy(), ref, rtol=0, atol=1e-6)
        assert opt._lean is not None  # the next step takes the fast path
    assert float(opt.state[w]["step"]) == len(grads)


def test_without_the_fused_kernel_adam_falls_back_to_the_plain_update(monkeypatch):
    def no_fused(*args, **kwargs):
        raise RuntimeError("no fused Adam kernel here")

    monkeypatch.setattr(td3, "_FusedAdam", no_fused)
    w = torch.nn.Parameter(torch.tensor([1.0, 1.0]))
    opt = td3._adam([w], lr=0.05)
    assert type(opt) is torch.optim.Adam and opt.param_groups[0]["params"] == [w]
    w.grad = torch.tensor([2.0, -3.0])
    opt.step()
    torch.testing.assert_close(w.detach(), torch.tensor([0.95, 1.05]))


def test_a_shared_actor_takes_one_adam_step_per_update_not_one_per_uav():
    """One network for K UAVs has one optimiser: after its first actor step no weight moved more than lr."""
    agent = CTDETD3(K, D, S, A, mlp_actor, TD3Config(**{**SMALL, "policy_delay": 1, "actor_lr": 0.01}), seed=1)
    before = flat_params(agent.actors)
    rng = np.random.default_rng(0)
    batch = {
        "obs": torch.as_tensor(rng.normal(size=(4, S + K * D)), dtype=torch.float32),
        "action": torch.as_tensor(rng.uniform(-1, 1, (4, K * A)), dtype=torch.float32),
    }
    state, obs = agent._unpack(batch["obs"])
    agent.num_updates = 1  # past the (zero) critic warm-up: the Q term acts
    agent.actor_step(state, obs, batch["action"], range(K))
    moved = (flat_params(agent.actors) - before).abs()
    assert moved.max() <= 0.01 * (1 + 1e-5) and moved.max() > 0.009


def test_shared_actors_give_every_uav_the_same_parameters():
    actors = SwarmActors(mlp_actor, K, D, A, share=True)
    shared = actors.agent_parameters(0)
    for k in range(K):
        assert [id(p) for p in actors.agent_parameters(k)] == [id(p) for p in shared]
    own = SwarmActors(mlp_actor, K, D, A, share=False)
    assert not {id(p) for p in own.agent_parameters(0)} & {id(p) for p in own.agent_parameters(K - 1)}


# ------------------------------------------------------------------ seeds and streams
@pytest.mark.parametrize("setting", ["ctde", "independent"])
def test_different_seeds_give_different_learners_and_equal_seeds_the_same(setting):
    a, b, c = multi(setting, seed=1), multi(setting, seed=1), multi(setting, seed=2)
    obs = observation(1, np.random.default_rng(0))
    np.testing.assert_array_equal(a.act(obs, False), b.act(obs, False))
    assert not np.allclose(a.act(obs, False), c.act(obs, False))


def test_unshared_independent_learners_start_as_distinct_uavs():
    """Distinct seeds per UAV: K copies of one critic, actor or replay stream would be K clones."""
    agent = multi("independent", share=False)
    critics = [flat_params(learner.critic) for learner in agent.learners]
    actors = [flat_params(learner.actor) for learner in agent.learners]
    for i in range(K):
        for j in range(i):
            assert not torch.equal(critics[i], critics[j]) and not torch.equal(actors[i], actors[j])
    rows = [np.arange(8 * D, dtype=np.float32).reshape(8, D), np.zeros((8, A)), np.arange(8), np.zeros((8, D)), 0]
    for buffer in agent.buffers:
        buffer.add(*rows[:4], np.zeros(8))
    draws = [buffer.sample(16)["reward"].numpy() for buffer in agent.buffers]
    assert len({tuple(d) for d in draws}) == K


def _fill(agent, n, rng):
    for _ in range(n):
        o, nxt = observation(1, rng), observation(1, rng)
        agent.buffer.add(
            np.concatenate([o[0], o[1].reshape(1, -1)], 1), rng.uniform(-1, 1, (1, K * A)), rng.normal(size=1),
            np.concatenate([nxt[0], nxt[1].reshape(1, -1)], 1), [0.0],
        )  # fmt: skip


def test_ctde_replay_and_demonstration_draws_follow_the_learners_seed():
    draws = []
    for seed in (1, 1, 2):
        agent = CTDETD3(K, D, S, A, mlp_actor, TD3Config(**SMALL), seed=seed)
        rng = np.random.default_rng(5)
        _fill(agent, 20, rng)
        agent.add_demonstrations(*demonstrations(20, rng))
        draws.append((agent.buffer.sample(12)["reward"].numpy(), agent._demos.sample(12)["action"].numpy()))
    for part in range(2):
        np.testing.assert_array_equal(draws[0][part], draws[1][part])
        assert not np.array_equal(draws[0][part], draws[2][part])


def test_independent_demonstration_draws_follow_the_learners_seed():
    draws = []
    for seed in (1, 1, 2):
        agent = multi("independent", seed=seed)
        agent.add_demonstrations(*demonstrations(20, np.random.default_rng(5)))
        draws.append(agent._demos[0].sample(12)["action"].numpy())
    np.testing.assert_array_equal(draws[0], draws[1])
    assert not np.array_equal(draws[0], draws[2])


@pytest.mark.parametrize("setting", ["ctde", "independent"])
def test_warm_up_actions_are_reproducible_from_the_seed(setting):
    obs = observation(1, np.random.default_rng(0))
    a, b, c = (multi(setting, seed=s, learning_starts=10) for s in (4, 4, 5))
    for _ in range(3):
        x, y, z = a.act(obs, True), b.act(obs, True), c.act(obs, True)
        np.testing.assert_array_equal(x, y)
        assert not np.array_equal(x, z)


def test_ctde_evaluation_never_draws_from_the_training_stream():
    """A diffusion actor samples its chain in evaluation too: from the evaluation generator only."""
    agent = multi("ctde", algo="gdmtd3", denoising_steps=2)
    before = agent.generator.get_state()
    agent.act(observation(2, np.random.default_rng(0)), explore=False)
    assert torch.equal(agent.generator.get_state(), before)


# ------------------------------------------------------------------ defaults and factories
def test_independent_td3_defaults_share_one_learner_seeded_zero_with_one_update_per_step():
    seeds = []

    def make_learner(in_dim, act_dim, seed):
        seeds.append(seed)
        return make_td3(in_dim, act_dim, TD3Config(**SMALL), seed=seed)

    agent = IndependentTD3(K, D, S, A, make_learner, TD3Config(**SMALL))
    assert seeds == [0] and len(agent.learners) == 1 and agent.learners[0].obs_dim == D + K
    assert agent.schedules[0].due(5) == 5


def test_td3_and_the_transformer_factory_default_to_seed_zero():
    cfg = TD3Config(**SMALL)
    torch.testing.assert_close(
        flat_params(TD3(3, 2, MLPActor(3, 2, (8,)), cfg).critic),
        flat_params(TD3(3, 2, MLPActor(3, 2, (8,)), cfg, seed=0).critic),
    )
    kw = dict(num_tokens=2, token_dim=3, global_dim=1, config=cfg)
    torch.testing.assert_close(
        flat_params(make_transformer_td3(7, 4, **kw).actor), flat_params(make_transformer_td3(7, 4, seed=0, **kw).actor)
    )


def test_the_transformer_factory_builds_the_asked_encoder_with_the_given_config():
    cfg = TD3Config(**SMALL)
    agent = make_transformer_td3(7, 4, 2, 3, 1, config=cfg, d_model=16, num_layers=1, nhead=4)
    assert agent.cfg is cfg
    layers = [m for m in agent.actor.modules() if isinstance(m, torch.nn.TransformerEncoderLayer)]
    assert len(layers) == 1 and layers[0].self_attn.num_heads == 4 and layers[0].self_attn.embed_dim == 16


def test_td3_critics_take_layer_norm_when_asked_and_its_targets_take_no_gradient():
    plain = make_td3(3, 2, TD3Config(**SMALL))
    normed = make_td3(3, 2, TD3Config(**SMALL, critic_layer_norm=True))
    assert not any(isinstance(m, torch.nn.LayerNorm) for m in plain.critic.modules())
    assert sum(isinstance(m, torch.nn.LayerNorm) for m in normed.critic.modules()) == 2  # one per hidden, twin
    for target in (plain.actor_target, plain.critic_target):
        assert not any(p.requires_grad for p in target.parameters())


# ------------------------------------------------------------------ errors name the learner and the shape
@pytest.mark.parametrize("setting, name", [("ctde", "CTDETD3"), ("independent", "IndependentTD3")])
def test_bad_input_names_the_learner_and_the_shape_it_got(setting, name):
    with pytest.raises(ValueError, match=f"^{name}: updates_per_step=0.0 must be"):
        multi(setting, updates_per_step=0)
    agent = multi(setting)
    with pytest.raises(ValueError, match=re.escape(f"obs must have shape ([B,] {K}, {D}), got (2, {D + 1})")):
        agent.act((np.zeros(S), np.zeros((2, D + 1))), False)
    empty = (np.zeros((0, S)), np.zeros((0, K, D)))
    with pytest.raises(ValueError, match=f"^{name}.add_demonstrations: no transitions given$"):
        agent.add_demonstrations(empty, np.zeros((0, K, A)), np.zeros(0), empty, np.zeros(0))


# ------------------------------------------------------------------ behaviour cloning switches
@pytest.mark.parametrize("setting", ["ctde", "independent"])
def test_bc_weight_without_demonstrations_is_plain_td3(setting):
    agent = multi(setting, bc_weight=0.5, policy_delay=1)
    rng = np.random.default_rng(1)
    info = {}
    for _ in range(3):
        o, nxt = observation(1, rng), observation(1, rng)
        info = agent.observe(o, agent.act(o, True), [1.0], nxt, [0.0], [0.0])
    assert "actor_loss" in info and "bc_loss" not in info


@pytest.mark.parametrize("setting", ["ctde", "independent"])
def test_a_bc_weight_below_one_still_clones(setting):
    agent = multi(setting, bc_weight=0.5, policy_delay=1)
    rng = np.random.default_rng(1)
    agent.add_demonstrations(*demonstrations(4, rng))
    o, nxt = observation(1, rng), observation(1, rng)
    info = agent.observe(o, agent.act(o, True), [1.0], nxt, [0.0], [0.0])
    assert info["bc_loss"] > 0


def test_ctde_demonstrations_take_the_team_reward_per_uav_and_store_its_mean():
    agent = multi("ctde")
    o, act, _, nxt, done = demonstrations(2, np.random.default_rng(2))
    agent.add_demonstrations(o, act, np.array([[1.0, 2.0, 3.0], [4.0, 4.0, 4.0]]), nxt, done[:, None])
    np.testing.assert_array_equal(agent._demos.rows()[2], [2.0, 4.0])
    np.testing.assert_array_equal(agent._demos.rows()[4], [0.0, 0.0])


# ------------------------------------------------------------------ checkpoints
def _step(agent, obs, t):
    a = agent.act(obs[t], True)
    agent.observe(obs[t], a, [1.0], obs[t + 1], [0.0], [0.0])
    return a


@pytest.mark.parametrize("setting", ["ctde", "independent"])
@pytest.mark.parametrize("through_file", [False, True], ids=["in_memory", "file"])
def test_a_resumed_learner_takes_the_same_actions_step_for_step(setting, through_file, tmp_path):
    """A third of an update per env step, saved while a part of an update is owed, then five more steps: the
    schedule's credit, the optimiser's moments (not shared with the source: torch would keep its tensors) and the
    streams all come back."""
    rng = np.random.default_rng(9)
    obs = [observation(1, rng) for _ in range(14)]
    agent = multi(setting, updates_per_step=1 / 3, policy_delay=1, exploration_noise=0.2)
    for t in range(8):  # ctde schedules from its second row, independent from its first: 7 and 8 rows, both owing
        _step(agent, obs, t)
    assert agent.num_updates > 0 and 0 < (agent.schedule if setting == "ctde" else agent.schedules[0]).credit
    sd = agent.state_dict(include_buffer=True)
    if through_file:
        torch.save(sd, tmp_path / "ckpt.pt")
        sd = torch.load(tmp_path / "ckpt.pt", weights_only=False)
    resumed = multi(setting, updates_per_step=1 / 3, policy_delay=1, exploration_noise=0.2)
    resumed.load_state_dict(sd)
    for t in range(8, 13):
        np.testing.assert_array_equal(_step(agent, obs, t), _step(resumed, obs, t))
        assert resumed.num_updates == agent.num_updates


def test_an_independent_checkpoint_from_before_fractional_ratios_owes_no_update():
    agent = multi("independent", updates_per_step=0.5)
    old = agent.state_dict()
    del old["update_schedules"]
    agent.schedules[0].due(1)  # half an update owed before the load
    agent.load_state_dict(old)
    assert agent.schedules[0].credit == 0


def test_an_independent_checkpoint_with_its_replay_does_not_store_the_demonstrations_twice():
    agent = multi("independent")
    agent.add_demonstrations(*demonstrations(4, np.random.default_rng(3)))
    resumed = multi("independent")
    resumed.load_state_dict(agent.state_dict(include_buffer=True))
    assert len(resumed.buffers[0]) == len(agent.buffers[0]) == 4 * K
    fresh = multi("independent")
    fresh.load_state_dict(agent.state_dict())  # without its replay: it restarts with the demonstrations
    assert len(fresh.buffers[0]) == 4 * K


@pytest.mark.parametrize("make", ["td3", "ctde"])
def test_a_checkpoint_restores_the_saved_learners_evaluation_seed(make):
    build = {
        "td3": lambda seed: make_gdmtd3(3, 2, TD3Config(**SMALL), seed=seed, denoising_steps=2),
        "ctde": lambda seed: multi("ctde", seed=seed),
    }[make]
    source, target = build(7), build(3)
    target.load_state_dict(source.state_dict())
    assert target.eval_generator.initial_seed() == source.eval_generator.initial_seed()
    assert target.eval_generator.initial_seed() != build(3).eval_generator.initial_seed()


@pytest.mark.parametrize("learner", ["td3", "sac", "ppo"])
def test_loading_a_live_learners_state_shares_no_optimiser_state_with_it(learner):
    from agents.registry import make_agent

    agent = make_agent(learner, 3, 2, seed=0)
    core = getattr(agent, "learner", agent)
    opts = [v for v in vars(core).values() if isinstance(v, torch.optim.Optimizer)]
    assert opts
    w = [p for o in opts for g in o.param_groups for p in g["params"]]
    for p in w:
        p.grad = torch.ones_like(p)
    for o in opts:
        o.step()
    clone = make_agent(learner, 3, 2, seed=0)
    clone.load_state_dict(agent.state_dict())
    clone_opts = [v for v in vars(getattr(clone, "learner", clone)).values() if isinstance(v, torch.optim.Optimizer)]
    source = {t.data_ptr() for o in opts for st in o.state.values() for t in st.values() if torch.is_tensor(t)}
    copied = {t.data_ptr() for o in clone_opts for st in o.state.values() for t in st.values() if torch.is_tensor(t)}
    assert copied and not source & copied


# ------------------------------------------------------------------ device placement (where a GPU exists)
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_every_tensor_of_a_learner_lives_on_its_device():
    cfg = TD3Config(**SMALL, noise_scale=(1.0, 0.5), residual_scale=(1.0, 0.5), bc_in_reach=True)
    for agent in (make_td3(3, 2, cfg, device="cuda"), CTDETD3(K, D, S, A, mlp_actor, cfg, device="cuda")):
        assert agent.noise_scale.device.type == agent.bc_reach.device.type == "cuda"
        assert all(p.device.type == "cuda" for p in agent.critic.parameters())
    buffer = ReplayBuffer.from_state_dict(ReplayBuffer(3, 2, 4).state_dict(), "cuda")
    assert buffer.device.type == "cuda"


def test_replace_demonstrations_swaps_the_cloning_set_and_leaves_the_replay_buffer():
    """Self-imitation's step: the agent's own best rows become the whole cloning set; the replay buffer, which
    holds them already, gains nothing."""
    from agents.registry import make_agent

    agent = make_agent("td3", 3, 2, seed=0, overrides=SMALL)
    rng = np.random.default_rng(6)

    def rows(n):
        return (
            rng.normal(size=(n, 3)),
            rng.uniform(-1, 1, (n, 2)),
            rng.normal(size=n),
            rng.normal(size=(n, 3)),
            np.ones(n),
        )

    first, second = rows(5), rows(3)
    agent.add_demonstrations(*first)
    agent.replace_demonstrations(*second)
    assert len(agent.buffer) == 5
    np.testing.assert_allclose(agent.buffer.rows()[1], first[1].astype(np.float32))
    assert len(agent.demos) == 3
    for got, want in zip(agent.demos.rows()[:3], second[:3]):
        np.testing.assert_allclose(got, np.asarray(want, dtype=np.float32))
    with pytest.raises(ValueError, match=r"^OffPolicyAgent.replace_demonstrations: no transitions given$"):
        agent.replace_demonstrations(np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0), np.zeros((0, 3)), np.zeros(0))
