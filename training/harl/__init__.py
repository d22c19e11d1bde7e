"""HARL and HARL-A (thesis ch. 6): one policy for many morphologies, on rsl_rl's PPO.

* :func:`train_expert` / :func:`load_expert`: the expert ``pi_zeta``, a PPO actor trained on the
  nominal morphology only and frozen (sec. 6.1).
* :class:`ModificationActor`: the modification network ``pi_psi`` (sec. 6.1.1), an rsl_rl
  ``MLPModel`` whose input is ``s_bar = v (+) s (+) a_hat`` (eq. 6.1's conditioning); the critic
  is a plain ``MLPModel`` on ``s (+) v``. Selected by ``class_name``
  (:data:`MODIFICATION_ACTOR`), its frozen expert built from the actor config
  (:func:`harl_rsl_rl_cfg`), so rsl_rl's PPO trains, saves and loads it unchanged.
* :class:`MorphologyVecEnv`: the rsl_rl adapter whose resets draw each episode's morphology
  ``v_T`` (and failure mask) from a sampler (the adversary), and which records episode returns
  for the learning potential.
* :func:`train_harl`: HARL (``v`` uniform per episode, through the env's own
  ``design_low``/``design_high`` reset sampling), HARL-A (algorithm 3: the flow adversary of
  :mod:`warp_spacebot.training.harl.flows` trained on learning potential), and the baselines PPO
  (random morphologies, no ``v`` input), HCP (``v`` in the observation) and HCP-A; optionally
  the failure-mode variant (sec. 6.2.6). Interrupted runs resume from their log dir.
* :func:`space_robot_setting`: the space robot's eq. 5.21 morphology within +-2 % of a design
  (sec. 6.2.7), as config overrides; with ``orchid_run`` centred on a hard-gated ORCHID
  mission run's final design, its sub-mission policy the expert (:func:`orchid_expert`).
* :func:`evaluate_designs`: deterministic return per morphology (tables 6.2-6.5, figs. 6.4-6.5).

Morphology ``v`` is the env's design columns ``columns`` (CartPole: ``[cart_mass [kg],
pole_length [m]]``; the pole-only experiment varies column 1 in [0.5, 10] m, table 6.1); the
other columns stay at the nominal design. In the failure-mode variant ``v`` is a vector in
[0, 1]^O, one entry per observation, and an entry <= 0.5 disables that sensor for the episode.

The modules (their public names are re-exported here):

* :mod:`~warp_spacebot.training.harl.config`: :data:`ALGOS`, :class:`HarlConfig`,
  :func:`harl_config`, :data:`TINY_HARL`;
* :mod:`~warp_spacebot.training.harl.env`: :class:`MorphologyVecEnv` and the env overrides of
  the nominal morphology;
* :mod:`~warp_spacebot.training.harl.expert`: the expert and the modification network;
* :mod:`~warp_spacebot.training.harl.evaluation`: returns per morphology, the test set;
* :mod:`~warp_spacebot.training.harl.space`: the space-robot setting, ORCHID as the expert;
* :mod:`~warp_spacebot.training.harl.adversary`: HARL-A's adversary, learning potentials;
* :mod:`~warp_spacebot.training.harl.loop`: :func:`train_harl`;
* :mod:`~warp_spacebot.training.harl.report`: :func:`run_harl` and its report and figures.
"""

import importlib

# The facade is lazy (PEP 562): ``spacebot harl --help`` reads the light
# :mod:`~warp_spacebot.training.harl.settings` without importing torch through the modules
# below. Name -> the submodule that defines it (``_groups`` / ``_nominal_overrides`` are
# used by the tests).
_EXPORTS: dict[str, str] = {
    "estimate_learning_potential": "adversary",
    "ALGOS": "config",
    "TINY_HARL": "config",
    "HarlConfig": "config",
    "harl_config": "config",
    "MorphologyVecEnv": "env",
    "Sampler": "env",
    "_nominal_overrides": "env",
    "design_outcomes": "evaluation",
    "evaluate_designs": "evaluation",
    "rollout_outcomes": "evaluation",
    "rollout_returns": "evaluation",
    "test_designs": "evaluation",
    "EXPERT_SNAPSHOT": "expert",
    "MODIFICATION_ACTOR": "expert",
    "ModificationActor": "expert",
    "build_expert": "expert",
    "expert_ppo_config": "expert",
    "expert_spec": "expert",
    "harl_rsl_rl_cfg": "expert",
    "load_expert": "expert",
    "train_expert": "expert",
    "PROGRESS_FILE": "loop",
    "HarlResult": "loop",
    "train_harl": "loop",
    "_groups": "loop",
    "run_harl": "report",
    "SPACE_ROBOT_MORPHOLOGY": "space",
    "OrchidExpert": "space",
    "orchid_expert": "space",
    "space_robot_setting": "space",
}


def __getattr__(name: str):
    """Import the submodule defining ``name`` on first use (module ``__getattr__``)."""
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{mod}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})


__all__ = [
    "ALGOS",
    "HarlConfig",
    "HarlResult",
    "ModificationActor",
    "MODIFICATION_ACTOR",
    "MorphologyVecEnv",
    "expert_spec",
    "build_expert",
    "harl_rsl_rl_cfg",
    "train_expert",
    "load_expert",
    "rollout_returns",
    "rollout_outcomes",
    "design_outcomes",
    "evaluate_designs",
    "test_designs",
    "estimate_learning_potential",
    "train_harl",
    "harl_config",
    "TINY_HARL",
    "run_harl",
    "space_robot_setting",
    "expert_ppo_config",
    "SPACE_ROBOT_MORPHOLOGY",
    "OrchidExpert",
    "orchid_expert",
]
