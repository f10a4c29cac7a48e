"""Typed training configuration: defaults here, TOML files and the command line override them.

A run is described by one :class:`TrainConfig`.  Its ``env`` table overrides
:class:`swarm_env.SwarmConfig` fields and its ``agent`` table overrides the
algorithm's hyper-parameters (see :func:`agents.registry.algorithm_defaults`).
Every field can be set from TOML or with ``--set section.field=value``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

from swarm_env import SwarmConfig

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on 3.10 only
    import tomli as tomllib

SETTINGS = ("flat", "ctde", "independent")
REWARD_MODES = ("shared", "difference")
TEACHERS = ("endfire", "multinull", "template")
#: Teachers that are also demonstration sources (``demonstrations_from``) taking the ``demonstrator`` options.
TEACHER_SOURCES = ("endfire", "template")


class ConfigError(ValueError):
    """A user-facing configuration problem (the CLI prints it on one line, exit 2)."""


#: ``residual_base`` values that name a fixed policy rather than a DAgger run folder.
FIXED_BASES = ("zero", "hold")


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    - algo: one of :data:`agents.algorithms.ALGORITHMS`.
    - setting: how the swarm is cast as agents: ``flat`` (the paper's single agent),
      ``ctde`` (per-UAV actors, centralised critics) or ``independent`` (each UAV learns alone).
    - share: multi-agent settings share one actor network across UAVs (one-hot id appended).
    - reward: ``shared`` (the team reward) or ``difference`` (difference rewards), multi-agent only.
    - episodes: training episodes (each ``env.episode_length`` slots).
    - seed: seeds the networks, the exploration and every training episode.
    - eval_every: evaluate every this many episodes (0: only at the end).
    - eval_episodes: episodes per evaluation, deterministic (lowest-noise) policy; 0: the run never evaluates
      (eval.csv stays empty; a caller that evaluates the finished run itself saves the time).
    - checkpoint_every: write the checkpoint every this many episodes (and at the end).
    - save_buffer: include the replay buffer in checkpoints (large; exact resume).
    - torch_threads: intra-op threads for torch.  1 by default: on a 2-core machine with anything
      else running, 2 threads collapse GDMTD3 from ~115 to 1-30 updates/s (thread contention), while
      idle they are only ~13 % faster.  Results are bit-identical at 1 and 2 threads where MKL runs its
      AVX-512 kernels (measured: ``studies/reproducibility.py``), not with its AVX2 kernels.
    - num_envs: collect from this many envs at once (one batched vector env); one
      update per collected transition (env step) unless ``agent.updates_per_step`` says
      otherwise (a fraction such as 0.25 trades updates for env steps: one update per 4).
    - demonstrations: episodes of a reference controller (``demonstrations_from``) given to the agent before
      training, on seeds of their own (:func:`train.demonstrations.demonstration_seed`), in the run's own
      action mode and observation: DDPGfD-style in the replay buffer, what ``agent.bc_weight > 0`` clones and
      what ``agent.demo_fraction`` mixes into every batch (any setting with the shared reward, off-policy
      algorithms).
    - demonstrations_from: ``causal`` (the causal controller, default), ``endfire`` (the DAgger recipe's
      end-fire demonstrator, with the ``demonstrator`` options), ``multinull`` (the E-null controller) or
      ``template`` (a searched template, ``teacher='template'`` and its ``demonstrator`` options).
    - residual_base: a ``--algo dagger`` run folder of the same setting, env and observation whose clone is
      frozen as the base policy: the ``td3`` / ``gdmtd3`` actor is a bounded residual on it
      (:class:`agents.residual.ResidualActor`; its reach per channel ``agent.residual_scale``).  With no clone
      to start from: ``'zero'``, the zero action (:class:`agents.residual.ZeroPolicy`), or ``'hold'``, the action
      that holds the formation (:func:`swarm_env.flat.hold_action`: the flat setting, the formation mode with
      ``formation_offsets='relative'``, the phase observation), so a fresh actor moves it at most its reach.
    - env: overrides of SwarmConfig fields.  agent: overrides of hyper-parameters.
    - teacher: what ``--algo dagger`` and ``--algo apg`` imitate: ``endfire`` (the end-fire demonstrator,
      :class:`swarm_env.controllers.demonstrator.EndfireDemonstrator`, default) or ``multinull`` (the E-null
      controller made a demonstrator, :class:`swarm_env.controllers.multinull_demonstrator.ENullDemonstrator`: a zero on
      every eavesdropper) or ``template`` (a parameter set found from the team reward alone by
      ``studies/template_search.py``, :class:`swarm_env.controllers.template.TemplateController`: no design).
    - demonstrator: keyword arguments of the teacher (``endfire``: ``pattern``, ``spacing``,
      ``spacing_margin``, ``margin``, ``altitude``, ``order``, ``stagger``, ``gather``, ``reach_margin``, ``transit``;
      ``multinull``: ``assignment``, ``margin``,
      ``spacing_margin``, ``multiples``; ``template``: ``theta``, required, ``policy``, ``shuttle``).
    - sizes: swarm sizes to train on in turn (training episode i flies ``sizes[i % len(sizes)]`` UAVs; empty,
      the default: ``env.num_uavs`` only), for a policy that takes any K (``--algo dagger`` in a multi-agent
      setting with ``agent.network='set'``: :class:`agents.set_policy.SetDAgger`); its teacher is built at every
      size, and its evaluations fly ``env.num_uavs``.
    - eve_speed_schedule: a curriculum over the eavesdropper's mean speed, m/s: training episode i of ``episodes``
      flies ``eve_speed_schedule[i * n // episodes]`` (n stages, equal shares of the run, in order); empty (the
      default): ``env.eve_mean_speed`` throughout.  Evaluations fly ``env.eve_mean_speed``.
    - shield: m of clearance of the collision shield between the policy and the env
      (:class:`swarm_env.controllers.shield.CollisionShield`: a UAV whose move would end within ``D_min + shield`` of
      another holds), in the training episodes and every evaluation, the main job's and ``swarmcb eval``'s
      included; None (default): no shield.  Formation or velocity mode, one swarm size.
    - eval_episode_length: slots per episode of every evaluation (the loop's, the main job's, ``swarmcb eval``'s);
      None (default): ``env.episode_length``, the training episodes'.  It lets a run train on short episodes (more
      of the forming states a swarm passes once per episode) and be judged on the scenario's.  The observation's
      time feature is the slot over the episode's length, so such a policy sees it run 4x slower at 25 and 100.
    - init_from: a run folder whose agent checkpoint initialises this run's agent before its first episode
      (networks, optimiser, counters and, where saved, the stored data): fine-tuning, for example
      ``--algo apg`` from a ``--algo dagger`` run.  The two agents must have the same state layout.
    """

    algo: str = "gdmtd3"
    setting: str = "flat"
    share: bool = True
    reward: str = "shared"
    episodes: int = 8000
    seed: int = 0
    eval_every: int = 50
    eval_episodes: int = 5
    checkpoint_every: int = 25
    save_buffer: bool = False
    torch_threads: int = 1
    num_envs: int = 1
    demonstrations: int = 0
    env: dict[str, Any] = field(default_factory=dict)
    agent: dict[str, Any] = field(default_factory=dict)
    teacher: str = "endfire"
    demonstrator: dict[str, Any] = field(default_factory=dict)
    init_from: str | None = None
    demonstrations_from: str = "causal"
    residual_base: str | None = None
    sizes: list[int] = field(default_factory=list)
    eve_speed_schedule: list[float] = field(default_factory=list)
    shield: float | None = None
    eval_episode_length: int | None = None

    def __post_init__(self) -> None:
        from agents.registry import ALGORITHMS

        if self.algo not in ALGORITHMS:
            raise ConfigError(f"unknown algorithm {self.algo!r}; choose from {', '.join(ALGORITHMS)}")
        if self.setting not in SETTINGS:
            raise ConfigError(f"unknown setting {self.setting!r}; choose from {', '.join(SETTINGS)}")
        for name in (
            "episodes",
            "eval_every",
            "eval_episodes",
            "checkpoint_every",
            "torch_threads",
            "seed",
            "num_envs",
            "demonstrations",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"{name} must be an integer, got {value!r}")
            minimum = 1 if name in ("episodes", "torch_threads", "checkpoint_every", "num_envs") else 0
            if value < minimum:
                raise ConfigError(f"{name} must be >= {minimum}, got {value}")
        if self.reward not in REWARD_MODES:
            raise ConfigError(f"unknown reward {self.reward!r}; choose from {', '.join(REWARD_MODES)}")
        if self.setting == "flat" and self.reward != "shared":
            raise ConfigError("reward='difference' needs a multi-agent setting (ctde or independent)")
        if self.setting != "flat":
            from agents.multi_agent import MULTI_AGENT_ALGORITHMS

            if self.algo not in MULTI_AGENT_ALGORITHMS + ("dagger",):
                raise ConfigError(
                    f"setting {self.setting} supports --algo {', '.join(MULTI_AGENT_ALGORITHMS)}, not {self.algo!r}"
                )
        if self.setting != "flat" and self.num_envs > 1 and self.reward != "shared":
            raise ConfigError(
                "num_envs > 1 with reward='difference' is not supported: the batched "
                "multi-agent env pays the shared team reward"
            )
        for name in ("save_buffer", "share"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if not isinstance(self.save_buffer, bool):
            raise ConfigError(f"save_buffer must be true or false, got {self.save_buffer!r}")
        swarm = self.swarm_config()  # validates the env table now, not mid-run
        if self.algo == "apg" and (self.setting != "flat" or swarm.observation != "phase"):
            raise ConfigError(
                f"--algo apg flies its windows from the flat phase state: it needs --setting flat and "
                f"env.observation='phase' (got {self.setting!r}, {swarm.observation!r})"
            )
        if self.teacher not in TEACHERS:
            raise ConfigError(f"unknown teacher {self.teacher!r}; choose from {', '.join(TEACHERS)}")
        if self.teacher != "endfire" and self.algo == "apg":
            raise ConfigError(f"--algo apg imitates the end-fire demonstrator only, got teacher={self.teacher!r}")
        if self.algo in ("dagger", "apg") and swarm.action_mode != "formation":
            raise ConfigError(
                f"--algo {self.algo} imitates the {self.teacher} teacher, whose actions are the formation "
                f"mode's: set env.action_mode='formation' (got {swarm.action_mode!r})"
            )
        if self.init_from is not None:
            if not isinstance(self.init_from, str) or not (Path(self.init_from) / "checkpoint.pt").exists():
                raise ConfigError(f"init_from must be a run folder holding checkpoint.pt, got {self.init_from!r}")
        from train.demonstrations import DEMONSTRATION_SOURCES

        if self.demonstrations_from not in DEMONSTRATION_SOURCES:
            raise ConfigError(
                f"unknown demonstrations_from {self.demonstrations_from!r}; choose from "
                f"{', '.join(DEMONSTRATION_SOURCES)}"
            )
        if self.residual_base is not None:
            fixed = self.residual_base in FIXED_BASES
            if not isinstance(self.residual_base, str) or not (
                fixed or (Path(self.residual_base) / "checkpoint.pt").exists()
            ):
                raise ConfigError(
                    f"residual_base must be a --algo dagger run folder holding checkpoint.pt or one of "
                    f"{FIXED_BASES}, got {self.residual_base!r}"
                )
            if self.residual_base == "hold":
                if self.setting != "flat":
                    raise ConfigError(
                        f"residual_base='hold' acts on the flat state: setting 'flat', not {self.setting!r}"
                    )
                from swarm_env.flat import check_hold_config

                try:
                    check_hold_config(swarm)
                except ValueError as exc:
                    raise ConfigError(f"residual_base='hold': {exc}") from exc
            if self.algo not in ("td3", "gdmtd3"):
                raise ConfigError(f"residual_base needs --algo td3 or gdmtd3 (a residual actor), not {self.algo!r}")
        if self.teacher == "template" and "theta" not in self.demonstrator:
            raise ConfigError(
                "teacher='template' needs demonstrator={'theta': [...]}: the parameter set studies/template_search.py "
                f"found (its OUT/theta.json), got demonstrator={self.demonstrator!r}"
            )
        if self.demonstrator:
            teacher_demos = (
                self.demonstrations and self.demonstrations_from == self.teacher and self.teacher in TEACHER_SOURCES
            )
            if self.algo not in ("dagger", "apg") and not teacher_demos:
                raise ConfigError(
                    f"demonstrator options {sorted(self.demonstrator)} are for --algo dagger or demonstrations "
                    f"from the teacher (demonstrations_from={self.teacher!r}), not {self.algo!r}"
                )
            self.make_demonstrator()
        if self.sizes:
            self._check_sizes()
        if self.eve_speed_schedule:
            self._check_eve_speed_schedule()
        if self.shield is not None:
            self._check_shield(swarm)
        length = self.eval_episode_length
        if length is not None and (isinstance(length, bool) or not isinstance(length, int) or length < 1):
            raise ConfigError(f"eval_episode_length must be an integer >= 1 (slots) or None, got {length!r}")
        if self.demonstrations:
            if self.reward != "shared":
                raise ConfigError(
                    f"demonstrations={self.demonstrations} carry the team reward: they need "
                    f"reward='shared', got {self.reward!r}"
                )
            if self.algo == "ppo":
                raise ConfigError("demonstrations need an off-policy algorithm (a replay buffer), not 'ppo'")

    def _check_shield(self, swarm) -> None:
        from swarm_env.controllers.shield import MODES

        if isinstance(self.shield, bool) or not isinstance(self.shield, (int, float)) or not self.shield >= 0:
            raise ConfigError(f"shield must be a clearance in m (a number >= 0) or None, got {self.shield!r}")
        if swarm.action_mode not in MODES:
            raise ConfigError(f"shield needs env.action_mode in {MODES}, got {swarm.action_mode!r}")
        if self.sizes:
            raise ConfigError("shield flies one swarm size: it cannot be combined with sizes")

    def _check_eve_speed_schedule(self) -> None:
        schedule = self.eve_speed_schedule
        if not isinstance(schedule, (list, tuple)) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0 for v in schedule
        ):
            raise ConfigError(f"eve_speed_schedule must be a list of speeds in m/s (numbers > 0), got {schedule!r}")
        if self.sizes:
            raise ConfigError("eve_speed_schedule and sizes both choose each episode's env: use one of them")

    def stage_configs(self) -> list[TrainConfig]:
        """One config per stage of ``eve_speed_schedule`` (its eavesdropper's mean speed set), in order."""
        return [
            dataclasses.replace(self, env={**self.env, "eve_mean_speed": float(v)}) for v in self.eve_speed_schedule
        ]

    def _check_sizes(self) -> None:
        sizes = self.sizes
        if not isinstance(sizes, (list, tuple)) or not all(
            isinstance(k, int) and not isinstance(k, bool) and k >= 2 for k in sizes
        ):
            raise ConfigError(f"sizes must be a list of swarm sizes (integers >= 2), got {sizes!r}")
        if self.algo != "dagger" or self.setting == "flat" or self.agent.get("network") != "set":
            raise ConfigError(
                f"sizes={list(sizes)} needs a policy that takes any swarm size: --algo dagger in a multi-agent "
                f"setting with agent.network='set' (got --algo {self.algo}, setting {self.setting}, "
                f"agent.network={self.agent.get('network', 'mlp')!r})"
            )
        for k in sizes:
            self.make_demonstrator(k)

    def at_size(self, num_uavs: int) -> TrainConfig:
        """This run with ``env.num_uavs = num_uavs`` (its other fields as they are)."""
        return dataclasses.replace(self, env={**self.env, "num_uavs": num_uavs})

    def make_demonstrator(self, num_uavs: int | None = None):
        """The ``teacher`` (``TEACHERS``) built with the ``demonstrator`` options (errors are ConfigErrors
        naming the option), for ``num_uavs`` UAVs (None: ``env.num_uavs``)."""
        from swarm_env.controllers.demonstrator import EndfireDemonstrator
        from swarm_env.controllers.multinull_demonstrator import ENullDemonstrator
        from swarm_env.controllers.template import TemplateController

        teacher = {"endfire": EndfireDemonstrator, "multinull": ENullDemonstrator, "template": TemplateController}[
            self.teacher
        ]
        swarm = self.swarm_config() if num_uavs is None else self.swarm_config().replace(num_uavs=num_uavs)
        try:
            return teacher(swarm, **self.demonstrator)
        except TypeError as exc:
            raise ConfigError(f"demonstrator: {exc}") from None
        except ValueError as exc:
            raise ConfigError(f"demonstrator: {exc}") from exc

    def swarm_config(self) -> SwarmConfig:
        """The resolved :class:`SwarmConfig`."""
        try:
            return SwarmConfig.from_dict({**SwarmConfig().to_dict(), **self.env})
        except ValueError as exc:
            raise ConfigError(f"env: {exc}") from exc

    def evaluation_swarm_config(self) -> SwarmConfig:
        """The :class:`SwarmConfig` evaluations fly: :meth:`swarm_config` with ``eval_episode_length`` slots, paying
        the paper's out-of-area penalty (a count: ``out_of_area_shape='excursion'`` shapes training only) from the
        paper's start (``start_altitude_band`` 0: a training start distribution)."""
        swarm = self.swarm_config().replace(out_of_area_shape="count", start_altitude_band=0.0)
        return swarm if self.eval_episode_length is None else swarm.replace(episode_length=self.eval_episode_length)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


