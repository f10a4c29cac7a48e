"""The training loop: config -> env -> agent -> episodes -> logs, evaluations, checkpoints.

A run folder holds ``config.json`` (the resolved config), ``progress.csv`` (one
row per training episode: the episode's figures, then the learner's update
metrics averaged over the updates run during the episode, empty where the
algorithm has no such metric or no update ran), ``eval.csv`` (one row per periodic evaluation),
``checkpoint.pt`` and, when tensorboard is installed, ``tensorboard/``.
Resuming restores the agent, its counters and RNG states from the checkpoint
and cuts the logs back to the checkpoint's episode, so a killed run loses at
most the episodes since its last checkpoint and never a log row before it.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from agents.base import UPDATE_METRICS
from agents.checkpoint import atomic_save, load_checkpoint
from agents.multi_agent import make_multi_agent
from agents.registry import make_agent
from swarm_env import FlatSwarmEnv
from swarm_env.array_env import SwarmArrayEnv
from swarm_env.simulator import state_layout
from swarm_env.vector import SwarmArrayVectorEnv, SwarmVectorEnv
from train.config import TEACHER_SOURCES, ConfigError, TrainConfig, from_mapping, resolved
from train.evaluate import EVAL_SEED_BASE, evaluate, evaluate_batched, summarise
from train.logs import CsvLog, Scalars, read_json, write_json

EPISODE_COLUMNS = (
    "episode",
    "env_steps",
    "updates",
    "reward",
    "secrecy_rate",
    "energy_j",
    "penalty",
    "collisions",
    "out_of_area",
    "wall_time_s",
    "updates_per_s",
)
# A fixed superset of every learner's update metrics, after the episode figures:
# one schema for every algorithm, so runs compare and resume alike.
PROGRESS_COLUMNS = EPISODE_COLUMNS + UPDATE_METRICS
EVAL_COLUMNS = ("episode", "secrecy_rate", "secrecy_rate_std", "energy_j", "energy_j_std", "reward", "reward_std")
CHECKPOINT = "checkpoint.pt"
WARM_UP_BAR = "{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}, warm-up: no estimate yet{postfix}]"


def episode_seed(seed: int, episode: int) -> int:
    """Seed of training episode ``episode`` of a run seeded ``seed`` (below EVAL_SEED_BASE)."""
    return seed * 1_000_003 + episode


def token_layout(num_uavs: int) -> tuple[int, int, int]:
    """Flat state = K UAV positions (3 each) then the eavesdropper's x-y (2)."""
    return (num_uavs, 3, 2)


def make_env(cfg: TrainConfig, evaluation: bool = False):
    """The env of ``cfg.setting``.

    flat: training collects from :class:`SwarmVectorEnv` with ``cfg.num_envs``
    envs (equal, step for step, to that many :class:`FlatSwarmEnv` s), evaluation
    uses one :class:`FlatSwarmEnv`.  Multi-agent settings: the per-UAV
    :class:`SwarmArrayEnv`, or :class:`SwarmArrayVectorEnv` for ``num_envs > 1``.  Evaluation envs always pay the team reward, so every
    setting reports the same figure, and fly ``cfg.eval_episode_length`` slots.
    """
    swarm = cfg.evaluation_swarm_config() if evaluation else cfg.swarm_config()
    if cfg.setting == "flat":
        return FlatSwarmEnv(swarm) if evaluation else SwarmVectorEnv(swarm, num_envs=cfg.num_envs)
    if not evaluation and cfg.num_envs > 1:
        return SwarmArrayVectorEnv(swarm, num_envs=cfg.num_envs)
    return SwarmArrayEnv(swarm, reward_mode="shared" if evaluation else cfg.reward)


_TOTALS = ("reward", "secrecy_rate", "energy_j", "penalty", "collisions", "out_of_area")


class UpdateMetrics:
    """Pools the mean metrics that ``agent.observe`` returns into the mean over all the updates.

    Each call's means are weighted by the number of updates behind each of them:
    ``info.counts`` where the agent gives it (:class:`agents.base.MeanMetrics`: TD3's
    delayed ``actor_loss`` is over fewer updates than ``critic_loss``), otherwise the
    number of updates the call ran.
    """

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.counts: dict[str, int] = {}

    def add(self, info: Mapping[str, float], updates: int) -> None:
        counts = getattr(info, "counts", {})
        for key, value in info.items():
            n = counts.get(key, max(updates, 1))
            self.sums[key] = self.sums.get(key, 0.0) + float(value) * n
            self.counts[key] = self.counts.get(key, 0) + n

    def means(self) -> dict[str, float]:
        return {k: self.sums[k] / self.counts[k] for k in self.sums if self.counts[k] > 0}


