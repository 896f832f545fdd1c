"""Typed run configuration (pydantic) and the shipped presets ``smoke``, ``quick``, ``paper``.

A configuration is resolved in layers: preset YAML <- user YAML file (``--config``) <- command-line
options. Unknown keys, wrong types (a section that is not a mapping, a bool or a string where a number
belongs: :func:`validated_config`) and out-of-range values are refused with a one-line
:class:`ConfigError` that names the offending key. Every float must be finite (NaN and infinities are
refused everywhere, ``uav:`` constants included, which must also be >= 0); evaluation scales and package
bounds keep to :mod:`codesign_core.limits`; a ``--config`` file must be a regular file of at most 16 MiB,
nested at most 64 levels. Every run writes the resolved configuration next to its results
(``config.yaml``).
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from codesign_core.errors import InputError
from codesign_core.limits import ENCODER_BYTES_PER_TASK_PAIR, MAX_CAPACITY, MAX_CHUNK_ENCODER_BYTES
from codesign_core.talents.uav_model import MORPHOLOGY_COLUMNS, MRTA_BOUNDS, MorphologyBounds, UAVConstants, srta_bounds
from codesign_core.vocabulary import parse_scales

PRESETS: tuple[str, ...] = ("smoke", "quick", "standard", "paper")
CASES: tuple[str, ...] = ("mrta", "srta")


#: the training seeds of a test-split run are 1000-1999; those of a dev run and of every selection 0-999
TEST_TRAINING_SEEDS_FROM = 1000


def training_seed_numbers(seed: int, count: int, split: str = "dev") -> list[int]:
    """``count`` training seeds from ``seed`` in ``split``'s range: ``seed + k`` modulo 1000, plus
    :data:`TEST_TRAINING_SEEDS_FROM` for ``test`` (seed 0: 0, 1, 2 in a dev run, 1000, 1001, 1002 in a test
    run)."""
    base = TEST_TRAINING_SEEDS_FROM if split == "test" else 0
    return [base + (int(seed) + k) % TEST_TRAINING_SEEDS_FROM for k in range(int(count))]


class ConfigError(InputError):
    """A configuration value, file or preset is invalid; the message is one line, fit for a user."""


class _Strict(BaseModel):
    """Base of every configuration model: unknown keys refused, and every float finite (NaN and
    infinities are refused, in every field, list, tuple and mapping of floats)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


Interval = Annotated[tuple[float, float], Field(description="[lower, upper]")]


class BoundsConfig(_Strict):
    """Box bounds of the morphology, one ``[lower, upper]`` pair per design variable (units in the names)."""

    arm_length_m: Interval
    arm_width_m: Interval
    motor_power_w: Interval
    battery_energy_wh: Interval
    propeller_diameter_m: Interval
    packages: Interval

    @model_validator(mode="after")
    def _check(self) -> BoundsConfig:
        try:
            self.to_bounds()
        except ValueError as exc:
            raise ValueError(str(exc)) from None
        lo, hi = self.packages
        if lo != int(lo) or hi != int(hi):
            raise ValueError("packages bounds must be whole numbers")
        if hi > MAX_CAPACITY:  # the package count is the capacity talent
            raise ValueError(f"packages bounds must not exceed {MAX_CAPACITY} packages (the capacity limit)")
        return self

    def to_bounds(self) -> MorphologyBounds:
        pairs = [getattr(self, name) for name in MORPHOLOGY_COLUMNS]
        return MorphologyBounds(lower=tuple(p[0] for p in pairs), upper=tuple(p[1] for p in pairs))

    @classmethod
    def from_bounds(cls, bounds: MorphologyBounds) -> BoundsConfig:
        return cls(**{name: (lo, hi) for name, lo, hi in zip(bounds.names, bounds.lower, bounds.upper)})


CAPACITY_DEGREE_HELP = "degree of the capacity surface f_S(range, speed); 2 = the paper's quadratic"
CAPACITY_QUANTILE_HELP = "fit f_S to this quantile of capacity instead of least squares (null = the paper)"
CAPACITY_MODEL_HELP = ("how decoded capacity is read: surface = f_S floored (the paper); front_envelope = the most "
                       "packages of a Pareto design with no less range and speed (exact on the front; docs/pareto.md)")
SAME_TALENTS_HELP = ("also train a fixed-talent baseline at each co-design's own learned talents "
                     "(baseline-same-talents, trained as the other baselines are): the control for learning the "
                     "talents and the allocation together; it costs one more training per seed (docs/ablations.md)")
SEQUENTIAL_HELP = ("also train a fixed-talent baseline at the talents a sequential designer fixes first "
                   "(baseline-sequential): nearest-feasible flown over every Pareto design and every landscape grid "
                   "point on dev instances, the best kept; the control for what co-design adds over picking the "
                   "talents with a cheap proxy; one more training per seed")


SPEED_QUANTILES_HELP = ("this case's speed band quantile levels [low, high] (0 < low < high < 1); null = "
                        "boundary.speed_quantiles (the paper's 0.05/0.95). The talents the co-design can reach lie "
                        "between the two quantile lines of the front's speed at each range")