TRAIN_FIELDS = {f.name: f for f in fields(TrainConfig)}


def _coerce(name: str, raw: str, current: Any) -> Any:
    """Parse a command-line value for a field whose current value is ``current``."""
    if isinstance(current, bool):
        low = raw.lower()
        if low in ("1", "true", "yes", "on"):
            return True
        if low in ("0", "false", "no", "off"):
            return False
        raise ConfigError(f"{name} must be true or false, got {raw!r}")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw  # a bare string such as gdmtd3
    if isinstance(current, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if isinstance(current, tuple) and isinstance(value, list):
        value = tuple(value)
    if current is not None and not isinstance(current, (dict,)) and type(value) is not type(current):
        if not (isinstance(current, float) and isinstance(value, float)):
            kind = {
                bool: "true or false",
                int: "an integer",
                float: "a number",
                str: "a string",
                tuple: "a list",
                list: "a list",
            }.get(type(current), type(current).__name__)
            raise ConfigError(f"{name} expects {kind}, got {raw!r}")
    return value


def apply_overrides(base: Mapping[str, Any], assignments: list[str]) -> dict[str, Any]:
    """Apply ``section.field=value`` / ``field=value`` strings to a config mapping."""
    from agents.registry import algorithm_defaults

    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    for item in assignments:
        if "=" not in item:
            raise ConfigError(f"override {item!r} must look like key=value or section.key=value")
        key, raw = item.split("=", 1)
        key = key.strip()
        if key.startswith("env."):
            name = key[4:]
            defaults = SwarmConfig().to_dict()
            if name not in defaults:
                raise ConfigError(f"unknown env field {name!r}; see SwarmConfig for the fields")
            current = out.get("env", {}).get(name, defaults[name])
            out.setdefault("env", {})[name] = _coerce(key, raw, current)
        elif key.startswith("agent."):
            name = key[6:]
            defaults = algorithm_defaults(out.get("algo", TrainConfig.algo))
            if name not in defaults:
                raise ConfigError(
                    f"unknown agent field {name!r} for {out.get('algo', TrainConfig.algo)}; "
                    f"fields: {', '.join(sorted(defaults))}"
                )
            current = out.get("agent", {}).get(name, defaults[name])
            out.setdefault("agent", {})[name] = _coerce(key, raw, current)
        elif key.startswith("demonstrator."):
            out.setdefault("demonstrator", {})[key[len("demonstrator.") :]] = _coerce(key, raw, None)
        elif key in TRAIN_FIELDS and key not in ("env", "agent", "demonstrator"):
            spec = TRAIN_FIELDS[key]
            default = spec.default_factory() if spec.default is dataclasses.MISSING else spec.default  # sizes: []
            out[key] = _coerce(key, raw, out.get(key, default))
        else:
            raise ConfigError(
                f"unknown config key {key!r}; top-level keys: "
                f"{', '.join(k for k in TRAIN_FIELDS if k not in ('env', 'agent'))}, env.*, agent.*"
            )
    return out


def from_mapping(values: Mapping[str, Any]) -> TrainConfig:
    """Build and validate a :class:`TrainConfig` (unknown keys raise :class:`ConfigError`)."""
    from agents.registry import algorithm_defaults

    unknown = sorted(set(values) - set(TRAIN_FIELDS))
    if unknown:
        raise ConfigError(f"unknown config key(s) {unknown}; known: {sorted(TRAIN_FIELDS)}")
    for table in ("env", "agent", "demonstrator"):
        if table in values and not isinstance(values[table], Mapping):
            raise ConfigError(f"{table} must be a table of overrides, got {values[table]!r}")
    cfg = TrainConfig(**{k: (dict(v) if isinstance(v, Mapping) else v) for k, v in values.items()})
    defaults = algorithm_defaults(cfg.algo)
    bad = sorted(set(cfg.agent) - set(defaults))
    if bad:
        raise ConfigError(f"unknown agent field(s) {bad} for {cfg.algo}; fields: {', '.join(sorted(defaults))}")
    return cfg


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML config file into a mapping (errors name the file)."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"config file {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {path} is not valid TOML: {exc}") from None


def resolved(cfg: TrainConfig) -> dict[str, Any]:
    """Everything a run used: its fields, the full SwarmConfig and every hyper-parameter."""
    from agents.registry import algorithm_defaults

    return {
        **{k: v for k, v in cfg.to_dict().items() if k not in ("env", "agent")},
        "env": cfg.swarm_config().to_dict(),
        "agent": {**algorithm_defaults(cfg.algo), **cfg.agent},
    }


__all__ = [
    "ConfigError",
    "REWARD_MODES",
    "SETTINGS",
    "TEACHERS",
    "TEACHER_SOURCES",
    "TrainConfig",
    "apply_overrides",
    "from_mapping",
    "load_toml",
    "resolved",
]