def make_shield(cfg: TrainConfig):
    """The run's :class:`swarm_env.controllers.shield.CollisionShield` (``cfg.shield`` m of clearance), or None."""
    if cfg.shield is None:
        return None
    from swarm_env.controllers.shield import CollisionShield

    return CollisionShield(cfg.swarm_config(), cfg.shield)


def evaluation_policy(agent, cfg: TrainConfig):
    """The policy every evaluation of a ``cfg`` run flies: the agent's deterministic action, with the run's
    collision shield after it where ``cfg.shield`` asks for one."""
    policy = lambda obs: agent.act(obs, explore=False)  # noqa: E731
    shield = make_shield(cfg)
    return policy if shield is None else shield.wrap(policy)


def evaluate_trained(
    run_dir: str | Path, episodes: int, seed_base: int = EVAL_SEED_BASE, cfg: TrainConfig | None = None
) -> list[dict[str, float]]:
    """The per-episode figures (:func:`swarm_env.evaluation.run_episode`) of the run in ``run_dir`` flying
    :func:`evaluation_policy` on ``episodes`` episodes seeded ``seed_base + i``, its evaluation noise and planner
    restarted first; ``cfg`` defaults to the run's saved config (agent options that only shape the deployment,
    such as ``plan_eval_refine_steps``, may differ).  A policy that plans on the reward model flies its episodes
    in lockstep in one vector env (:func:`swarm_env.evaluation.evaluate_batched`), so its planner plans them all
    in one call a slot: the main job's mission, 20 episodes refined 100 steps, took 45 s on one core alone, where
    one episode at a time takes about 53 s an episode."""
    cfg = cfg if cfg is not None else load_run_config(run_dir)
    env, agent, _ = load_trained(run_dir, cfg)
    return evaluate_agent(agent, cfg, episodes, seed_base, env)


def evaluate_agent(
    agent, cfg: TrainConfig, episodes: int, seed_base: int = EVAL_SEED_BASE, env=None
) -> list[dict[str, float]]:
    """:func:`evaluate_trained` for an agent in hand (``cfg``'s, evaluated on ``env``, default a fresh evaluation
    env of ``cfg``): its evaluation noise and planner restarted first (every evaluation: its figures then depend
    only on the parameters, and the training streams are never touched), then its episodes, in lockstep where it
    plans."""
    getattr(agent, "seed_evaluation", lambda: None)()
    policy = evaluation_policy(agent, cfg)
    if getattr(agent, "eval_planner", None) is None or cfg.shield is not None or episodes < 1:
        return evaluate(env if env is not None else make_env(cfg, evaluation=True), policy, episodes, seed_base)
    swarm = cfg.evaluation_swarm_config()
    vector = SwarmVectorEnv(swarm, episodes) if cfg.setting == "flat" else SwarmArrayVectorEnv(swarm, episodes)
    return evaluate_batched(vector, policy, seed_base)


def collect_episodes(env, agent, seeds: list[int], shield=None) -> tuple[dict[str, np.ndarray], int, dict[str, float]]:
    """Run one episode in every env of ``env`` (a vector env with ``len(seeds)`` envs, or a
    single multi-agent env and one seed), exploring and feeding the agent; with ``shield`` (a
    :class:`swarm_env.controllers.shield.CollisionShield`) the action flown and stored is the shielded one.

    Returns per-env sums ``(B,)`` of the team reward and the info figures, the slot count,
    and the mean of each update metric over the updates run meanwhile (``{}`` if none ran).
    """
    obs, _ = env.reset(seed=seeds if hasattr(env, "num_envs") else seeds[0])  # vector envs take B seeds
    totals = {k: np.zeros(len(seeds)) for k in _TOTALS}
    metrics = UpdateMetrics()
    steps, done = 0, False
    while not done:
        action = agent.act(obs, explore=True)
        if shield is not None:
            action = shield.filter_observation(obs, action)
        next_obs, reward, terminated, truncated, info = env.step(action)
        updates_before = agent.num_updates
        update_info = agent.observe(obs, action, reward, next_obs, terminated, truncated)
        if update_info:
            metrics.add(update_info, agent.num_updates - updates_before)
        obs, done = next_obs, bool(np.all(np.logical_or(terminated, truncated)))
        totals["reward"] += info["team_reward"]
        for key in _TOTALS[1:]:
            totals[key] += info[key]
        steps += 1
    return totals, steps, metrics.means()