def _check_levels(value: tuple[float, float]) -> tuple[float, float]:
    if not 0.0 < value[0] < value[1] < 1.0:
        raise ValueError(f"quantile levels must satisfy 0 < low < high < 1, got {list(value)}")
    return value


#: a speed band's quantile levels (low, high), 0 < low < high < 1
QuantileLevels = Annotated[tuple[float, float], AfterValidator(_check_levels)]


class MrtaCaseConfig(_Strict):
    """Multi-robot case. ``bounds`` omitted = :data:`codesign_core.talents.uav_model.MRTA_BOUNDS`."""

    bounds: BoundsConfig | None = None
    speed_quantiles: QuantileLevels | None = Field(None, description=SPEED_QUANTILES_HELP)
    capacity_degree: int = Field(2, ge=1, le=6, description=CAPACITY_DEGREE_HELP)
    capacity_quantile: float | None = Field(None, gt=0.0, lt=1.0, description=CAPACITY_QUANTILE_HELP)
    capacity_model: Literal["surface", "front_envelope"] = Field("surface", description=CAPACITY_MODEL_HELP)
    same_talents_baseline: bool = Field(False, description=SAME_TALENTS_HELP)
    sequential_baseline: bool = Field(False, description=SEQUENTIAL_HELP)


class SrtaCaseConfig(_Strict):
    """Single-robot case. ``bounds`` omitted = the MRTA bounds with upper bounds x ``upper_scale``."""

    bounds: BoundsConfig | None = None
    speed_quantiles: QuantileLevels | None = Field(None, description=SPEED_QUANTILES_HELP)
    upper_scale: float = Field(3.5, ge=1.0, le=10.0, description="MRTA upper bounds x this (paper: 3-4)")
    # The single-robot front spans 2-24 packages with a steep capacity wall at short range; the paper's
    # least-squares quadratic leaves residuals above one package, so decoded capacities overshoot the
    # front. A quartic fitted to the lower quartile keeps them achievable (docs/pareto.md).
    capacity_degree: int = Field(4, ge=1, le=6, description=CAPACITY_DEGREE_HELP)
    capacity_quantile: float | None = Field(0.25, gt=0.0, lt=1.0, description=CAPACITY_QUANTILE_HELP)
    capacity_model: Literal["surface", "front_envelope"] = Field("surface", description=CAPACITY_MODEL_HELP)
    same_talents_baseline: bool = Field(False, description=SAME_TALENTS_HELP)
    sequential_baseline: bool = Field(False, description=SEQUENTIAL_HELP)
    training: dict[str, Any] = Field(default_factory=dict, description=(
        "settings of the training section that differ for the single robot's trainings (its n_uavs is 1 "
        "regardless), e.g. more self-improvement rounds; checked as the training section is"))

    @field_validator("training", mode="before")
    @classmethod
    def _grouped(cls, value: Any) -> Any:
        return grouped_training(value)


def capacity_surface_settings(case: MrtaCaseConfig | SrtaCaseConfig) -> dict[str, Any]:
    """The capacity-surface settings of a case section, as the boundary fit takes them
    (``tasks.pareto.fit_talent_boundary``'s ``surface``)."""
    return {"capacity_degree": case.capacity_degree, "capacity_quantile": case.capacity_quantile,
            "capacity_model": case.capacity_model}


class ParetoConfig(_Strict):
    """NSGA-II budget of the talent Pareto stage (paper: 6 runs x population 120 x 40 generations)."""

    runs: int = Field(6, ge=1, le=64)
    pop_size: int = Field(120, ge=4, le=10_000)
    generations: int = Field(40, ge=1, le=10_000)


class BoundaryConfig(_Strict):
    """Boundary model: speed quantile levels (paper 0.05/0.95), band polynomial degree, check sample size."""

    speed_quantiles: QuantileLevels = (0.05, 0.95)
    speed_degree: int = Field(2, ge=1, le=3)
    beyond_front_samples: int = Field(10_000, ge=100, le=1_000_000)



class ExecutionConfig(_Strict):
    """Where parallel work runs: ``threads`` (default on small machines), ``processes``, or ``ray``."""

    executor: Literal["threads", "processes", "ray"] = "threads"
    workers: int | None = Field(None, ge=1, le=1024, description="parallel workers; default: CPU count")
    ray_address: str | None = Field(None, description="existing Ray cluster; default: start a local one")


