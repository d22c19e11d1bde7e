"""The configuration of a HARL run: the algorithms, :class:`HarlConfig` and its presets.

* :data:`ALGOS`: the ``--algo`` values and what each uses (expert, adversary, ``v`` input).
* :class:`HarlConfig`: one HARL / HARL-A / HCP / HCP-A / PPO run (sec. 6.1.3, 6.2.2).
* :func:`harl_config`: the ``quick`` and ``thesis`` presets.
* :data:`TINY_HARL`: the overrides of the tiny-budget mode (a seconds-long smoke run).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from warp_spacebot.envs.registry import get_task
from warp_spacebot.training.ppo import PPOConfig
from warp_spacebot.validation import check_field

__all__ = ["ALGOS", "HarlConfig", "harl_config", "TINY_HARL"]


#: ``--algo`` values: (uses the expert + modification network, uses the adversary, v input).
ALGOS: dict[str, tuple[bool, bool, bool]] = {
    "ppo": (False, False, False),
    "hcp": (False, False, True),
    "hcp-a": (False, True, True),
    "harl": (True, False, True),
    "harl-a": (True, True, True),
}


@dataclass(frozen=True, kw_only=True)
class HarlConfig:
    """A HARL / HARL-A / HCP / HCP-A / PPO run (sec. 6.1.3, 6.2.2); variants by ``replace``."""

    task: str = "CartPoleSameMaterial-Thesis-v0"
    """Registered task (its nominal design is the expert's morphology)."""

    algo: str = "harl"
    """One of :data:`ALGOS`."""

    columns: tuple[int, ...] = (1,)
    """Design columns varied (CartPole: 1 = pole length)."""

    low: tuple[float, ...] = (0.5,)
    """Lower bounds of the varied columns (table 6.1) [design units]."""

    high: tuple[float, ...] = (10.0,)
    """Upper bounds of the varied columns."""

    failure_modes: bool = False
    """Sec. 6.2.6: v is a sensor on/off vector instead of a morphology (the design stays
    nominal); HARL draws each sensor off with probability 0.5, HARL-A thresholds the
    adversary's [0, 1] samples at 0.5."""

    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO options of the policy being trained (its learning rate: thesis 7e-4)."""

    expert_ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO options of the expert."""

    expert_iterations: int = 60
    """PPO iterations of the expert at the nominal design."""

    expert_checkpoint: str | None = None
    """Load the expert from this PPO checkpoint (rsl_rl ``model_<it>.pt`` of a run with
    ``expert_ppo``'s network, or the file ``expert_spec`` describes) instead of training it."""

    expert_spec: Mapping[str, Any] | None = None
    """The expert's network (:class:`ModificationActor`'s ``expert_cfg``: rsl_rl actor config,
    ``obs_groups`` and optionally ``state_dict_key``, the key path of its weights in
    ``expert_checkpoint``) when it is not ``expert_ppo``'s, e.g. an ORCHID sub-mission actor
    (:func:`orchid_expert`). Needs ``expert_checkpoint``. ``None``: ``expert_ppo``'s."""

    system_updates: int = 10
    """Outer updates o of algorithm 3."""

    policy_iterations: int = 5
    """PPO iterations m per outer update."""

    adversary_pairs: int = 15
    """F: (v, l_p) pairs per adversary update (sec. 6.1.3)."""

    adversary_epochs: int = 64
    """n: adversary epochs per update (sec. 6.1.3)."""

    adversary_lr: float = 7e-4
    """Adam learning rate of the flow (sec. 6.1.3)."""

    adversary_batch: int = 256
    """Morphologies resampled from the F pairs per adversary update."""

    lp_iterations: int = 2
    """PPO iterations of the modification-network copy per l_p estimate."""

    lp_num_envs: int = 4
    """Envs of the copy's training (all on one morphology)."""

    lp_steps_per_env: int = 250
    """Roll-out length of the copy's PPO iterations [steps]."""

    lp_episode_steps: int | None = 250
    """Episode cap of the copy's envs [steps] (None: the task's). The fit needs finished
    episodes: with the task's 1000-step episodes a good policy finishes none in a short
    window and l_p would read 0 everywhere."""

    sample_pool: int = 1024
    """The adversary is sampled in pools of this many iid morphologies (redrawn after each
    adversary update): resets then cost no flow inversion."""

    eval_designs: int = 500
    """Size of the fixed seeded test set (sec. 6.2.2: 500)."""

    seed: int = 0
    """Seeds torch, the envs and the samplers."""

    env_overrides: Mapping[str, Any] = field(default_factory=dict)
    """Env config fields of the setting, applied to every env of the run (policy, expert,
    learning-potential copies, evaluation), e.g. the space robot's quick-budget env of
    :func:`space_robot_setting`. Design sampling and failures stay HARL's."""

    obs_groups_extra: tuple[str, ...] = ()
    """Observation groups read after ``"policy"`` by the policy, the critic and the expert
    (e.g. the space robot's ``"target"``; the env must offer them)."""

    def __post_init__(self) -> None:
        check_field(self, "algo", self.algo in ALGOS, f"one of {tuple(ALGOS)}")
        check_field(self, "env_overrides", isinstance(self.env_overrides, Mapping),
                    "a mapping of env config fields")  # fmt: skip
        check_field(self, "obs_groups_extra", isinstance(self.obs_groups_extra, tuple)
                    and all(isinstance(g, str) for g in self.obs_groups_extra),
                    "a tuple of observation-group names")  # fmt: skip
        ok = len(self.columns) == len(self.low) == len(self.high) and all(
            lo < hi for lo, hi in zip(self.low, self.high)
        )
        check_field(self, "high", ok, "one bound per column, low < high")
        for name in ("expert_iterations", "system_updates", "policy_iterations",
                     "adversary_pairs", "adversary_epochs", "adversary_batch", "lp_iterations",
                     "lp_num_envs", "lp_steps_per_env", "eval_designs", "sample_pool"):  # fmt: skip
            v = getattr(self, name)
            check_field(self, name, isinstance(v, int) and v >= 1, "an int >= 1")
        v = self.lp_episode_steps
        check_field(self, "lp_episode_steps", v is None or (isinstance(v, int) and v >= 1),
                    "None or an int >= 1")  # fmt: skip
        check_field(self, "expert_spec", self.expert_spec is None
                    or (isinstance(self.expert_spec, Mapping)
                        and self.expert_checkpoint is not None),
                    "None, or a mapping (an expert network spec) together with "
                    "expert_checkpoint")  # fmt: skip


def harl_config(task: str = "CartPoleSameMaterial-Thesis-v0", algo: str = "harl",
                preset: str = "quick", **overrides: Any) -> HarlConfig:  # fmt: skip
    """Preset configs (CartPole pole length in [0.5, 10] unless overridden).

    ``quick``: 100 PPO iterations of 2048 steps for the policy, the test set of sec. 6.2.2
    (500 morphologies; a batched 500-env cart-pole episode costs about 0.3 s). Measured on
    one core of a busy 2-core machine (cart mass and pole length, seed 0): HARL 29 s, HARL-A
    190 s (the F = 15 learning-potential copies per update dominate). ``thesis``: sec.
    6.1.3's values (lr 7e-4, F = 15, n = 64) and about 1e6 policy steps (the copies' steps
    come on top). Other fields: ``overrides`` (``dataclasses.replace``).
    """
    base = get_task(task).make_train_cfg()
    expert = dataclasses.replace(base, seed=overrides.get("seed", 0))
    if preset == "quick":
        cfg = HarlConfig(
            task=task, algo=algo, ppo=dataclasses.replace(base, learning_rate=7e-4),
            expert_ppo=expert, expert_iterations=40, system_updates=20, policy_iterations=5,
            adversary_pairs=15, lp_iterations=2,
        )  # fmt: skip
    elif preset == "thesis":
        ppo = dataclasses.replace(base, learning_rate=7e-4, schedule="fixed")
        per_iter = ppo.num_envs * ppo.num_steps_per_env
        updates = max(1, round(1e6 / (per_iter * 10)))
        cfg = HarlConfig(task=task, algo=algo, ppo=ppo, expert_ppo=expert,
                         system_updates=updates, policy_iterations=10)  # fmt: skip
    else:
        raise ValueError(f"preset={preset!r} is invalid; allowed: 'quick', 'thesis'")
    return dataclasses.replace(cfg, **overrides)


#: Overrides of the tiny-budget mode (a seconds-long smoke run of every stage).
TINY_HARL: dict[str, Any] = {
    "expert_iterations": 2,
    "system_updates": 1,
    "policy_iterations": 1,
    "adversary_pairs": 2,
    "adversary_epochs": 2,
    "adversary_batch": 16,
    "lp_iterations": 1,
    "lp_num_envs": 2,
    "lp_steps_per_env": 8,
    "eval_designs": 4,
    "sample_pool": 16,
}


_TINY_PPO = {"num_envs": 4, "num_steps_per_env": 8, "save_interval": 1,
             "actor_hidden_dims": (16,), "critic_hidden_dims": (16,)}  # fmt: skip