#: SwarmConfig fields that only weigh the reward of eq. (20) (a residual's base may differ in them).
REWARD_WEIGHT_FIELDS = ("secrecy_weight", "energy_weight", "collision_penalty", "out_of_area_penalty", "speed_penalty")


def load_base_policy(run_dir: str | Path, cfg: TrainConfig):
    """The clone of the ``--algo dagger`` run in ``run_dir``, frozen (:class:`agents.residual.FrozenPolicy`): the
    base of ``cfg``'s residual actor.  ConfigError where that run is not a DAgger run of ``cfg``'s setting,
    env and observation (the reward's weights, :data:`REWARD_WEIGHT_FIELDS`, may differ), or holds one network
    per UAV."""
    from agents.residual import FrozenPolicy

    base_cfg = load_run_config(run_dir)
    if base_cfg.algo != "dagger":
        raise ConfigError(f"residual_base {run_dir}: a --algo dagger run is needed, it is {base_cfg.algo!r}")
    # The reward's weights change what the fine-tune is paid, not what the base reads: they may differ.
    weights = {name: 0.0 for name in REWARD_WEIGHT_FIELDS}
    mine, theirs = cfg.swarm_config().replace(**weights), base_cfg.swarm_config().replace(**weights)
    if (base_cfg.setting == "flat") != (cfg.setting == "flat") or mine != theirs:
        raise ConfigError(
            f"residual_base {run_dir}: its setting {base_cfg.setting!r} and env {theirs.to_dict()} must match "
            f"this run's {cfg.setting!r} and env (the base reads the actor's own inputs)"
        )
    from agents.registry import parse_overrides

    state = load_checkpoint(Path(run_dir) / CHECKPOINT, map_location="cpu")["agent"]
    hidden = parse_overrides("dagger", base_cfg.agent)[0].hidden
    try:
        return FrozenPolicy.from_dagger_state(state, hidden)
    except (KeyError, RuntimeError, ValueError) as exc:
        raise ConfigError(f"residual_base {run_dir}: {exc}") from exc


def base_policy(cfg: TrainConfig, env):
    """The frozen base of ``cfg``'s residual actor: the zero action, the env's hold action
    (:func:`swarm_env.flat.hold_action`) or the clone of a DAgger run folder (:func:`load_base_policy`)."""
    from agents.residual import FixedPolicy, ZeroPolicy

    if cfg.residual_base == "zero":
        if cfg.setting != "flat":  # the multi-agent env's actors act UAV by UAV
            return ZeroPolicy(env.act_dim)
        return ZeroPolicy(getattr(env, "single_action_space", env.action_space).shape[-1])
    if cfg.residual_base == "hold":
        from swarm_env.flat import hold_action

        return FixedPolicy(functools.partial(hold_action, config=cfg.swarm_config()))
    return load_base_policy(cfg.residual_base, cfg)


def build_agent(cfg: TrainConfig, env):
    """The agent for ``cfg`` on ``env``'s spaces (errors are ConfigErrors)."""
    base = None if cfg.residual_base is None else base_policy(cfg, env)
    try:
        if cfg.algo in ("dagger", "apg"):
            return _dagger(cfg, env)
        if cfg.setting != "flat":
            from agents.registry import parse_overrides

            agent_cfg = parse_overrides(cfg.algo, cfg.agent)[0]
            model = None
            if getattr(agent_cfg, "model_weight", 0.0) > 0:
                from swarm_env.reward_model import FormationRewardModel

                model = FormationRewardModel(cfg.swarm_config(), seed=cfg.seed)
            return make_multi_agent(
                cfg.setting,
                cfg.algo,
                env.num_agents,
                env.obs_dim,
                env.state_dim,
                env.act_dim,
                seed=cfg.seed,
                overrides=cfg.agent,
                share=cfg.share,
                per_agent_reward=cfg.reward == "difference",
                base=base,
                critic_layout=state_layout(env.config) if cfg.setting == "ctde" else None,
                planner=slot_planner(cfg, agent_cfg),
                model=model,
            )
        obs_space = getattr(env, "single_observation_space", env.observation_space)
        act_space = getattr(env, "single_action_space", env.action_space)
        return make_agent(
            cfg.algo,
            obs_space.shape[0],
            act_space.shape[0],
            seed=cfg.seed,
            overrides=cfg.agent,
            token_layout=token_layout(env.config.num_uavs),
            base=base,
            critic_layout=state_layout(env.config),
        )
    except ValueError as exc:
        raise ConfigError(f"agent: {exc}") from exc