class EvaluationConfig(_Strict):
    """Evaluation on fixed instances: scales, episodes per scale, chunking, OR-Tools budget, executor.

    ``scales`` are ``TASKSxUAVS`` with at most 1,000 tasks and 1,000 UAVs each
    (:data:`codesign_core.limits.MAX_TASKS`, :data:`codesign_core.limits.MAX_UAVS`)."""

    scales: list[str] = ["50x5", "100x10", "150x15"]
    episodes: int = Field(250, ge=1, le=100_000)
    chunk_size: int = Field(25, ge=1, le=10_000, description="episodes per parallel, cached work unit")
    ortools_solution_limit: int = Field(300, ge=1, le=1_000_000,
                                        description="OR-Tools search budget per instance, in solutions (deterministic)")
    ortools_time_limit_s: float = Field(30.0, gt=0.0, le=3600.0, description=(
        "safety cap on one OR-Tools search; a capped plan is machine-dependent"))
    ortools_episodes: int | None = Field(None, ge=1, le=100_000, description=(
        "OR-Tools and the best-of-K planners play the first N instances of each scale (the slowest policies; "
        "None: all of them); "
        "comparisons with it pair on those instances"))
    allow_late_arrivals: bool = False
    executor: Literal["auto", "threads", "processes", "ray"] = Field("auto", description=(
        "where the chunks run; auto: in process (threads) for a small evaluation, Ray for a large one or when a "
        "Ray address is given (orchestration/executors.py: evaluation_executor)"))
    device: Literal["auto", "cpu", "cuda"] = Field("auto", description=(
        "where a trained policy's network infers: auto = CUDA when present, else the CPU"))
    generalization_scales: list[str] = Field(default_factory=list, description=(
        "MRTA scales far beyond the training scale, evaluated apart (the co-design, nearest-feasible and "
        "OR-Tools on the first generalization_ortools_episodes instances) and reported in their own table; "
        "none by default, 300x30, 500x50 and 1000x100 in the paper preset"))
    generalization_episodes: int = Field(25, ge=1, le=100_000, description="episodes per generalization scale")
    generalization_ortools_episodes: int = Field(5, ge=0, le=100_000, description=(
        "OR-Tools plays the first N instances of each generalization scale (each search capped by "
        "ortools_time_limit_s, and flagged when capped); 0: none"))
    best_of_rollouts: int = Field(0, ge=0, le=1024, description=(
        "K >= 2: the reproduction also evaluates every co-design as codesign@best-of-K (K rollouts per instance, "
        "the greedy one and K - 1 sampled from the policy; the best is kept: a planner built on the policy) and "
        "feas-rnd@best-of-K beside it, at the evaluation scales, on the instances OR-Tools plays; 0: not"))
    augmented_symmetries: int = Field(0, ge=0, le=8, description=(
        "S >= 2: the reproduction also evaluates every co-design as codesign@aug-S (its greedy plan on S "
        "images of each instance under the symmetries of the square, the best kept: POMO's augmentation, a "
        "planner), on the instances OR-Tools plays; 0: not"))
    landscape_points: int = Field(11, ge=0, le=101, description=(
        "N >= 2: the report's talent landscape per case, nearest-feasible flying an N x N grid of the talent "
        "boundary (y in [0, 1]^2) on the evaluation instances of every scale (codesign_core/evaluation/"
        "landscape.py; N² x scales batched greedy episodes, about 25 s a case at N = 11 and 100 episodes); 0: none"))
    animation_frames: int = Field(150, ge=0, le=2000, description=(
        "frames of the report's episode animation per case (the co-design and nearest-feasible side by side "
        "on one instance of the training scale, docs/render.md); 0: none"))

    @field_validator("scales")
    @classmethod
    def _scales(cls, value: list[str]) -> list[str]:
        return [scale.label for scale in parse_scales(",".join(value))]

    @field_validator("best_of_rollouts", "augmented_symmetries", "landscape_points")
    @classmethod
    def _best_of_rollouts(cls, value: int, info) -> int:
        if value == 1:
            what = "1: one point is no grid" if info.field_name == "landscape_points" else "1 is the policy itself"
            raise ValueError(f"{info.field_name} {what}: use 0 (off) or >= 2")
        return value

    @field_validator("generalization_scales")
    @classmethod
    def _generalization_scales(cls, value: list[str]) -> list[str]:
        return [scale.label for scale in parse_scales(",".join(value))] if value else []

    def generalization(self) -> EvaluationConfig:
        """This evaluation at the generalization scales: their scales and episodes, OR-Tools on the first
        ``generalization_ortools_episodes`` instances (``ortools_episodes`` 1 when 0: the caller leaves
        OR-Tools out), no nested generalization."""
        return self.model_copy(update={
            "scales": list(self.generalization_scales), "episodes": self.generalization_episodes,
            "ortools_episodes": max(1, min(self.generalization_ortools_episodes, self.generalization_episodes)),
            "generalization_scales": []})

    @model_validator(mode="after")
    def _chunk_fits_in_memory(self) -> EvaluationConfig:
        """A learned policy encodes a chunk's episodes at once: C x 56 N² bytes at N tasks, at most 4 GiB."""
        # the two lists apart: a scale may be in both (e.g. `evaluate --scales` at the generalization scales)
        n = max(scale.n_tasks for scales in (self.scales, self.generalization_scales) if scales
                for scale in parse_scales(",".join(scales)))
        largest = MAX_CHUNK_ENCODER_BYTES // (ENCODER_BYTES_PER_TASK_PAIR * n * n)
        if self.chunk_size > largest:
            need = self.chunk_size * ENCODER_BYTES_PER_TASK_PAIR * n * n / 1024**3
            raise ValueError(f"chunk_size {self.chunk_size} at {n:,} tasks would need about {need:.1f} GiB per chunk "
                             f"in a learned policy's encoder (56 bytes x tasks² per episode; at most 4 GiB): "
                             f"use a chunk_size of at most {largest}")
        return self


