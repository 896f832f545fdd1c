"""Talent boundary model (paper eq. 3, 5, 7-8; docs/design.md §4) and the talent decoder.

Fitted on the Pareto front with scikit-learn, stored as plain JSON coefficients (never pickle; the layout
and checks of ``boundary.json`` are the pydantic model :class:`BoundaryFile`):

* range bounds: ``[min, max]`` of the Pareto points' range (not wider);
* speed band given range: quantile regressions ``Q(q_lo | R)`` and ``Q(q_hi | R)``, polynomial in R
  (levels default to 0.05 / 0.95 as the paper states; the authors' code used 0.9);
* capacity surface ``f_S``: polynomial regression of capacity on (R, v); by default the paper's
  least-squares quadratic (terms 1, R, v, R^2, R v, v^2); optionally of higher degree and fitted to a low
  quantile of capacity (the single-robot front needs both, see ``docs/pareto.md``).

Decoder (paper eq. 7-8), for network outputs ``y = (y1, y2)`` in [0, 1]^2::

    R = y1 (R_max - R_min) + R_min
    v = y2 (Q_hi(R) - Q_lo(R)) + Q_lo(R)
    C = clip(floor(f_S(R, v)), C_min, C_max)

Capacity is rounded *down* so a decoded design never carries more packages than the surface promises.

The floor costs capacity wherever the front lies above the surface: on a least-squares fit about half of
the Pareto points carry one package more than the decoder gives at their own (R, v). The optional
**front envelope** (``capacity_model="front_envelope"``, not the paper's) decodes instead the most packages
any Pareto design offers at no less range and speed::

    C = max { C_i : R_i >= R and v_i >= v }     (the surface's C where no Pareto point qualifies)

which is exact at every Pareto point (a larger C_i there would dominate it) and achievable everywhere a
Pareto point qualifies (that design carries C at range >= R and speed >= v). The file then stores the
Pareto points' talents.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import pandas as pd
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    model_validator,
)

from codesign_core.config import format_validation_error
from codesign_core.io import SCHEMA_VERSION, CorruptFileError, atomic_write_text, read_json_file
from codesign_core.limits import MAX_CAPACITY, MAX_RANGE_KM, MAX_SPEED_KMH, is_whole_number
from codesign_core.talents.pareto import beyond_front_mask
from codesign_core.vocabulary import TALENT_COLUMNS, talent_array

#: how decoded capacity is read: the surface floored (the paper), or the front's envelope (see above)
CAPACITY_MODELS: tuple[str, ...] = ("surface", "front_envelope")
#: relative depths at which the beyond-front share is also reported (see :func:`measure_beyond_front`)
BEYOND_DEPTHS: tuple[float, ...] = (0.01, 0.05)


def capacity_exponents(degree: int) -> list[tuple[int, int]]:
    """Exponents (i, j) of the monomials R^i v^j of the capacity surface, by total degree, R first.

    Degree 2 gives the paper's terms 1, R, v, R^2, R v, v^2.
    """
    return [(total - j, j) for total in range(degree + 1) for j in range(total + 1)]


def capacity_terms(degree: int) -> list[str]:
    """Readable names of the monomials, e.g. ``['1', 'R', 'v', 'R^2', 'R*v', 'v^2']`` for degree 2."""
    def name(i: int, j: int) -> str:
        parts = [f"R^{i}" if i > 1 else "R"] * (i > 0) + [f"v^{j}" if j > 1 else "v"] * (j > 0)
        return "*".join(parts) or "1"

    return [name(i, j) for i, j in capacity_exponents(degree)]


def capacity_features(range_km: np.ndarray, speed_kmh: np.ndarray, degree: int = 2) -> np.ndarray:
    """Design matrix of the capacity surface, shape (n, number of terms), columns :func:`capacity_terms`."""
    r, v = np.asarray(range_km, float), np.asarray(speed_kmh, float)
    return np.stack([r**i * v**j for i, j in capacity_exponents(degree)], axis=-1)


def speed_band_features(range_km: np.ndarray, degree: int) -> np.ndarray:
    """Polynomial features of range for the quantile band, shape (n, degree + 1): 1, R, ..., R^degree."""
    r = np.asarray(range_km, float)
    return np.stack([r**k for k in range(degree + 1)], axis=-1)


@dataclass(frozen=True)
class TalentBoundary:
    """The fitted boundary of the talent Pareto front; see the module docstring for the equations."""

    range_min_km: float
    range_max_km: float
    speed_quantiles: tuple[float, float]
    speed_degree: int
    speed_lower_coef: tuple[float, ...]  # polynomial coefficients in R, constant term first
    speed_upper_coef: tuple[float, ...]
    capacity_coef: tuple[float, ...]  # coefficients of capacity_terms(capacity_degree)
    capacity_r2: float
    capacity_min: int
    capacity_max: int
    capacity_degree: int = 2
    capacity_quantile: float | None = None  # None: least squares (the paper)
    beyond_front_fraction: float = float("nan")  # measured share of decoded talents beyond the front
    beyond_front_deep: tuple[float, ...] = ()  # share beyond the front by more than each of BEYOND_DEPTHS
    beyond_front_samples: int = 0
    n_pareto_points: int = 0
    case: str = "mrta"
    # the front envelope's points (range km, speed km/h, capacity); empty: the surface decodes capacity
    capacity_envelope: tuple[tuple[float, float, int], ...] = ()

    # ------------------------------------------------------------------ model
    def speed_band(self, range_km: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) speed limits in km/h at the given ranges; lower <= upper everywhere."""
        x = speed_band_features(range_km, self.speed_degree)
        lo, hi = x @ np.asarray(self.speed_lower_coef), x @ np.asarray(self.speed_upper_coef)
        return np.minimum(lo, hi), np.maximum(lo, hi)  # guard against crossing quantile fits

    def capacity_surface(self, range_km: np.ndarray, speed_kmh: np.ndarray) -> np.ndarray:
        """f_S(R, v): the continuous capacity predicted by the quadratic surface."""
        return capacity_features(range_km, speed_kmh, self.capacity_degree) @ np.asarray(self.capacity_coef)

    @property
    def capacity_model(self) -> str:
        """``front_envelope`` when the boundary holds envelope points, else ``surface`` (the paper)."""
        return "front_envelope" if self.capacity_envelope else "surface"

    def decoded_capacity(self, range_km: np.ndarray, speed_kmh: np.ndarray) -> np.ndarray:
        """Whole packages (int64) at ``range_km`` x ``speed_kmh`` (same shape, (n,)): the surface floored
        (paper eq. 8), or with the front envelope the most any Pareto design offers at no less range and
        speed (the floored surface where none does); clipped to [capacity_min, capacity_max]."""
        capacity = np.floor(self.capacity_surface(range_km, speed_kmh))
        if self.capacity_envelope:
            front = np.asarray(self.capacity_envelope, dtype=float)  # (m, 3)
            covers = (front[None, :, 0] >= range_km[:, None]) & (front[None, :, 1] >= speed_kmh[:, None])
            offered = np.where(covers, front[None, :, 2], -np.inf).max(axis=1)
            capacity = np.where(np.isfinite(offered), offered, capacity)
        return np.clip(capacity, self.capacity_min, self.capacity_max).astype(np.int64)

    def decode(self, y: np.ndarray) -> dict[str, np.ndarray]:
        """Paper eq. 7-8: ``y`` of shape (n, 2) in [0, 1]^2 -> talents.

        Returns a mapping with ``range_km`` (float), ``speed_kmh`` (float) and ``capacity`` (int64)
        arrays of shape (n,). Values of ``y`` outside [0, 1] are clipped (the policy's Gaussian samples
        can leave the unit square); NaN raises ``ValueError``.
        """
        y = np.atleast_2d(np.asarray(y, dtype=float))
        if y.ndim != 2 or y.shape[1] != 2:
            raise ValueError(f"y must have shape (n, 2), got {y.shape}")
        if not np.isfinite(y).all():
            raise ValueError("y contains NaN or infinite values")
        y = np.clip(y, 0.0, 1.0)
        range_km = y[:, 0] * (self.range_max_km - self.range_min_km) + self.range_min_km
        lower, upper = self.speed_band(range_km)
        speed_kmh = y[:, 1] * (upper - lower) + lower
        return {"range_km": range_km, "speed_kmh": speed_kmh, "capacity": self.decoded_capacity(range_km, speed_kmh)}

    def encode(self, range_km: np.ndarray, speed_kmh: np.ndarray) -> np.ndarray:
        """The inverse of :meth:`decode` for range and speed: the points (n, 2) of the unit square that decode
        to ``range_km`` x ``speed_kmh`` (each (n,)); a talent pair outside the range bounds or the speed band
        at its range falls outside [0, 1]^2."""
        r, v = np.asarray(range_km, dtype=float), np.asarray(speed_kmh, dtype=float)
        lower, upper = self.speed_band(r)
        y_range = (r - self.range_min_km) / (self.range_max_km - self.range_min_km)
        y_speed = (v - lower) / np.where(upper > lower, upper - lower, np.inf)
        return np.stack([y_range, y_speed], axis=-1)

    def within(self, talents: np.ndarray) -> np.ndarray:
        """Whether talent vectors (n, 3) lie in the region the decoder can produce: range within the
        bounds, speed within the band at that range, capacity at most the decoded capacity there."""
        talents = np.atleast_2d(np.asarray(talents, dtype=float))
        r, v, c = talents[:, 0], talents[:, 1], talents[:, 2]
        lower, upper = self.speed_band(r)
        decoded = self.decoded_capacity(r, v)
        return (r >= self.range_min_km) & (r <= self.range_max_km) & (v >= lower) & (v <= upper) & (c <= decoded)

    # ------------------------------------------------------------------ persistence
    def to_dict(self) -> dict:
        """The layout of ``boundary.json`` (:class:`BoundaryFile`), written as it is, unchecked; the
        ``capacity_envelope`` section only with the front-envelope decoder."""
        data = BoundaryFile.from_boundary(self).model_dump()
        if data["capacity_envelope"] is None:
            del data["capacity_envelope"]
        return data

    def save(self, path: str | Path) -> None:
        """Write the boundary as JSON, atomically."""
        atomic_write_text(Path(path), json.dumps(self.to_dict(), indent=2, allow_nan=True) + "\n")

    @classmethod
    def from_dict(cls, data: Mapping) -> TalentBoundary:
        """The boundary of a :meth:`to_dict` layout; one that fails :class:`BoundaryFile`'s checks raises
        ``CorruptFileError`` with a one-line message naming the field (``invalid talent boundary: field: ...``)."""
        try:
            return BoundaryFile.model_validate(data).to_boundary()
        except ValidationError as exc:  # the checks across sections have no field path
            raise CorruptFileError(format_validation_error(exc, "invalid talent boundary", top=None)) from None

    @classmethod
    def load(cls, path: str | Path) -> TalentBoundary:
        """Read a boundary written by :meth:`save`; a missing or malformed file raises ``CorruptFileError``.

        The file must be a regular file of at most 16 MiB of JSON nested at most 64 levels
        (:func:`codesign_core.io.read_json_file`), and its model must pass :class:`BoundaryFile`'s checks.
        """
        path = Path(path)
        data = read_json_file(path, "boundary file")
        try:
            return cls.from_dict(data)
        except CorruptFileError as exc:
            raise CorruptFileError(f"{path}: {exc}") from None