def _dagger(cfg: TrainConfig, env):
    """DAgger on the run's teacher (``cfg.teacher``: the end-fire demonstrator or the E-null one),
    labelled from the flat state or, in the multi-agent settings, from each UAV's own observation; with no
    critic, ``ctde`` and ``independent`` are the same learner (shared or separate networks)."""
    from agents.dagger import DAgger
    from agents.registry import parse_overrides

    agent_cfg, _ = parse_overrides(cfg.algo, cfg.agent)
    demonstrator = cfg.make_demonstrator()
    if cfg.algo == "apg":
        from agents.apg import APG
        from swarm_env.reward_model import FormationRewardModel

        obs_space = getattr(env, "single_observation_space", env.observation_space)
        act_space = getattr(env, "single_action_space", env.action_space)
        return APG(
            obs_space.shape[0],
            act_space.shape[0],
            demonstrator.act_on_states,
            FormationRewardModel(cfg.swarm_config(), seed=cfg.seed),
            agent_cfg,
            seed=cfg.seed,
        )
    if cfg.setting == "flat":
        obs_space = getattr(env, "single_observation_space", env.observation_space)
        act_space = getattr(env, "single_action_space", env.action_space)
        model = None
        if agent_cfg.model_weight > 0:
            from swarm_env.reward_model import FormationRewardModel

            model = FormationRewardModel(cfg.swarm_config(), seed=cfg.seed)
        return DAgger(
            obs_space.shape[0],
            act_space.shape[0],
            demonstrator.act_on_states,
            agent_cfg,
            seed=cfg.seed,
            model=model,
            planner=slot_planner(cfg, agent_cfg),
        )
    if agent_cfg.network == "set":
        if agent_cfg.plan_candidates > 0:
            raise ConfigError("agent.plan_candidates > 0 is built for DAgger's MLP networks, not network='set'")
        return _set_dagger(cfg, env, agent_cfg)
    return DAgger(
        env.obs_dim,
        env.act_dim,
        demonstrator.act_on_observations,
        agent_cfg,
        seed=cfg.seed,
        num_agents=env.num_agents,
        share=cfg.share,
        planner=slot_planner(cfg, agent_cfg),
    )


def slot_planner(cfg: TrainConfig, agent_cfg):
    """The :class:`agents.planner.SlotPlanner` of the agent options ``plan_candidates`` / ``plan_refine_steps`` /
    ``plan_eval_refine_steps`` / ``plan_refine_lr`` / ``plan_eval_refine_lr`` / ``plan_refine_vertical`` (seeded from the
    run), or None where ``plan_candidates`` is 0."""
    if getattr(agent_cfg, "plan_candidates", 0) <= 0:
        return None
    from agents.planner import SlotPlanner, SlotPlannerConfig

    deployed = agent_cfg.plan_eval_refine_steps
    options = SlotPlannerConfig(
        agent_cfg.plan_candidates,
        agent_cfg.plan_refine_steps,
        agent_cfg.plan_refine_lr,
        seed=cfg.seed,
        eval_refine_steps=None if deployed < 0 else deployed,
        eval_refine_lr=agent_cfg.plan_eval_refine_lr,
        refine_vertical=getattr(agent_cfg, "plan_refine_vertical", True),
        clip_vertical=getattr(agent_cfg, "plan_clip_vertical", False),
    )
    try:
        return SlotPlanner(cfg.swarm_config(), options)
    except ValueError as exc:
        raise ConfigError(f"agent.plan_candidates: {exc}") from exc