class PPOConfig(_Strict):
    """Talent-infused PPO's budget and update (SB3's ``PPO`` arguments; docs/design.md §7). The paper: lr 5e-5,
    15 envs x 2000 steps, batch 500, 10 epochs, gamma 1, about 20M decisions."""

    total_decisions: int = Field(1_000_000, ge=1, le=10**12, description="PPO's budget in decisions (UAV choices)")
    n_envs: int = Field(16, ge=1, le=4096, description="parallel episodes of a rollout")
    n_steps: int = Field(128, ge=2, le=100_000, description="decisions per episode slot and update")
    batch_size: int = Field(512, ge=2, le=10**7, description="decisions per minibatch (also the cloning's)")
    n_epochs: int = Field(10, ge=1, le=100, description="passes over a rollout per update")
    learning_rate: float = Field(3e-4, gt=0.0, le=1.0, description="Adam's learning rate")
    gamma: float = Field(1.0, gt=0.0, le=1.0, description="discount per decision")
    gae_lambda: float = Field(1.0, gt=0.0, le=1.0, description=(
        "GAE lambda; 1.0 = Monte-Carlo returns minus the critic's baseline (the reward comes at the episode's "
        "end, gamma 1); `codesign lab ablate` compares 0.95"))
    clip_range: float = Field(0.2, gt=0.0, le=1.0, description="PPO's ratio clip")
    target_kl: float | None = Field(None, gt=0.0, le=10.0, description=(
        "SB3's early stop: an update's epochs stop once the approximate KL to the rollout's policy exceeds "
        "1.5 x target_kl; null = no limit (the paper)"))
    ent_coef: float = Field(0.0, ge=0.0, description="entropy bonus weight")
    vf_coef: float = Field(0.5, ge=0.0, description="value loss weight")
    max_grad_norm: float = Field(0.5, gt=0.0, description="gradient clip (L2 norm)")
    talent_log_prob_every_decision: bool = Field(False, description="the authors' code; the paper: first only")
    reward_timing: Literal["episode_end", "per_success"] = Field("episode_end", description=(
        "when the reward 10 x completion is paid: all at the episode's end (the paper) or 10/N_T at each "
        "success (the same return at gamma 1, earlier credit)"))

    @property
    def decisions_per_update(self) -> int:
        return self.n_envs * self.n_steps


class NetworkConfig(_Strict):
    """The policy's network (codesign_core/policy/network.py: ``PolicyConfig.from_network``)."""

    width: int = Field(128, ge=8, le=1024, description="embedding width")
    moments: int = Field(3, ge=1, le=6, description="GCAPCN capsule moments")
    hops: int = Field(3, ge=0, le=6, description="GCAPCN graph-convolution hops")
    encoder_layers: int = Field(2, ge=1, le=8, description="GCAPCN layers")
    talent_initial_log_std: float = Field(-1.0, ge=-10.0, le=2.0, description=(
        "the talent network's initial log standard deviation (in y, the unit square of the boundary)"))
    decision_features: bool = Field(True, description="distance/slack/range-margin features in the pointer")
    peer_arrival_feature: bool = Field(False, description=(
        "with decision_features: a fourth pointer feature, per task the deciding UAV's lead over the first "
        "active peer with a package to get there (codesign_core/policy/network.py: peer_lead)"))
    task_density_feature: bool = Field(False, description=(
        "with decision_features: another pointer feature, per task the tasks the deciding UAV may still take "
        "within 0.15 area sides of it (codesign_core/policy/network.py: task_density)"))
    peer_race_summary: bool = Field(False, description=(
        "with decision_features: a learned summary of every competing peer's race to each task (its lead, "
        "packages, range margin and time until free, embedded and pooled over the peers) joins the pointer's "
        "features (codesign_core/policy/network.py: peer_race_summary)"))

    @model_validator(mode="after")
    def _features_need_decision_features(self) -> NetworkConfig:
        for name in ("peer_arrival_feature", "task_density_feature", "peer_race_summary"):
            if getattr(self, name) and not self.decision_features:
                raise ValueError(f"{name} is a decision feature: it needs decision_features true")
        return self


class ImitationConfig(_Strict):
    """Behaviour cloning of a teacher before PPO (codesign_core/learning/imitation.py); off by default (the
    paper)."""

    decisions: int = Field(0, ge=0, le=10**8, description=(
        "expert decisions cloned, talents drawn uniformly over the boundary; 0 = no warm start (the paper)"))
    epochs: int = Field(8, ge=1, le=100, description="passes over the expert decisions")
    teacher: Literal["nearest", "ortools"] = Field("nearest", description=(
        "whom the warm start clones: nearest-feasible, or the OR-Tools planner's plans (replayed in the "
        "environment, `ortools_solutions` solutions per instance)"))
    ortools_solutions: int = Field(100, ge=1, le=100_000, description=(
        "the OR-Tools teacher's search budget per instance (deterministic)"))
    learning_rate: float | None = Field(None, gt=0.0, le=1.0, description=(
        "the cloning's Adam learning rate; null = ppo.learning_rate"))


