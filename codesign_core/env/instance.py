"""MRTA-Flood instance generator (docs/design.md §5): a pure function of (seed, sizes, area, deadlines).

Random numbers come from a counter-based generator (SplitMix64 over (seed, scale, stream, index)), so a
batch of B instances is generated without a Python loop, and instance ``seed`` is the same whether it
is generated alone or in a batch. Training and evaluation use this same generator.

Layout of one instance (units km and hours): depot uniform in the square [0, area]^2, task locations
uniform in the same square, deadlines uniform in [deadline_min, deadline_max].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


def _splitmix64(x: np.ndarray) -> np.ndarray:
    """SplitMix64 finalizer (Steele, Lea & Flood 2014): a bijective 64-bit mix, vectorized."""
    with np.errstate(over="ignore"):
        z = x + _GOLDEN
        z = (z ^ (z >> np.uint64(30))) * _M1
        z = (z ^ (z >> np.uint64(27))) * _M2
        return z ^ (z >> np.uint64(31))


def counter_uniform(seeds: np.ndarray, stream: int, n: int, salt: int = 0) -> np.ndarray:
    """Uniform [0, 1) floats, shape (len(seeds), n), a pure function of (seed, salt, stream, index).

    53 random bits per float, as ``numpy.random.Generator.random`` uses.
    """
    seeds = np.asarray(seeds, dtype=np.uint64).reshape(-1, 1)
    with np.errstate(over="ignore"):
        key = _splitmix64(_splitmix64(seeds ^ np.uint64(salt)) + np.uint64(stream) * _M1)
        counters = np.arange(n, dtype=np.uint64)[None, :]
        bits = _splitmix64(key + counters * _GOLDEN)
    return (bits >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


@dataclass(frozen=True)
class InstanceSpec:
    """Sizes and ranges of generated instances."""

    n_tasks: int = 50
    n_uavs: int = 5
    area_km: float = 5.0
    deadline_min_h: float = 1.4
    deadline_max_h: float = 2.0

    def __post_init__(self) -> None:
        for name in ("n_tasks", "n_uavs"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not (np.isfinite(self.area_km) and self.area_km > 0):
            raise ValueError(f"area_km must be > 0, got {self.area_km!r}")
        if not 0 < self.deadline_min_h <= self.deadline_max_h:
            raise ValueError(
                f"deadlines need 0 < min <= max, got [{self.deadline_min_h}, {self.deadline_max_h}]"
            )

    @property
    def salt(self) -> int:
        """Mixes the task count into the random streams: a seed names a different instance at each task
        count, and the same instance (depot, tasks, deadlines) whatever the team size, so the single- and
        multi-robot cases are compared on the same instances."""
        return self.n_tasks << 20


@dataclass(frozen=True)
class Instances:
    """A batch of B instances: ``depot_xy_km`` (B, 2), ``task_xy_km`` (B, N, 2), ``deadline_h`` (B, N)."""

    seeds: np.ndarray
    depot_xy_km: np.ndarray
    task_xy_km: np.ndarray
    deadline_h: np.ndarray

    def __getitem__(self, i: int) -> Instance:
        return Instance(int(self.seeds[i]), self.depot_xy_km[i], self.task_xy_km[i], self.deadline_h[i])

    def __len__(self) -> int:
        return int(self.seeds.shape[0])

    def __iter__(self):
        return (self[i] for i in range(len(self)))


@dataclass(frozen=True)
class Instance:
    """One instance: ``depot_xy_km`` (2,), ``task_xy_km`` (N, 2), ``deadline_h`` (N,)."""

    seed: int
    depot_xy_km: np.ndarray
    task_xy_km: np.ndarray
    deadline_h: np.ndarray


def generate_instances(seeds, spec: InstanceSpec = InstanceSpec()) -> Instances:
    """Generate one instance per seed (non-negative integers below 2**63), vectorized over seeds."""
    seeds = np.atleast_1d(np.asarray(seeds))
    if seeds.ndim != 1 or not np.issubdtype(seeds.dtype, np.integer) or (seeds < 0).any():
        raise ValueError("instance seeds must be a 1-D array of non-negative integers")
    n = spec.n_tasks
    depot = counter_uniform(seeds, 0, 2, spec.salt) * spec.area_km
    tasks = counter_uniform(seeds, 1, 2 * n, spec.salt).reshape(-1, n, 2) * spec.area_km
    span = spec.deadline_max_h - spec.deadline_min_h
    deadlines = spec.deadline_min_h + counter_uniform(seeds, 2, n, spec.salt) * span
    return Instances(seeds.astype(np.int64), depot, tasks, deadlines)


#: the symmetries of the square [0, A]^2 (the dihedral group D4), numbered 0..7: bit 2 swaps x and y (first),
#: bit 0 mirrors x (x -> A - x), bit 1 mirrors y; 0 is the identity. Each keeps every distance, so an instance
#: and its images pose the same problem, which a network that reads coordinates sees eight ways.
SQUARE_SYMMETRIES = 8


def apply_square_symmetry(instances: Instances, symmetries, area_km: float) -> Instances:
    """The image of each instance under its symmetry (``symmetries`` (B,) in 0..7, see
    :data:`SQUARE_SYMMETRIES`): depot and task positions moved, seeds and deadlines kept. Symmetry 0 returns
    the positions unchanged, bit for bit."""
    symmetries = np.asarray(symmetries).reshape(-1)
    if (symmetries.shape[0] != len(instances) or not np.issubdtype(symmetries.dtype, np.integer)
            or (symmetries < 0).any() or (symmetries >= SQUARE_SYMMETRIES).any()):
        raise ValueError(f"need one symmetry in 0..{SQUARE_SYMMETRIES - 1} per instance")

    def image(xy: np.ndarray) -> np.ndarray:  # (B, ..., 2)
        s = symmetries.reshape((-1,) + (1,) * (xy.ndim - 2))
        xy = np.where((s & 4 > 0)[..., None], xy[..., ::-1], xy)
        x = np.where(s & 1 > 0, area_km - xy[..., 0], xy[..., 0])
        y = np.where(s & 2 > 0, area_km - xy[..., 1], xy[..., 1])
        return np.stack([x, y], axis=-1)

    return Instances(instances.seeds.copy(), image(instances.depot_xy_km), image(instances.task_xy_km),
                     instances.deadline_h.copy())


def rollout_symmetries(instances: int, rollouts: int, symmetries: int) -> np.ndarray | None:
    """The symmetry each episode plays when every instance's ``rollouts`` consecutive episodes are split over
    its first ``symmetries`` images, ``rollouts / symmetries`` consecutive episodes each: (instances x
    rollouts,), or None when ``symmetries`` is 1 (every episode plays the instance itself)."""
    if symmetries <= 1:
        return None
    return np.tile(np.repeat(np.arange(symmetries), rollouts // symmetries), instances)


#: The three instance streams. ``train`` feeds everything that learns or searches (PPO, the warm start's
#: teacher, the rounds, the talent search), ``dev`` every selection (ablations, comparisons, the nested
#: candidates, the sequential-design pick, preset tuning) and ``test`` the report's headline alone.
SPLITS: tuple[str, ...] = ("train", "dev", "test")
#: An instance seed is a 63-bit integer whose two top bits (62 and 61) name its stream: training instances are
#: every seed below 2**62 (bit 62 clear; the training samplers draw from [0, 2**62)), held-out ones have bit 62
#: set, and bit 61 tells test (set) from dev (clear). So no seed of one stream can equal a seed of another.
STREAM_SHIFT = 61
TRAINING_SEED_LIMIT = 1 << 62
_HELD_OUT_TAG = {"dev": 0b10, "test": 0b11}
_LOW_BITS = (1 << STREAM_SHIFT) - 1


def check_split(split: str, held_out: bool = True) -> str:
    """``split`` if it names a stream (a held-out one, ``dev`` or ``test``, when ``held_out``); ``ValueError``
    otherwise."""
    allowed = tuple(_HELD_OUT_TAG) if held_out else SPLITS
    if split not in allowed:
        raise ValueError(f"unknown split {split!r} (choose from {', '.join(allowed)})")
    return split


def instance_split(seeds) -> np.ndarray:
    """The stream of each instance seed (n,): ``"train"``, ``"dev"`` or ``"test"`` (see :data:`STREAM_SHIFT`)."""
    tags = np.atleast_1d(np.asarray(seeds, dtype=np.int64)) >> STREAM_SHIFT
    return np.where(tags < 0b10, "train", np.where(tags == 0b10, "dev", "test"))


def episode_seeds(master_seed: int, n_tasks: int, episodes: int, split: str) -> np.ndarray:
    """Held-out instance seeds (episodes,) of one task count and ``split`` (``dev`` or ``test``), derived from a
    master seed: the same for every policy and every team size (50/5 and 50/1 play the same instances). Dev and
    test draw from separate ``SeedSequence`` streams and carry their stream's tag in bits 61-62, so they are
    disjoint from each other and from every training instance by construction."""
    tag = _HELD_OUT_TAG[check_split(split)]
    state = np.random.SeedSequence([int(master_seed), int(n_tasks), 0x5E7, tag]).generate_state(2 * episodes,
                                                                                             np.uint32)
    pairs = state.reshape(episodes, 2).astype(np.uint64)
    raw = ((pairs[:, 0] << np.uint64(32)) | pairs[:, 1]) & np.uint64(_LOW_BITS)
    return (raw | np.uint64(tag << STREAM_SHIFT)).astype(np.int64)


def instance_digest(instance: Instance) -> str:
    """A 16-hex-digit fingerprint of an instance (depot, task positions, deadlines as float64 bytes):
    equal digests mean the same instance, so pairings across policies, cases and runs can be checked."""
    import hashlib

    digest = hashlib.sha256()
    for array in (instance.depot_xy_km, instance.task_xy_km, instance.deadline_h):
        digest.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
    return digest.hexdigest()[:16]