def _set_dagger(cfg: TrainConfig, env, agent_cfg):
    """DAgger with the any-K deep-sets policy (:class:`agents.set_policy.SetDAgger`): the observation cut into
    own features and other-UAV tokens by :func:`swarm_env.entities.split_observation`, labelled by the teacher
    built at the size of each observation (``env.num_uavs`` and every one of ``cfg.sizes``)."""
    from agents.set_policy import SetDAgger
    from swarm_env.entities import TOKEN_DIM, own_dim, split_observation

    swarm = cfg.swarm_config()
    e, kind = swarm.num_eavesdroppers, swarm.observation
    sizes = {swarm.num_uavs, *cfg.sizes}
    if not cfg.share:
        raise ConfigError("agent.network='set' is one policy shared by every UAV: it takes share=True")
    if swarm.eavesdropper_counts:  # the mask ends the observation, which split_observation does not cut out
        raise ConfigError(
            "agent.network='set' does not read the present-eavesdropper mask: env.eavesdropper_counts must be "
            f"empty, got {swarm.eavesdropper_counts!r}"
        )
    if max(sizes) > agent_cfg.max_agents:
        raise ConfigError(
            f"a swarm of {max(sizes)} UAVs exceeds agent.max_agents={agent_cfg.max_agents} of agent.network='set'"
        )
    teachers = {k: cfg.make_demonstrator(k) for k in sizes}

    def expert(observations: np.ndarray) -> np.ndarray:
        k = observations.shape[-2]
        if k not in teachers:
            raise ValueError(f"no teacher for a swarm of {k} UAVs (this run's sizes: {sorted(teachers)})")
        return teachers[k].act_on_observations(observations)

    def split(observations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return split_observation(observations, e, kind)

    return SetDAgger(own_dim(e, kind), TOKEN_DIM, env.act_dim, expert, split, agent_cfg, seed=cfg.seed)


def load_run_config(run_dir: str | Path) -> TrainConfig:
    """The :class:`TrainConfig` saved in a run folder."""
    path = Path(run_dir) / "config.json"
    if not path.exists():
        raise ConfigError(f"{run_dir} is not a run folder (no config.json)")
    try:
        return from_mapping(read_json(path))
    except ValueError as exc:
        raise ConfigError(f"{path}: {exc}") from exc


def load_agent_checkpoint(agent, path: str | Path, num_uavs: int) -> dict[str, Any]:
    """Load a checkpoint into ``agent`` after checking it was trained on ``num_uavs`` UAVs (any number for an
    agent whose ``takes_any_size`` is true: :class:`agents.set_policy.SetDAgger`)."""
    try:
        ck = load_checkpoint(path)
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    trained = ck.get("num_uavs")
    if trained != num_uavs and not getattr(agent, "takes_any_size", False):
        raise ConfigError(f"checkpoint {path} was trained with num_uavs={trained}, this config has num_uavs={num_uavs}")
    agent.load_state_dict(ck["agent"])
    return ck


def load_trained(run_dir: str | Path, cfg: TrainConfig | None = None):
    """``(evaluation env, agent, checkpoint)`` of a run folder, the agent restored from its
    checkpoint; ``cfg`` defaults to the run's saved config."""
    run_dir = Path(run_dir)
    cfg = cfg if cfg is not None else load_run_config(run_dir)
    if not (run_dir / CHECKPOINT).exists():
        raise ConfigError(f"{run_dir} has no {CHECKPOINT} yet")
    env = make_env(cfg, evaluation=True)
    agent = build_agent(cfg, env)
    ck = load_agent_checkpoint(agent, run_dir / CHECKPOINT, cfg.swarm_config().num_uavs)
    return env, agent, ck


def _differences(key: str, given: Any, saved: Any) -> list[str]:
    """``["env.num_uavs: 8 given, 4 in the run"]``: every leaf where two resolved configs differ."""
    if isinstance(given, Mapping) and isinstance(saved, Mapping):
        return [
            d
            for k in sorted(set(given) | set(saved))
            for d in _differences(f"{key}.{k}", given.get(k, "(unset)"), saved.get(k, "(unset)"))
        ]
    return [] if given == saved else [f"{key}: {given!r} given, {saved!r} in the run"]


def prepare_run(cfg: TrainConfig, run_dir: str | Path, resume: bool) -> TrainConfig:
    """Check the run folder and return the config to train with.

    A new run refuses a folder that already holds one; a resumed run takes the
    saved config, and only ``episodes`` may differ (to extend the run).
    """
    run_dir = Path(run_dir)
    if resume:
        saved = load_run_config(run_dir)
        if cfg is not None:
            mine, theirs = resolved(cfg), resolved(saved)
            # episodes may grow (extend a run); torch_threads is a property of the machine, not the run.
            free = ("episodes", "torch_threads")
            diff = [change for k in sorted(mine) if k not in free for change in _differences(k, mine[k], theirs[k])]
            if diff:
                raise ConfigError(f"--resume {run_dir}: the given config differs from the run's: " + "; ".join(diff))
            saved = from_mapping({**saved.to_dict(), "episodes": cfg.episodes, "torch_threads": cfg.torch_threads})
        return saved
    if (run_dir / "config.json").exists():
        raise ConfigError(
            f"{run_dir} already holds a run; resume it (--resume {run_dir} on the command line, "
            f"train(cfg, {str(run_dir)!r}, resume=True) in Python) or choose another folder (--out)"
        )
    return cfg


def train(cfg: TrainConfig, run_dir: str | Path, resume: bool = False, progress: bool = True) -> Path:
    """Train ``cfg`` into ``run_dir`` (see the module docstring); returns the folder."""
    run_dir = Path(run_dir)
    cfg = prepare_run(cfg, run_dir, resume)
    torch.set_num_threads(cfg.torch_threads)
    swarm = cfg.swarm_config()
    env = make_env(cfg)
    # training episode i flies sizes[i % len(sizes)] UAVs (a batch of num_envs episodes one size)
    envs = [env if k == swarm.num_uavs else make_env(cfg.at_size(k)) for k in cfg.sizes] or [env]
    # or, with eve_speed_schedule, training episode i flies stage i * n // episodes of its n
    stages = [make_env(stage) for stage in cfg.stage_configs()]
    eval_env = make_env(cfg, evaluation=True)
    agent = build_agent(cfg, env)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_json(run_dir / "config.json", resolved(cfg))
    log = CsvLog(run_dir / "progress.csv", PROGRESS_COLUMNS)
    eval_log = CsvLog(run_dir / "eval.csv", EVAL_COLUMNS)
    start, wall_offset = 0, 0.0
    if cfg.init_from is not None and not (resume and (run_dir / CHECKPOINT).exists()):
        try:
            load_agent_checkpoint(agent, Path(cfg.init_from) / CHECKPOINT, swarm.num_uavs)
        except (KeyError, RuntimeError) as exc:
            raise ConfigError(
                f"init_from {cfg.init_from}: its agent state does not fit --algo {cfg.algo} "
                f"({type(exc).__name__}: {exc})"
            ) from exc
    if resume and (run_dir / CHECKPOINT).exists():
        ck = load_agent_checkpoint(agent, run_dir / CHECKPOINT, swarm.num_uavs)
        start, wall_offset = int(ck["episode"]), float(ck["wall_time_s"])
        log.truncate(start)
        eval_log.truncate(int(ck["eval_rows"]))
    elif resume:
        log.truncate(0)
        eval_log.truncate(0)
    if cfg.demonstrations and not agent.has_demonstrations:
        from train.demonstrations import demonstrations

        options = cfg.demonstrator if cfg.demonstrations_from in TEACHER_SOURCES else {}
        demos = demonstrations(
            swarm, cfg.demonstrations, seed=cfg.seed, setting=cfg.setting, source=cfg.demonstrations_from, **options
        )
        agent.add_demonstrations(demos["obs"], demos["action"], demos["reward"], demos["next_obs"], demos["terminated"])
    # Off-policy learners update once their buffer (demonstrations included) holds
    # max(learning_starts, batch_size) rows.
    agent_cfg = getattr(agent, "cfg", getattr(getattr(agent, "learner", None), "cfg", None))
    starts = getattr(agent, "learning_starts", getattr(agent_cfg, "learning_starts", None))
    rows = (cfg.episodes + cfg.demonstrations) * swarm.episode_length
    needed = None if starts is None else max(starts, getattr(agent_cfg, "batch_size", 0))
    if needed is not None and rows < needed:
        print(
            f"warning: {cfg.episodes} episodes are {cfg.episodes * swarm.episode_length} env steps, fewer than the "
            f"{needed} that updates wait for (learning_starts={starts}, batch_size="
            f"{getattr(agent_cfg, 'batch_size', '?')}): this run will never update its networks (lower "
            f"agent.learning_starts or train more episodes)"
        )
    scalars = Scalars(run_dir / "tensorboard")
    shield = make_shield(cfg)

    t0 = time.perf_counter() - wall_offset
    # Warm-up episodes (random actions, no updates) run many times faster than learning ones, so an
    # estimate of the time left made from them is far too short: the bar shows none until updates start.
    warming_up = agent.num_updates == 0
    bar = tqdm(
        total=cfg.episodes,
        initial=start,
        desc=f"{cfg.setting}/{cfg.algo}",
        unit="ep",
        disable=not progress,
        dynamic_ncols=True,
        bar_format=WARM_UP_BAR if warming_up else None,
    )
    episode = start
    while episode < cfg.episodes:
        batch = min(cfg.num_envs, cfg.episodes - episode)  # a short last batch still uses B envs, logs `batch`
        seeds = [episode_seed(cfg.seed, episode + i) for i in range(cfg.num_envs)]
        updates_before, batch_start = agent.num_updates, time.perf_counter()
        if stages:
            episode_env = stages[min(len(stages) - 1, episode * len(stages) // cfg.episodes)]
        else:
            episode_env = envs[(episode // cfg.num_envs) % len(envs)]
        totals, steps, metrics = collect_episodes(episode_env, agent, seeds, shield)
        batch_time = time.perf_counter() - batch_start
        for i in range(batch):
            episode += 1
            row = {
                "episode": episode,
                "env_steps": episode * steps,
                "updates": agent.num_updates,
                "reward": float(totals["reward"][i]),
                "secrecy_rate": float(totals["secrecy_rate"][i]) / steps,
                "energy_j": float(totals["energy_j"][i]) / steps,
                "penalty": float(totals["penalty"][i]),
                "collisions": float(totals["collisions"][i]),
                "out_of_area": float(totals["out_of_area"][i]),
                "wall_time_s": time.perf_counter() - t0,
                "updates_per_s": (agent.num_updates - updates_before) / max(batch_time, 1e-9),
                # The batch's episodes ran together, so each row gets the batch's update means.
                **{k: metrics.get(k) for k in UPDATE_METRICS},
            }
            log.append(row)
            scalars.log(
                {k: float(row[k]) for k in ("reward", "secrecy_rate", "energy_j", "penalty")}, episode, "train/"
            )
            scalars.log(metrics, episode, "train/")
        if warming_up and agent.num_updates:
            warming_up = False
            if progress:
                bar.bar_format = None
                bar.reset(total=cfg.episodes)  # the rate (and so the estimate) from learning episodes only
                bar.update(episode - batch)
        bar.update(batch)
        bar.set_postfix(
            reward=f"{row['reward']:.1f}",
            R_SE=f"{row['secrecy_rate']:.2f}",
            E=f"{row['energy_j']:.0f}",
            upd_s=f"{row['updates_per_s']:.0f}",
        )

        last = episode == cfg.episodes
        crossed = lambda period: period and (episode // period) > ((episode - batch) // period)  # noqa: E731
        if cfg.eval_episodes and (crossed(cfg.eval_every) or last):
            s = summarise(evaluate_agent(agent, cfg, cfg.eval_episodes, env=eval_env))
            eval_log.append(
                {
                    "episode": episode,
                    "secrecy_rate": s["secrecy_rate"]["mean"],
                    "secrecy_rate_std": s["secrecy_rate"]["std"],
                    "energy_j": s["energy_j"]["mean"],
                    "energy_j_std": s["energy_j"]["std"],
                    "reward": s["reward"]["mean"],
                    "reward_std": s["reward"]["std"],
                }
            )
            scalars.log({k: s[k]["mean"] for k in ("reward", "secrecy_rate", "energy_j")}, episode, "eval/")
        if crossed(cfg.checkpoint_every) or last:
            atomic_save(
                {
                    "agent": agent.state_dict(include_buffer=cfg.save_buffer),
                    "episode": episode,
                    "eval_rows": len(eval_log.rows()),
                    "wall_time_s": time.perf_counter() - t0,
                    "num_uavs": swarm.num_uavs,
                    "algo": cfg.algo,
                },
                run_dir / CHECKPOINT,
            )
    bar.close()
    scalars.close()
    for each in {id(e): e for e in (env, *envs, eval_env)}.values():
        each.close()
    return run_dir


__all__ = [
    "CHECKPOINT",
    "EPISODE_COLUMNS",
    "EVAL_COLUMNS",
    "PROGRESS_COLUMNS",
    "UpdateMetrics",
    "build_agent",
    "collect_episodes",
    "episode_seed",
    "load_agent_checkpoint",
    "load_run_config",
    "load_trained",
    "make_env",
    "prepare_run",
    "token_layout",
    "train",
]