class SelfImprovementConfig(_Strict):
    """Rounds after PPO in which the policy clones the best of its own sampled rollouts
    (codesign_core/learning/self_improvement.py); off by default (the paper)."""

    rounds: int = Field(0, ge=0, le=1000, description="rounds after PPO; 0 = none (the paper)")
    instances: int = Field(256, ge=1, le=10**6, description="training instances per round")
    rollouts: int = Field(32, ge=2, le=1024, description=(
        "rollouts per instance (the arg-max one and K - 1 sampled); the best one is cloned"))
    symmetries: int = Field(1, ge=1, le=8, description=(
        "split each instance's rollouts over its images under this many symmetries of the square, each "
        "image's first rollout arg-max (POMO's augmentation); 1 = the instance alone; must divide the rollouts"))
    epochs: int = Field(4, ge=1, le=100, description="passes over each round's kept rollouts")
    learning_rate: float | None = Field(None, gt=0.0, le=1.0, description=(
        "the cloning's Adam learning rate; null = ppo.learning_rate"))
    talent_candidates: int = Field(0, ge=0, le=256, description=(
        "co-design only: at the start of each round, the policy flies this many talent candidates greedily on "
        "the round's instances (its current talents and draws around them in y), and the talent network's "
        "mean moves to the best one (codesign_core/learning/self_improvement.py: talent_search); 0 = the "
        "rounds keep the talents PPO learned"))
    front_candidates: int = Field(0, ge=0, le=64, description=(
        "with the talent search and a front-envelope boundary: each round's search also flies the Pareto "
        "designs of the front nearest the current team (in y), this many, decoded exactly by the envelope, so "
        "the team may jump to a design the local draws cannot reach; 0 = the local draws alone"))
    talent_search_instances: int | None = Field(None, ge=1, le=10**6, description=(
        "with the talent search: it flies the candidates on the first this many of the round's instances "
        "(the round itself then flies all of them on the team it found); null = all the round's instances"))
    talent_spread: float = Field(0.1, gt=0.0, le=1.0, description=(
        "the standard deviation in y (the unit square of the boundary) of the talent candidates around the "
        "current mean, or the talent network's own std where larger"))
    window: int = Field(1, ge=1, le=64, description=(
        "each round clones its kept rollouts together with those of this many - 1 rounds before it (stored in "
        "the training folder's kept_rollouts/); 1 = the round's own alone"))
    planner_instances: int = Field(0, ge=0, le=10**6, description=(
        "the OR-Tools planner also plans this many of each round's instances on the round's team, and its plan "
        "is cloned where it serves more tasks than the policy's best rollout "
        "(codesign_core/learning/self_improvement.py: keep_planner_plans); 0 = the policy's own rollouts only"))
    planner_solutions: int = Field(300, ge=1, le=100_000, description=(
        "the rounds' planner's search budget per instance (deterministic)"))
    capacity_offsets: list[int] = Field(default_factory=lambda: [0], min_length=1, max_length=8, description=(
        "the package offsets of the teams each round flies: its instances are split evenly into one contiguous "
        "group per offset, and a group flies the round's team with that many packages more (at least 1 package; "
        "range and speed unchanged): [0] = the round's own team alone, [-1, 0] = half the instances one package "
        "lighter, a harder load the allocation also learns on (codesign_core/learning/self_improvement.py: "
        "round_teams); the talent search and the evaluation fly the team itself"))

    @model_validator(mode="after")
    def _consistent(self) -> SelfImprovementConfig:
        if self.rollouts % self.symmetries:
            raise ValueError(f"symmetries {self.symmetries} must divide rollouts {self.rollouts}")
        if self.talent_candidates == 1:
            raise ValueError("talent_candidates 1 is the current team alone: use 0 (off) or >= 2")
        offsets = self.capacity_offsets
        if len(set(offsets)) != len(offsets) or any(abs(o) > 8 for o in offsets):
            raise ValueError(f"capacity_offsets {offsets} must be distinct, each in -8..8")
        if offsets != [0] and self.window > 1:
            raise ValueError("capacity_offsets other than [0] need window 1 (a window replays each earlier round "
                             "on one team)")
        if len(offsets) > self.instances:
            raise ValueError(f"{len(offsets)} capacity_offsets need at least as many instances, got {self.instances}")
        if self.talent_search_instances is not None and self.talent_search_instances > self.instances:
            raise ValueError(f"talent_search_instances {self.talent_search_instances} must not exceed instances "
                             f"{self.instances}")
        if self.planner_instances > self.instances:
            raise ValueError(f"planner_instances {self.planner_instances} must not exceed instances {self.instances}")
        return self


class TrainingExecutionConfig(_Strict):
    """Where a training runs and how often it saves itself: settings that change no result."""

    executor: Literal["threads", "processes", "ray"] = Field(
        "ray", description="where the reproduction's trainings run side by side (one training per core)")
    device: Literal["auto", "cpu", "cuda"] = Field("auto", description=(
        "where the network trains: auto = CUDA when present, else the CPU (codesign_core/policy/device.py)"))
    checkpoint_every: int = Field(1, ge=1, le=10**6, description="PPO updates between checkpoints")
    keep_checkpoints: int = Field(3, ge=1, le=1000, description="most recent checkpoints kept on disk")


#: the groups of the training section, by name
TRAINING_GROUPS: dict[str, type[_Strict]] = {"ppo": PPOConfig, "network": NetworkConfig, "imitation": ImitationConfig,
                                             "self_improvement": SelfImprovementConfig,
                                             "execution": TrainingExecutionConfig}