# ---------------------------------------------------------------------- the file: boundary.json
def _whole(value):
    """A whole number read from a boundary file (an integral float is accepted, 2.5, inf or true is not)."""
    if not is_whole_number(value):
        raise ValueError(f"must be a whole number, got {value!r}")
    return int(value)


Whole = Annotated[int, BeforeValidator(_whole)]
# strict: a number in the file is a number (a string "1.5" or a bool is refused)
Number = Annotated[float, Field(strict=True)]
RangeKm = Annotated[float, Field(strict=True, gt=0.0, le=MAX_RANGE_KM, description=f"km, in (0, {MAX_RANGE_KM:g}]")]
Level = Annotated[float, Field(strict=True, gt=0.0, lt=1.0, description="a quantile level in (0, 1)")]
Statistic = Annotated[float, Field(strict=True, allow_inf_nan=True,
                                    description="a measured score or share; NaN: not measured")]
BEYOND_FRONT_DEFINITION = ("share of decoded talents (uniform y in [0,1]^2) that dominate a Pareto point; "
                           "deeper_than d: that still do with range and speed divided by 1 + d")


class _Section(BaseModel):
    """Base of the file's models: unknown keys refused, every float finite unless it is a :data:`Statistic`."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class RangeSection(_Section):
    """``range_km``: the range bounds of the decoder, km."""

    min: RangeKm
    max: RangeKm


class SpeedBandSection(_Section):
    """``speed_band``: speed quantile regressions in km/h, polynomials in the range R (km), constant first."""

    quantiles: Annotated[list[Level], Field(min_length=2, max_length=2, description="[low, high] levels")]
    degree: Annotated[Whole, Field(ge=1, le=3)]
    features: list[str]  # descriptive ("R^0", "R^1", ...): written, not read
    lower_coef: list[Number]
    upper_coef: list[Number]


class CapacitySection(_Section):
    """``capacity_surface``: f_S(R, v) in packages, R in km and v in km/h; capacity bounds in packages."""

    degree: Annotated[Whole, Field(ge=1, le=6)]
    fit: str  # descriptive ("least squares" or "quantile q"): written, not read
    quantile: Level | None  # None: least squares (the paper)
    terms: list[str]  # descriptive (capacity_terms(degree)): written, not read
    coef: list[Number]
    r2: Statistic
    min: Whole
    max: Whole
    decode: str  # descriptive: written, not read


class EnvelopeSection(_Section):
    """``capacity_envelope``: the Pareto points' talents the front-envelope decoder reads, one
    ``[range km, speed km/h, capacity]`` per point (docs/pareto.md)."""

    definition: str  # descriptive: written, not read
    points: Annotated[list[tuple[RangeKm, Annotated[float, Field(strict=True, gt=0.0, le=MAX_SPEED_KMH)],
                                 Annotated[Whole, Field(ge=1, le=MAX_CAPACITY)]]], Field(min_length=1)]


ENVELOPE_DEFINITION = ("decoded capacity at (R, v): the most packages of a Pareto point with range >= R and "
                       "speed >= v (the floored surface where none has)")


class BeyondFrontSection(_Section):
    """``beyond_front``: the shares measured by :func:`measure_beyond_front` (NaN: not measured)."""

    definition: str  # descriptive: written, not read
    samples: Annotated[Whole, Field(ge=0)]
    fraction: Statistic
    deeper_than: dict[str, Statistic]  # keyed by str(depth), one per BEYOND_DEPTHS


class BoundaryFile(_Section):
    """The layout of ``boundary.json`` and its checks; :meth:`to_boundary` and :meth:`from_boundary` convert.

    Field by field (pydantic): range bounds finite in (0, 1000] km; quantile levels in (0, 1); speed band
    of degree 1-3, capacity surface of degree 1-6, finite coefficients; capacity bounds whole numbers of
    packages. Across fields (:meth:`_usable`): range min <= max; quantile levels low < high; one
    coefficient per term; 1 <= capacity min <= max <= 1000 packages (the talent limits of
    :mod:`codesign_core.limits`); lower and upper speeds finite and within (0, 500] km/h over the whole
    range (sampled at 101 ranges); the capacity surface finite over the band.
    """

    schema_version: Literal[SCHEMA_VERSION]
    kind: Literal["talent_boundary"]
    case: str
    n_pareto_points: Annotated[Whole, Field(ge=0)]
    range_km: RangeSection
    speed_band: SpeedBandSection
    capacity_surface: CapacitySection
    capacity_envelope: EnvelopeSection | None = None  # the front-envelope decoder; absent: the surface's
    beyond_front: BeyondFrontSection

    @model_validator(mode="before")
    @classmethod
    def _is_a_boundary(cls, data):
        if not isinstance(data, Mapping) or data.get("kind") != "talent_boundary":
            raise ValueError("not a talent boundary file")
        return dict(data)

    @model_validator(mode="after")
    def _usable(self) -> BoundaryFile:
        """The checks across fields; each message starts with the field it names."""
        rng, band, cap = self.range_km, self.speed_band, self.capacity_surface
        if not rng.min <= rng.max:
            raise ValueError(f"range_km: min {rng.min!r} exceeds max {rng.max!r}")
        if not band.quantiles[0] < band.quantiles[1]:
            raise ValueError(f"speed_band.quantiles: levels must satisfy 0 < low < high < 1, got {band.quantiles}")
        for field, coef, degree, terms in (
            ("speed_band.lower_coef", band.lower_coef, band.degree, band.degree + 1),
            ("speed_band.upper_coef", band.upper_coef, band.degree, band.degree + 1),
            ("capacity_surface.coef", cap.coef, cap.degree, len(capacity_exponents(cap.degree))),
        ):
            if len(coef) != terms:
                raise ValueError(f"{field}: {len(coef)} coefficients do not match degree {degree}")
        if not 1 <= cap.min <= cap.max <= MAX_CAPACITY:
            raise ValueError(f"capacity_surface.min/max: must satisfy 1 <= min <= max <= {MAX_CAPACITY}, got "
                             f"{cap.min}, {cap.max}")
        missing = [str(d) for d in BEYOND_DEPTHS if str(d) not in self.beyond_front.deeper_than]
        if missing:
            raise ValueError(f"beyond_front.deeper_than: missing depth {', '.join(missing)}")
        boundary = self.to_boundary()
        ranges = np.linspace(rng.min, rng.max, 101)
        with np.errstate(all="ignore"):
            x = speed_band_features(ranges, band.degree)
            for field, coef in (("speed_band.lower_coef", band.lower_coef), ("speed_band.upper_coef", band.upper_coef)):
                speeds = x @ np.asarray(coef)
                wrong = ~(np.isfinite(speeds) & (speeds > 0) & (speeds <= MAX_SPEED_KMH))
                if wrong.any():
                    i = int(np.flatnonzero(wrong)[0])
                    raise ValueError(f"{field}: speed {speeds[i]:.4g} km/h at range {ranges[i]:.4g} km is outside "
                                     f"(0, {MAX_SPEED_KMH:g}] km/h")
            lower, upper = boundary.speed_band(ranges)
            grid = np.linspace(0.0, 1.0, 21)
            r = np.repeat(ranges, grid.size)
            v = np.repeat(lower, grid.size) + np.tile(grid, ranges.size) * np.repeat(upper - lower, grid.size)
            if not np.isfinite(boundary.capacity_surface(r, v)).all():
                raise ValueError("capacity_surface.coef: the surface overflows within the speed band")
        return self

    def to_boundary(self) -> TalentBoundary:
        """The boundary this file describes (NaN beyond-front depths: ``beyond_front_deep=()``)."""
        band, cap, beyond = self.speed_band, self.capacity_surface, self.beyond_front
        deep = tuple(beyond.deeper_than[str(d)] for d in BEYOND_DEPTHS)
        return TalentBoundary(
            range_min_km=self.range_km.min,
            range_max_km=self.range_km.max,
            speed_quantiles=(band.quantiles[0], band.quantiles[1]),
            speed_degree=band.degree,
            speed_lower_coef=tuple(band.lower_coef),
            speed_upper_coef=tuple(band.upper_coef),
            capacity_coef=tuple(cap.coef),
            capacity_r2=cap.r2,
            capacity_min=cap.min,
            capacity_max=cap.max,
            capacity_degree=cap.degree,
            capacity_quantile=cap.quantile,
            beyond_front_fraction=beyond.fraction,
            beyond_front_deep=() if all(math.isnan(x) for x in deep) else deep,
            beyond_front_samples=beyond.samples,
            n_pareto_points=self.n_pareto_points,
            case=self.case,
            capacity_envelope=() if self.capacity_envelope is None else tuple(
                (float(r), float(v), int(c)) for r, v, c in self.capacity_envelope.points),
        )

    @classmethod
    def from_boundary(cls, b: TalentBoundary) -> BoundaryFile:
        """The file of a boundary, values as they are and unchecked (``model_construct``): writing never
        refuses a boundary, reading checks it."""
        deep = b.beyond_front_deep or (float("nan"),) * len(BEYOND_DEPTHS)
        return cls.model_construct(
            schema_version=SCHEMA_VERSION,
            kind="talent_boundary",
            case=b.case,
            n_pareto_points=b.n_pareto_points,
            range_km=RangeSection.model_construct(min=b.range_min_km, max=b.range_max_km),
            speed_band=SpeedBandSection.model_construct(
                quantiles=list(b.speed_quantiles),
                degree=b.speed_degree,
                features=[f"R^{k}" for k in range(b.speed_degree + 1)],
                lower_coef=list(b.speed_lower_coef),
                upper_coef=list(b.speed_upper_coef),
            ),
            capacity_surface=CapacitySection.model_construct(
                degree=b.capacity_degree,
                fit="least squares" if b.capacity_quantile is None else f"quantile {b.capacity_quantile}",
                quantile=b.capacity_quantile,
                terms=capacity_terms(b.capacity_degree),
                coef=list(b.capacity_coef),
                r2=b.capacity_r2,
                min=b.capacity_min,
                max=b.capacity_max,
                decode="floor, clipped to [min, max]" if not b.capacity_envelope else
                "where no Pareto point has range >= R and speed >= v: floor, clipped to [min, max]",
            ),
            capacity_envelope=None if not b.capacity_envelope else EnvelopeSection.model_construct(
                definition=ENVELOPE_DEFINITION, points=[tuple(point) for point in b.capacity_envelope]),
            beyond_front=BeyondFrontSection.model_construct(
                definition=BEYOND_FRONT_DEFINITION,
                samples=b.beyond_front_samples,
                fraction=b.beyond_front_fraction,
                deeper_than={str(d): f for d, f in zip(BEYOND_DEPTHS, deep)},
            ),
        )


def fit_boundary(
    pareto: pd.DataFrame,
    *,
    quantiles: tuple[float, float] = (0.05, 0.95),
    speed_degree: int = 2,
    capacity_degree: int = 2,
    capacity_quantile: float | None = None,
    beyond_front_samples: int = 10_000,
    seed: int = 0,
    case: str = "mrta",
    capacity_model: str = "surface",
) -> TalentBoundary:
    """Fit the boundary model to Pareto points (columns ``range_km``, ``speed_kmh``, ``capacity``).

    ``capacity_model``: ``surface`` (the paper) or ``front_envelope`` (the boundary keeps the points'
    talents and decodes capacity from them; the surface is still fitted, for points no Pareto point
    covers). The beyond-front shares are measured on ``beyond_front_samples`` uniform draws of ``y`` in
    [0, 1]^2 (seeded), see :func:`measure_beyond_front`.
    """
    from sklearn.linear_model import LinearRegression, QuantileRegressor
    from sklearn.metrics import r2_score

    q_lo, q_hi = quantiles
    if not 0.0 < q_lo < q_hi < 1.0:
        raise ValueError(f"quantile levels must satisfy 0 < low < high < 1, got {quantiles}")
    if not 1 <= speed_degree <= 3:
        raise ValueError(f"speed band degree must be 1, 2 or 3, got {speed_degree}")
    if capacity_quantile is not None and not 0.0 < capacity_quantile < 1.0:
        raise ValueError(f"capacity quantile must lie in (0, 1), got {capacity_quantile}")
    if not 1 <= capacity_degree <= 6:
        raise ValueError(f"capacity surface degree must lie in 1..6, got {capacity_degree}")
    if capacity_model not in CAPACITY_MODELS:
        raise ValueError(f"capacity model must be one of {', '.join(CAPACITY_MODELS)}, got {capacity_model!r}")
    if len(pareto) < 2 * (speed_degree + 1) or len(pareto) < len(capacity_exponents(capacity_degree)) + 1:
        raise ValueError(f"too few Pareto points ({len(pareto)}) to fit the boundary model")
    r = pareto["range_km"].to_numpy(float)
    v = pareto["speed_kmh"].to_numpy(float)
    cap = pareto["capacity"].to_numpy(float)

    # Quantile regressions: alpha=0 (sklearn's default L1 penalty biases the fit), exact LP via HiGHS.
    band_x = speed_band_features(r, speed_degree)
    coefs = []
    for q in (q_lo, q_hi):
        model = QuantileRegressor(quantile=q, alpha=0.0, solver="highs", fit_intercept=False).fit(band_x, v)
        coefs.append(tuple(float(c) for c in model.coef_))

    surface_x = capacity_features(r, v, capacity_degree)
    if capacity_quantile is None:  # the paper: least squares
        surface_coef = LinearRegression(fit_intercept=False).fit(surface_x, cap).coef_
    else:  # a conservative surface: a low quantile of capacity given (R, v); columns scaled for the LP
        scale = np.where(surface_x.std(axis=0) > 0, surface_x.std(axis=0), 1.0)
        model = QuantileRegressor(quantile=capacity_quantile, alpha=0.0, solver="highs", fit_intercept=False)
        surface_coef = model.fit(surface_x / scale, cap).coef_ / scale
    r2 = float(r2_score(cap, surface_x @ surface_coef))

    boundary = TalentBoundary(
        range_min_km=float(r.min()),
        range_max_km=float(r.max()),
        speed_quantiles=(float(q_lo), float(q_hi)),
        speed_degree=int(speed_degree),
        speed_lower_coef=coefs[0],
        speed_upper_coef=coefs[1],
        capacity_coef=tuple(float(c) for c in surface_coef),
        capacity_r2=r2,
        capacity_min=int(cap.min()),
        capacity_max=int(cap.max()),
        capacity_degree=int(capacity_degree),
        capacity_quantile=None if capacity_quantile is None else float(capacity_quantile),
        n_pareto_points=len(pareto),
        case=case,
        capacity_envelope=() if capacity_model == "surface" else tuple(
            (float(a), float(b), int(c)) for a, b, c in zip(r, v, cap)),
    )
    shares = measure_beyond_front(boundary, pareto, beyond_front_samples, seed)
    return dataclasses.replace(boundary, beyond_front_fraction=shares[0], beyond_front_deep=tuple(shares[1:]),
                               beyond_front_samples=int(beyond_front_samples))


def measure_beyond_front(
    boundary: TalentBoundary, pareto: pd.DataFrame, samples: int, seed: int = 0
) -> tuple[float, ...]:
    """How often decoded talents are not achievable: (strict share, share deeper than each BEYOND_DEPTHS).

    A decoded talent vector is *beyond the front* if it dominates some Pareto point. It is beyond by more
    than a relative depth ``d`` if it still dominates one when its range and its speed are each divided by
    ``1 + d`` (equivalently: it dominates a Pareto point whose range and speed are scaled by ``1 + d``).
    Depth separates points a hair outside a finitely sampled front from real overreach.
    """
    if samples < 1:
        raise ValueError(f"samples must be >= 1, got {samples}")
    y = np.random.default_rng(seed).uniform(size=(samples, 2))
    points = talent_array(boundary.decode(y))
    front = pareto[list(TALENT_COLUMNS)].to_numpy(float)
    shares = [float(beyond_front_mask(points, front).mean())]
    for depth in BEYOND_DEPTHS:
        scaled = front * np.array([1.0 + depth, 1.0 + depth, 1.0])
        shares.append(float(beyond_front_mask(points, scaled).mean()))
    return tuple(shares)
