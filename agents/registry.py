"""Build any SwarmCB algorithm by name, with validated hyper-parameter overrides.

``make_agent("gdmtd3", obs_dim, act_dim, seed, overrides={"gamma": 0.95})``
returns an :class:`agents.base.Agent`. Override keys are the fields of the
algorithm's config dataclass plus a few construction arguments:

* TD3 family (``gdmtd3``, ``td3``, ``ddpg``, ``transformer_td3``):
  :class:`TD3Config` fields (``ddpg`` minus ``twin``/``policy_delay``/
  ``target_smoothing``, which define it), plus ``updates_per_step`` (the
  update-to-data ratio, a number > 0: 2 = two updates per env transition, 0.25 = one per four);
  ``gdmtd3`` adds ``denoising_steps``, ``schedule``, ``beta_min``,
  ``beta_max``, ``diffusion_hidden`` (the noise predictor's width; the paper's 256), ``diffusion_output``
  (``clamp``, the paper's, or ``tanh``: :data:`agents.diffusion.OUTPUTS`); ``transformer_td3`` adds ``d_model``, ``nhead``,
  ``num_layers``, ``dim_feedforward``.
* ``sac``: :class:`SACConfig` fields plus ``updates_per_step``.
* ``ppo``: :class:`PPOConfig` fields.
* ``dagger``: :class:`agents.dagger.DAggerConfig` fields; needs ``expert``, a callable observations -> actions.
* ``apg``: :class:`agents.apg.APGConfig` fields; needs ``expert`` and ``model`` (a world model with ``rollout``).

:func:`algorithm_defaults` lists exactly these keys with their defaults.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from typing import Any

from agents.apg import APG, APGConfig
from agents.base import Agent, OffPolicyAgent
from agents.buffer import ReplayBuffer
from agents.dagger import DAgger, DAggerConfig
from agents.diffusion import OUTPUTS
from agents.ppo import PPO, PPOConfig
from agents.sac import SAC, SACConfig
from agents.td3 import TD3Config, make_ddpg, make_gdmtd3, make_td3, make_transformer_td3

__all__ = ["ALGORITHMS", "make_agent", "algorithm_defaults", "parse_overrides"]

from agents.algorithms import ALGORITHMS  # noqa: E402 - the one list, torch-free

_CONFIG_CLS: dict[str, type] = {
    "gdmtd3": TD3Config,
    "td3": TD3Config,
    "ddpg": TD3Config,
    "transformer_td3": TD3Config,
    "sac": SACConfig,
    "ppo": PPOConfig,
    "dagger": DAggerConfig,
    "apg": APGConfig,
}
_DDPG_FIXED = ("twin", "policy_delay", "target_smoothing")  # make_ddpg sets these; overriding would be ignored

# Non-config keys: name -> (type, default). Defaults mirror the factory signatures.
# updates_per_step is a float: fractional update-to-data ratios (0.25: one update per
# 4 env transitions) are allowed; integers are coerced to it (see agents.base.UpdateSchedule).
_OFF_POLICY_EXTRAS: dict[str, tuple[type, Any]] = {"updates_per_step": (float, 1.0)}
_EXTRAS: dict[str, dict[str, tuple[type, Any]]] = {
    "gdmtd3": {
        "denoising_steps": (int, 4),
        "schedule": (str, "vp"),
        "beta_min": (float, 0.1),
        "beta_max": (float, 10.0),
        "diffusion_hidden": (int, 256),
        "diffusion_output": (str, "clamp"),
    },
    "transformer_td3": {"d_model": (int, 64), "nhead": (int, 2), "num_layers": (int, 2), "dim_feedforward": (int, 128)},
}


def _check_algo(algo: str) -> None:
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}; valid: {', '.join(ALGORITHMS)}")


def _specs(algo: str) -> dict[str, tuple[Any, Any]]:
    """Every overridable key of ``algo`` -> (type annotation, default)."""
    cls = _CONFIG_CLS[algo]
    hints = typing.get_type_hints(cls)
    specs: dict[str, tuple[Any, Any]] = {f.name: (hints[f.name], f.default) for f in dataclasses.fields(cls)}
    if algo == "ddpg":
        for k in _DDPG_FIXED:
            del specs[k]
    if algo not in ("ppo", "dagger", "apg"):
        specs.update(_OFF_POLICY_EXTRAS)
    specs.update(_EXTRAS.get(algo, {}))
    return specs


def _coerce(algo: str, key: str, value: Any, tp: Any) -> Any:
    """``value`` as type ``tp`` (int, float, bool, str, tuple[int, ...], X | None) or ValueError naming ``key``."""

    def fail() -> ValueError:
        return ValueError(f"{algo} override {key}={value!r}: expected {getattr(tp, '__name__', tp)}")

    args = typing.get_args(tp)
    if type(None) in args:  # Optional[X]
        if value is None:
            return None
        (tp,) = [a for a in args if a is not type(None)]
        args = typing.get_args(tp)
    if isinstance(value, bool) and tp is not bool:  # bool is an int subclass; never accept it as a number
        raise fail()
    if tp is bool:
        if not isinstance(value, bool):
            raise fail()
        return value
    if tp is int:
        if isinstance(value, int):
            return value
        if isinstance(value, float) and value.is_integer():  # e.g. 1e4 from a YAML/JSON file
            return int(value)
        raise fail()
    if tp is float:
        if isinstance(value, (int, float)):
            return float(value)
        raise fail()
    if tp is str:
        if not isinstance(value, str):
            raise fail()
        return value
    if typing.get_origin(tp) is tuple:  # tuple[int, ...]
        if not isinstance(value, (list, tuple)):
            raise fail()
        return tuple(_coerce(algo, key, v, args[0]) for v in value)
    raise TypeError(f"registry: unsupported field type {tp!r} for {key}")  # programming error, not user input


def algorithm_defaults(algo: str) -> dict[str, Any]:
    """Every override key accepted by :func:`make_agent` for ``algo``, with its
    default. Tuples are given as lists so the dict dumps to YAML/JSON as is."""
    _check_algo(algo)
    return {k: list(d) if isinstance(d, tuple) else d for k, (_, d) in _specs(algo).items()}


def parse_overrides(algo: str, overrides: Mapping[str, Any] | None) -> tuple[Any, dict[str, Any]]:
    """Validate ``overrides`` for ``algo``: its config dataclass and the extra construction
    arguments (``updates_per_step``, diffusion or transformer sizes).  ValueError names a bad key."""
    _check_algo(algo)
    specs = _specs(algo)
    overrides = dict(overrides or {})
    unknown = sorted(set(overrides) - set(specs))
    if unknown:
        raise ValueError(f"unknown {algo} override key(s) {unknown}; valid: {', '.join(sorted(specs))}")
    values = {k: _coerce(algo, k, v, specs[k][0]) for k, v in overrides.items()}
    if values.get("diffusion_output", OUTPUTS[0]) not in OUTPUTS:
        raise ValueError(f"{algo} override diffusion_output={values['diffusion_output']!r}: must be one of {OUTPUTS}")
    cfg_cls = _CONFIG_CLS[algo]
    cfg_fields = {f.name for f in dataclasses.fields(cfg_cls)}
    cfg = cfg_cls(**{k: v for k, v in values.items() if k in cfg_fields})
    return cfg, {k: v for k, v in values.items() if k not in cfg_fields}


def make_agent(
    algo: str,
    obs_dim: int,
    act_dim: int,
    seed: int = 0,
    overrides: Mapping[str, Any] | None = None,
    token_layout: tuple[int, int, int] | None = None,
    expert: Any = None,
    model: Any = None,
    base: Any = None,
    critic_layout: tuple | None = None,
) -> Agent:
    """Construct ``algo`` as an :class:`Agent` for flat ``(obs_dim,)`` observations
    and ``(act_dim,)`` actions in [-1, 1].

    ``critic_layout = (uav_index, global_index)``: where each UAV's features lie in the observation (SwarmCB's
    flat state: :func:`swarm_env.simulator.state_layout`), which a ``critic_arch='set'`` critic of ``td3`` /
    ``gdmtd3`` pools over.

    ``base``: a frozen policy ``(B, obs_dim) -> (B, act_dim)`` on which the ``td3`` / ``gdmtd3`` actor is a
    bounded residual (:class:`agents.residual.ResidualActor`, reach ``residual_scale``).

    ``token_layout = (num_tokens, token_dim, global_dim)`` is required by
    ``transformer_td3`` (SwarmCB's flat env: ``(K, 3, 2)``) and ignored by
    the others. Raises ValueError for an unknown algorithm or override key
    (listing the valid ones), a value of the wrong type (naming the key) or
    an invalid value (the config's own validation).
    """
    cfg, extras = parse_overrides(algo, overrides)

    if algo == "dagger":
        if expert is None:
            raise ValueError("dagger needs expert=, a callable observations -> the expert's actions")
        return DAgger(obs_dim, act_dim, expert, cfg, seed=seed)
    if algo == "apg":
        if expert is None or model is None:
            raise ValueError(
                "apg needs expert= (observations -> the expert's actions) and model= (a world model "
                "with rollout(policy, states, horizon, discount))"
            )
        return APG(obs_dim, act_dim, expert, model, cfg, seed=seed)
    if algo == "ppo":
        return PPO(obs_dim, act_dim, cfg, seed=seed)
    if algo == "transformer_td3" and token_layout is None:
        raise ValueError(
            "transformer_td3 needs token_layout=(num_tokens, token_dim, global_dim), "
            "e.g. (K, 3, 2) for SwarmCB's flat observation"
        )
    updates_per_step = extras.pop("updates_per_step", 1)
    if base is not None and algo not in ("td3", "gdmtd3"):
        raise ValueError(f"a residual on a base policy is built for td3 and gdmtd3, not {algo!r}")
    if getattr(cfg, "bc_target", "demonstrations") == "base" and base is None:
        raise ValueError("bc_target='base' clones the residual's base policy: it needs one (residual_base)")
    if algo == "sac":
        learner: Any = SAC(obs_dim, act_dim, cfg, seed=seed)
    elif algo == "td3":
        learner = make_td3(obs_dim, act_dim, cfg, seed=seed, base=base, critic_layout=critic_layout)
    elif algo == "ddpg":
        learner = make_ddpg(obs_dim, act_dim, cfg, seed=seed)
    elif algo == "gdmtd3":
        learner = make_gdmtd3(obs_dim, act_dim, cfg, seed=seed, base=base, critic_layout=critic_layout, **extras)
    else:
        assert token_layout is not None
        num_tokens, token_dim, global_dim = token_layout
        learner = make_transformer_td3(obs_dim, act_dim, num_tokens, token_dim, global_dim, cfg, seed=seed, **extras)
    buffer = ReplayBuffer(obs_dim, act_dim, cfg.buffer_capacity, seed=seed)
    # Warm-up action stream seeded apart from the buffer's sampling stream.
    return OffPolicyAgent(learner, buffer, cfg.learning_starts, updates_per_step, seed=seed + 1)