#: the groups' own prefixes in the flat training section of configurations written before the groups
#: (``imitation_decisions`` is ``imitation.decisions``); the other groups' keys kept their names
_FLAT_PREFIXES: dict[str, str] = {"imitation": "imitation_", "self_improvement": "self_improvement_"}


def _flat_training_keys() -> dict[str, tuple[str, str]]:
    keys: dict[str, tuple[str, str]] = {}
    for group, model in TRAINING_GROUPS.items():
        for name in model.model_fields:
            keys[f"{_FLAT_PREFIXES.get(group, '')}{name}"] = (group, name)
    return keys


#: flat key of the training section before the groups -> (group, key) today
FLAT_TRAINING_KEYS: dict[str, tuple[str, str]] = _flat_training_keys()


def grouped_training(section: Any) -> Any:
    """A training section (a mapping) with the flat keys of configurations written before the groups
    (``n_envs``, ``self_improvement_rounds``, ...) moved into their groups (``ppo.n_envs``,
    ``self_improvement.rounds``): how old ``config.yaml`` files, checkpoints and ``--config`` files are read.
    A key set both ways is refused. Anything else is returned as it is, for the model to judge."""
    if not isinstance(section, dict) or not any(key in FLAT_TRAINING_KEYS for key in section):
        return section
    grouped = {key: value for key, value in section.items() if key not in FLAT_TRAINING_KEYS}
    for key, value in section.items():
        if key in FLAT_TRAINING_KEYS:
            group, name = FLAT_TRAINING_KEYS[key]
            holder = grouped.setdefault(group, {})
            if not isinstance(holder, dict):
                continue  # the model names the group that is not a mapping
            if name in holder:
                raise ValueError(f"{key} and {group}.{name} are the same setting: set it once")
            grouped[group] = {**holder, name: value}
    return grouped


class TrainingConfig(_Strict):
    """A training: the problem it learns (``n_tasks`` tasks, ``n_uavs`` UAVs), how many training seeds a
    reproduction trains, and its groups: ``ppo``, ``network``, ``imitation`` (the warm start before PPO),
    ``self_improvement`` (the rounds after it) and ``execution`` (where it runs). Every float must be finite;
    at most 10^12 decisions. A flat section of an older configuration is read through :func:`grouped_training`."""

    n_tasks: int = Field(50, ge=1, le=1000, description="tasks of a training instance")
    n_uavs: int = Field(5, ge=1, le=100, description="UAVs of the team")
    seeds: int = Field(1, ge=1, le=32, description="independent training seeds of every learned policy "
                                                  "of a reproduction (co-design and baselines, both cases)")
    ppo: PPOConfig = PPOConfig()
    network: NetworkConfig = NetworkConfig()
    imitation: ImitationConfig = ImitationConfig()
    self_improvement: SelfImprovementConfig = SelfImprovementConfig()
    execution: TrainingExecutionConfig = TrainingExecutionConfig()

    @model_validator(mode="before")
    @classmethod
    def _read_flat_keys(cls, data: Any) -> Any:
        return grouped_training(data)

    def updated(self, changes: dict[str, Any]) -> TrainingConfig:
        """This training with ``changes`` (grouped settings, e.g. ``{"ppo": {"total_decisions": 512}}``)
        merged in and checked as a configuration's training section is."""
        return TrainingConfig.model_validate(deep_merge(self.model_dump(), grouped_training(changes)))

    @property
    def warm_start_learning_rate(self) -> float:
        """The warm start's Adam learning rate (``imitation.learning_rate``, else PPO's)."""
        return self.imitation.learning_rate or self.ppo.learning_rate

    @property
    def rounds_learning_rate(self) -> float:
        """The rounds' Adam learning rate (``self_improvement.learning_rate``, else PPO's)."""
        return self.self_improvement.learning_rate or self.ppo.learning_rate

    def inert_settings(self) -> tuple[str, ...]:
        """The settings (dotted, inside this section) that change nothing here because the stage they tune
        is off: the warm start's when ``imitation.decisions`` is 0 (its OR-Tools budget also under the nearest
        teacher), the rounds' when ``self_improvement.rounds`` is 0. A run folder made with them resumes under
        other values."""
        inert: list[str] = []
        if self.imitation.decisions == 0:
            inert += [f"imitation.{key}" for key in ImitationConfig.model_fields if key != "decisions"]
        elif self.imitation.teacher != "ortools":
            inert.append("imitation.ortools_solutions")
        if self.self_improvement.rounds == 0:
            inert += [f"self_improvement.{key}" for key in SelfImprovementConfig.model_fields if key != "rounds"]
        else:
            if self.self_improvement.talent_candidates == 0:
                inert += ["self_improvement.talent_spread", "self_improvement.front_candidates",
                          "self_improvement.talent_search_instances"]
            if self.self_improvement.planner_instances == 0:
                inert.append("self_improvement.planner_solutions")
        return tuple(inert)


class RunConfig(_Strict):
    """Everything a run needs; ``seed`` is the master seed every stage derives its seeds from."""

    preset: str = "custom"
    seed: int = Field(0, ge=0, le=2**32 - 1)
    split: Literal["dev", "test"] = Field("test", description=(
        "which held-out instances the run's evaluation plays and which training seeds it uses: test (a run's "
        "report: its headline) or dev (every selection: ablations, comparisons, tuning; `codesign evaluate` by "
        "default, and `codesign lab ablate` and `nested` always). Test runs train with seeds of their own, 1000 and "
        "up, which no selection uses"))
    cases: tuple[Literal["mrta", "srta"], ...] = Field(CASES, description=(
        "the cases the run reproduces: mrta (the team), srta (the single robot), or both (the default); "
        "a case's results do not depend on whether the other one runs beside it"))
    uav: dict[str, float] = Field(default_factory=dict, description="overrides of UAVConstants (finite, >= 0)")
    mrta: MrtaCaseConfig = MrtaCaseConfig()
    srta: SrtaCaseConfig = SrtaCaseConfig()
    pareto: ParetoConfig = ParetoConfig()
    boundary: BoundaryConfig = BoundaryConfig()
    execution: ExecutionConfig = ExecutionConfig()
    evaluation: EvaluationConfig = EvaluationConfig()
    training: TrainingConfig = TrainingConfig()

    @field_validator("uav")
    @classmethod
    def _known_constants(cls, value: dict[str, float]) -> dict[str, float]:
        known = set(UAVConstants().as_dict())
        unknown = sorted(set(value) - known)
        if unknown:
            raise ValueError(f"unknown UAV constant(s): {', '.join(unknown)}")
        negative = sorted(name for name, number in value.items() if number < 0)
        if negative:  # finiteness is checked by the model (allow_inf_nan=False)
            raise ValueError(f"UAV constant(s) must be >= 0: {', '.join(negative)}")
        return value

    @field_validator("cases")
    @classmethod
    def _cases_in_order(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        if not value:
            raise ValueError("name at least one case (mrta, srta)")
        if len(set(value)) < len(value):
            raise ValueError(f"a case is named twice: {', '.join(value)}")
        return tuple(case for case in CASES if case in value)  # the report and the costs list them in this order

    @model_validator(mode="after")
    def _srta_training(self) -> RunConfig:
        self.case_training("srta")  # unknown keys and bad values are refused here, as in the training section
        for case in self.cases:  # the search's Pareto candidates are the envelope's points
            training = self.case_training(case)
            if (training.self_improvement.front_candidates and "self_improvement.front_candidates"
                    not in training.inert_settings() and getattr(self, case).capacity_model != "front_envelope"):
                where = "srta.training" if case == "srta" else "training"
                raise ValueError(f"{where}.self_improvement.front_candidates needs {case}.capacity_model: "
                                 "front_envelope (the talent search flies the envelope's Pareto designs)")
        return self

    def case_training(self, case: str) -> TrainingConfig:
        """The training settings of ``case``'s trainings: the training section, for SRTA with
        ``srta.training``'s overrides and a single UAV."""
        if case != "srta":
            return self.training
        try:
            return TrainingConfig.model_validate(deep_merge(self.training.model_dump(), {**self.srta.training,
                                                                                         "n_uavs": 1}))
        except ValidationError as exc:
            first = exc.errors()[0]
            where = "".join(f".{part}" for part in first["loc"])
            raise ValueError(f"srta.training{where}: {first['msg'].removeprefix('Value error, ')}") from None

    def for_case(self, case: str) -> RunConfig:
        """This configuration as one case's stages read it: SRTA trains with :meth:`case_training` (one
        UAV, ``srta.training``'s overrides) and is evaluated with one UAV at the scales' task counts."""
        if case != "srta":
            return self
        scales = [f"{s.n_tasks}x1" for s in parse_scales(",".join(self.evaluation.scales))]
        return self.model_copy(update={"training": self.case_training("srta"),
                                       "evaluation": self.evaluation.model_copy(update={"scales": scales})})

    def uav_constants(self) -> UAVConstants:
        return UAVConstants(**self.uav)

    def inert_settings(self) -> tuple[str, ...]:
        """Dotted keys that change no result of this configuration (:meth:`TrainingConfig.inert_settings`;
        the generalization budgets when it plays no generalization scale)."""
        inert = [f"training.{key}" for key in self.training.inert_settings()]
        inert += [f"srta.training.{key}" for key in self.case_training("srta").inert_settings()]
        if not self.evaluation.generalization_scales:
            inert += ["evaluation.generalization_episodes", "evaluation.generalization_ortools_episodes"]
        return tuple(inert)

    def case_bounds(self, case: str) -> MorphologyBounds:
        """Morphology bounds of ``case`` ('mrta' or 'srta')."""
        if case not in CASES:
            raise ConfigError(f"unknown case '{case}' (choose from {', '.join(CASES)})")
        cfg = getattr(self, case)
        if cfg.bounds is not None:
            return cfg.bounds.to_bounds()
        mrta = self.mrta.bounds.to_bounds() if self.mrta.bounds is not None else MRTA_BOUNDS
        return mrta if case == "mrta" else srta_bounds(self.srta.upper_scale, mrta)

    def training_seeds(self) -> list[int]:
        """The training seeds of a reproduction: ``seed``, ``seed + 1``, ... (``training.seeds`` of them,
        modulo 1000), shifted by :data:`TEST_TRAINING_SEEDS_FROM` in a test-split run, so that the trainings
        a headline reports are never ones a selection (ablation, nested, a dev run) trained. Evaluation
        instances derive from ``seed`` and ``split`` alone, so every training seed plays the same instances."""
        return training_seed_numbers(self.seed, self.training.seeds, self.split)

    def boundary_settings(self, case: str) -> dict[str, Any]:
        """The boundary section as ``case``'s boundary fit reads it (``tasks.pareto.fit_talent_boundary``'s
        ``settings``): the case's own speed quantiles where it sets them."""
        settings = self.boundary.model_dump(mode="json")
        if getattr(self, case).speed_quantiles is not None:
            settings["speed_quantiles"] = list(getattr(self, case).speed_quantiles)
        return settings

    def case_seed(self, case: str) -> int:
        """Master seed of one case's stages, derived from the run seed (MRTA and SRTA differ)."""
        import numpy as np

        state = np.random.SeedSequence([self.seed, CASES.index(case)]).generate_state(1, dtype=np.uint32)
        return int(state[0])

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)


def preset_dict(name: str) -> dict[str, Any]:
    """The raw YAML mapping of a shipped preset."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset '{name}' (choose from {', '.join(PRESETS)})")
    text = resources.files("codesign_core").joinpath("presets", f"{name}.yaml").read_text()
    return yaml.safe_load(text) or {}


def read_yaml_file(path: Path) -> dict[str, Any]:
    """Read a user YAML file with the safe loader; its top level must be a mapping.

    Only a regular file of at most 16 MiB, nested at most 64 levels, is read (:func:`codesign_core.io.read_yaml_file`):
    a FIFO, a device (``/dev/zero``), a larger file or a deeper document raises :class:`ConfigError`.
    """
    from codesign_core.io import read_yaml_file as read_user_yaml

    data = read_user_yaml(Path(path), "config file", error=ConfigError)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path} must hold a mapping at the top level")
    return data


def deep_merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in update.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = deep_merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def resolve_config(
    preset: str = "quick", config_file: Path | None = None, overrides: dict[str, Any] | None = None
) -> RunConfig:
    """Preset <- file <- overrides (nested dicts, ``None`` values ignored) -> validated :class:`RunConfig`."""
    data = deep_merge(grouped_config(preset_dict(preset)), {"preset": preset})
    if config_file is not None:
        data = deep_merge(data, grouped_config(read_yaml_file(config_file)))
    data = deep_merge(data, grouped_config(_drop_none(overrides or {})))
    return validated_config(data)


def dotted_items(overrides: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """``overrides`` (grouped settings) as (dotted key, value) pairs: ``network.decision_features``, False."""
    return [item for key, value in overrides.items()
            for item in (dotted_items(value, f"{prefix}{key}.") if isinstance(value, dict)
                         else [(f"{prefix}{key}", value)])]


def grouped_config(data: dict[str, Any]) -> dict[str, Any]:
    """A configuration mapping with its training sections (``training``, ``srta.training``) grouped
    (:func:`grouped_training`), so that an older flat layer merges with a grouped one key by key."""
    data = dict(data)
    try:
        if "training" in data:
            data["training"] = grouped_training(data["training"])
        if isinstance(data.get("srta"), dict) and "training" in data["srta"]:
            data["srta"] = {**data["srta"], "training": grouped_training(data["srta"]["training"])}
    except ValueError as exc:
        raise ConfigError(f"invalid configuration: {exc}") from None
    return data


def validated_config(data: Any) -> RunConfig:
    """``data`` (a configuration as a file holds it) as a :class:`RunConfig`, typed as a file is read: every
    section a mapping, a whole number neither a bool nor a string, a number not a string (pydantic's strict
    JSON mode, where a list stands for a tuple and a whole number for a float). Raises :class:`ConfigError`
    (one line) otherwise."""
    try:
        text = json.dumps(data, default=_not_plain)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"invalid configuration: {exc}") from None
    try:
        return RunConfig.model_validate_json(text, strict=True)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc)) from None


def _not_plain(value: Any) -> Any:
    raise TypeError(f"a {type(value).__name__} value is no configuration value (write numbers, strings, lists "
                    "and mappings)")


def format_validation_error(exc: ValidationError, what: str = "invalid configuration",
                            top: str | None = "config") -> str:
    """First pydantic error as ``WHAT: key.path: message`` (plus a count of the others), one line. An error
    of the whole model (no key path) is placed at ``top`` (None: no key path shown)."""
    errors = exc.errors()
    first = errors[0]
    where = ".".join(str(p) for p in first["loc"]) or top
    message = first["msg"].removeprefix("Value error, ")
    if first["type"] in ("model_type", "dict_type"):  # JSON's word for it is "object"
        message = "must be a mapping (a section of key: value entries)"
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"{what}: {where + ': ' if where else ''}{message}{more}"


def _drop_none(data: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for key, value in data.items():
        if isinstance(value, dict):
            value = _drop_none(value)
            if value:
                out[key] = value
        elif value is not None:
            out[key] = value
    return out
