"""A campaign spec (TOML): distributions or grids over the initial state, vehicle variants, law
settings; and its split into deterministic chunks.

Layout (every key optional but ``[[law]]`` and ``[[vehicle]]`` default to one nominal entry)::

    [campaign]
    runs = 100000          # total, split evenly over every (law, vehicle) pair
    chunk_runs = 20000     # runs per chunk (one Parquet file, one Dask task)
    seed = 1
    dt_s = 0.02
    horizon_s = 10.0

    [initial]     # a number, {uniform = [lo, hi]}, {normal = [mean, std]} or {grid = [...]}
    position_error_m = {uniform = [0.0, 2.0]}   # ‖p(0)‖, direction uniform on the sphere
    velocity_m_s = {uniform = [0.0, 1.0]}       # ‖v(0)‖, direction uniform
    tilt_deg = {uniform = [0.0, 180.0]}         # angle of n(0) from e3, azimuth uniform
    rate_rad_s = {uniform = [0.0, 1.0]}         # ‖ω(0)‖ (projected onto nᵀω = 0)

    [[law]]                # preset (paper / flight) plus any key of config.build_controller
    name = "paper"
    preset = "paper"

    [[law]]                # FlightLaw, as fly builds it for the preset (vt_offboard.campaign.flown)
    name = "fly"
    preset = "flight"
    flight_law = true
    disturbance_bw = 0.0   # fly's own options: drag_per_mass, drag_max, disturbance_bw,
                           # no_hover_estimate (unset: the preset's)

    [[vehicle]]            # control mode, delay and any Runs parameter (distributions allowed)
    name = "lagged"
    control = "sampled"
    rate_lag_s = 0.05

Frame: z-up, SI; degrees only in this text. A chunk's runs are drawn from
``numpy.random.default_rng([seed, chunk])``: the same chunk gives the same runs on any machine.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from vt_offboard.campaign.flown import FLIGHT_OPTIONS, flight_config
from vt_offboard.campaign.sim import Runs, SimSettings
from vt_offboard.config import FlyCommand, build_controller
from vt_offboard.control.presets import PRESETS
from vt_offboard.control.vector_thrust import VectorThrustController
from vt_offboard.errors import ConfigError
from vt_offboard.flight import FlightConfig

Array = NDArray[np.float64]
_N = TypeVar("_N", int, float)

INITIAL_KEYS = ("position_error_m", "velocity_m_s", "tilt_deg", "rate_rad_s")
VEHICLE_PARAMS = (
    "mass_scale",
    "inertia_scale",
    "drag_per_mass",
    "rate_lag_s",
    "max_rate_rad_s",
    "thrust_max_m_s2",
    "thrust_curve_quadratic",
    "gust_std_m_s",
    "noise_position_m",
    "noise_velocity_m_s",
    "noise_attitude_rad",
    "noise_rate_rad_s",
)
VEHICLE_KEYS = ("name", "share", "control", "delay_steps", "wind_m_s", "settle_s", *VEHICLE_PARAMS)
LAW_KEYS = (
    "name",
    "preset",
    "gains_xy",
    "gains_z",
    "lyapunov",
    "v_theta",
    "v_theta_k",
    "eps",
    "alpha",
    "k_theta",
    "v_omega",
    "k_omega",
    "g",
    "g_box",
    "flight_law",
    *FLIGHT_OPTIONS,
)
CAMPAIGN_KEYS = ("name", "runs", "chunk_runs", "seed", "dt_s", "horizon_s")

#: The default campaign (``vt-offboard campaign --preset robustness``): 10⁶ runs sized for a
#: two-core laptop: 6 s flights, the law sampled at the bridge's 50 Hz on the vehicle variants;
#: the nominal model (1) flies the continuous law (4 evaluations a step, so half a share) for
#: the theorem checks. Three laws: the paper's and flight presets, and flight with a barrier.
ROBUSTNESS_TOML = """
[campaign]
name = "robustness"
runs = 1_000_000
chunk_runs = 25_000
seed = 2026
dt_s = 0.02
horizon_s = 6.0

[initial]
position_error_m = {uniform = [0.0, 2.0]}
velocity_m_s = {uniform = [0.0, 1.0]}
tilt_deg = {uniform = [0.0, 180.0]}
rate_rad_s = {uniform = [0.0, 1.0]}

[[law]]
name = "paper"
preset = "paper"

[[law]]
name = "flight"
preset = "flight"

[[law]]
name = "flight-barrier"
preset = "flight"
v_theta = "barrier"
v_theta_k = 10.0
eps = 1.9

[[vehicle]]
name = "nominal"
share = 0.5
control = "continuous"

[[vehicle]]
name = "bridge"
control = "sampled"

[[vehicle]]
name = "lag-limits"
control = "sampled"
inertia_scale = {uniform = [1.0, 1.5]}
rate_lag_s = 0.03
max_rate_rad_s = 6.0
thrust_max_m_s2 = 19.6

[[vehicle]]
name = "mass-thrust-error"
control = "sampled"
settle_s = 1.0
mass_scale = {uniform = [0.9, 1.1]}
thrust_max_m_s2 = 19.6
thrust_curve_quadratic = {uniform = [0.0, 0.2]}

[[vehicle]]
name = "windy-noisy"
control = "sampled"
settle_s = 1.0
delay_steps = 1
drag_per_mass = 0.3
wind_m_s = {uniform = [0.0, 0.3]}
gust_std_m_s = 0.2
noise_position_m = 0.01
noise_velocity_m_s = 0.02
noise_attitude_rad = 0.005
noise_rate_rad_s = 0.02
"""

#: ``vt-offboard campaign --preset flight``: the law ``fly`` flies (FlightLaw, the ``flight``
#: preset: drag feed-forward and its in-flight estimate, the disturbance observer, the
#: hover-thrust filter) against the paper's law with the same gains (the compiled kernel, what
#: the ``robustness`` campaign flies), on the honest vehicle: PX4 SIH's drag (1 /s), a 20 ms
#: estimate latency with estimate noise, a rate loop (50 ms lag, 6 rad/s), thrust up to twice
#: the hover (the command's 0..1 at a hover thrust of 0.5); calm, and in a steady wind of up to
#: 1.5 m/s (a push of up to 1.5 m/s² through the drag; no gusts, so that "converged" keeps its
#: meaning). 10 s flights: fly's command limits (3 rad/s a body axis) make a recovery from a
#: large tilt take longer than the kernel's, which has none. FlightLaw is Python (~20 ms of CPU
#: a run): small chunks, so that a resumed campaign loses little.
FLIGHT_TOML = """
[campaign]
name = "flight"
runs = 20_000
chunk_runs = 1_000
seed = 2026
dt_s = 0.02
horizon_s = 10.0

[initial]
position_error_m = {uniform = [0.0, 2.0]}
velocity_m_s = {uniform = [0.0, 1.0]}
tilt_deg = {uniform = [0.0, 180.0]}
rate_rad_s = {uniform = [0.0, 1.0]}

[[law]]
name = "paper-law"
preset = "flight"
g = 9.80665

[[law]]
name = "fly"
preset = "flight"
flight_law = true

[[vehicle]]
name = "honest"
control = "sampled"
settle_s = 1.0
delay_steps = 1
rate_lag_s = 0.05
max_rate_rad_s = 6.0
thrust_max_m_s2 = 19.6133
drag_per_mass = 1.0
noise_position_m = 0.01
noise_velocity_m_s = 0.02
noise_attitude_rad = 0.005
noise_rate_rad_s = 0.02

[[vehicle]]
name = "honest-windy"
control = "sampled"
settle_s = 1.0
delay_steps = 1
rate_lag_s = 0.05
max_rate_rad_s = 6.0
thrust_max_m_s2 = 19.6133
drag_per_mass = 1.0
wind_m_s = {uniform = [0.0, 1.5]}
noise_position_m = 0.01
noise_velocity_m_s = 0.02
noise_attitude_rad = 0.005
noise_rate_rad_s = 0.02
"""

PRESET_SPECS = {"robustness": ROBUSTNESS_TOML, "flight": FLIGHT_TOML}


@dataclass(frozen=True, slots=True)
class Dist:
    """One sampled quantity: a constant, uniform, normal, or a grid (cycled over the runs)."""

    kind: str
    args: tuple[float, ...]

    @classmethod
    def parse(cls, where: str, raw: Any) -> Dist:
        """From its TOML value; :class:`ConfigError` names the key."""
        if isinstance(raw, int | float) and not isinstance(raw, bool):
            return cls("const", (float(raw),))
        if isinstance(raw, dict) and len(raw) == 1:
            ((kind, args),) = raw.items()
            if kind in ("uniform", "normal") and _numbers(args, 2):
                lo, hi = (float(a) for a in args)
                if kind == "uniform" and hi < lo:
                    raise ConfigError(f"{where}: uniform needs lo ≤ hi, got {args}")
                if kind == "normal" and hi < 0:
                    raise ConfigError(f"{where}: normal needs std ≥ 0, got {args}")
                return cls(kind, (lo, hi))
            if kind == "grid" and isinstance(args, list) and args and _numbers(args, len(args)):
                return cls("grid", tuple(float(a) for a in args))
        raise ConfigError(
            f"{where}: expected a number, {{uniform = [lo, hi]}}, {{normal = [mean, std]}} "
            f"or {{grid = [...]}}, got {raw!r}"
        )

    def sample(self, rng: np.random.Generator, count: int, grid_index: NDArray[np.int64]) -> Array:
        """``count`` values; a grid takes ``values[grid_index % len]``."""
        if self.kind == "const":
            return np.full(count, self.args[0])
        if self.kind == "uniform":
            return rng.uniform(self.args[0], self.args[1], count)
        if self.kind == "normal":
            return rng.normal(self.args[0], self.args[1], count)
        vals = np.asarray(self.args)
        return np.asarray(vals[grid_index % vals.shape[0]], dtype=float)


def _numbers(x: Any, k: int) -> bool:
    return (
        isinstance(x, list)
        and len(x) == k
        and all(
            isinstance(a, int | float) and not isinstance(a, bool) and math.isfinite(a) for a in x
        )
    )


@dataclass(frozen=True, slots=True)
class Group:
    """One (law, vehicle) pair: its controller settings, vehicle variant and runs."""

    index: int
    law_name: str
    vehicle_name: str
    law: dict[str, Any]
    vehicle: dict[str, Any]
    runs: int

    def controller(self) -> VectorThrustController:
        """The law of this group (a FlightLaw group's at ``fly``'s gravity unless ``g`` is
        given)."""
        settings = {
            k: v
            for k, v in self.law.items()
            if k not in ("name", "preset", "flight_law", *FLIGHT_OPTIONS)
        }
        base = dict(PRESETS[self.law.get("preset", "paper")])
        if self.flown:
            base["g"] = FlyCommand().law.gravity
        base.update(settings)
        base["g_box"] = tuple(base["g_box"])
        return build_controller(**base)

    @property
    def flown(self) -> bool:
        """Whether FlightLaw flies this group (``flight_law = true``), not the law's kernel."""
        return bool(self.law.get("flight_law", False))

    def flight_config(self) -> FlightConfig | None:
        """A FlightLaw group's :class:`FlightConfig`: ``fly``'s for the law's preset and the
        group's flight options (:func:`~vt_offboard.campaign.flown.flight_config`); None for
        a kernel group."""
        if not self.flown:
            return None
        options = {k: self.law[k] for k in FLIGHT_OPTIONS if k in self.law}
        return flight_config(str(self.law.get("preset", "paper")), options)

    @property
    def settings_control(self) -> str:
        """``continuous`` or ``sampled``."""
        return str(self.vehicle.get("control", "continuous"))

    @property
    def nominal(self) -> bool:
        """The paper's model (1) exactly: no vehicle option, continuous law (theorem checks)."""
        return self.settings_control == "continuous" and not any(
            k in self.vehicle for k in (*VEHICLE_PARAMS, "wind_m_s", "delay_steps", "settle_s")
        )


@dataclass(frozen=True, slots=True)
class Chunk:
    """Runs ``[start, start + count)`` of group ``group`` (global index ``index``)."""

    index: int
    group: int
    start: int
    count: int
    first_run_id: int


@dataclass(frozen=True, slots=True)
class CampaignSpec:
    """A parsed, validated campaign."""

    name: str
    runs: int
    chunk_runs: int
    seed: int
    dt_s: float
    horizon_s: float
    initial: dict[str, Dist]
    groups: tuple[Group, ...]
    source: str

    @property
    def digest(self) -> str:
        """A hash of what determines the results (a resumed campaign must match it)."""
        return hashlib.sha256(self.source.encode()).hexdigest()[:16]

    def chunks(self) -> list[Chunk]:
        """Every chunk, in order; run ids are global and contiguous."""
        out: list[Chunk] = []
        rid = 0
        for g in self.groups:
            for start in range(0, g.runs, self.chunk_runs):
                count = min(self.chunk_runs, g.runs - start)
                out.append(Chunk(len(out), g.index, start, count, rid))
                rid += count
        return out

    def settings(self, group: Group) -> SimSettings:
        """The integrator settings of a group."""
        control = group.settings_control
        if control not in ("continuous", "sampled"):
            raise ConfigError(
                f"vehicle {group.vehicle_name}: control must be continuous or sampled"
            )
        return SimSettings(
            dt_s=self.dt_s,
            horizon_s=self.horizon_s,
            control=control,  # type: ignore[arg-type]
            delay_steps=int(group.vehicle.get("delay_steps", 0)),
            settle_window_s=float(group.vehicle.get("settle_s", 0.0)),
        )


def _table(where: str, raw: Any, keys: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(raw, dict):
        raise ConfigError(f"{where} must be a table")
    unknown = sorted(set(raw) - set(keys))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(keys)}")
    return raw


def parse_spec(text: str, *, runs: int | None = None, where: str = "spec") -> CampaignSpec:
    """A :class:`CampaignSpec` from TOML text (``runs`` overrides ``[campaign] runs``)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: not valid TOML: {exc}") from exc
    _table(where, data, ("campaign", "initial", "law", "vehicle"))
    camp = _table(f"{where} [campaign]", data.get("campaign", {}), CAMPAIGN_KEYS)
    total = runs if runs is not None else _number(where, "runs", camp.get("runs", 10_000), int)
    chunk_runs = _number(where, "chunk_runs", camp.get("chunk_runs", 20_000), int)
    if total < 1 or chunk_runs < 1:
        raise ConfigError(f"{where}: runs and chunk_runs must be ≥ 1")
    init_raw = _table(f"{where} [initial]", data.get("initial", {}), INITIAL_KEYS)
    defaults: dict[str, Any] = {
        "position_error_m": {"uniform": [0.0, 2.0]},
        "velocity_m_s": 0.0,
        "tilt_deg": {"uniform": [0.0, 180.0]},
        "rate_rad_s": 0.0,
    }
    initial = {
        k: Dist.parse(f"{where} initial.{k}", init_raw.get(k, defaults[k])) for k in INITIAL_KEYS
    }
    laws = data.get("law", [{"name": "paper", "preset": "paper"}])
    vehicles = data.get("vehicle", [{"name": "nominal"}])
    if not (isinstance(laws, list) and laws and isinstance(vehicles, list) and vehicles):
        raise ConfigError(f"{where}: [[law]] and [[vehicle]] must be arrays of tables")
    pairs = [(la, ve) for la in laws for ve in vehicles]
    weights = []
    for _, ve_raw in pairs:
        w = ve_raw.get("share", 1.0) if isinstance(ve_raw, dict) else 1.0
        if not (isinstance(w, int | float) and math.isfinite(w) and w > 0):
            raise ConfigError(f"{where}: vehicle share must be a number > 0, got {w!r}")
        weights.append(float(w))
    shares = _split(total, weights)
    groups = []
    for i, (la_raw, ve_raw) in enumerate(pairs):
        la = _table(f"{where} [[law]]", la_raw, LAW_KEYS)
        ve = _table(f"{where} [[vehicle]]", ve_raw, VEHICLE_KEYS)
        if la.get("preset", "paper") not in PRESETS:
            raise ConfigError(f"{where}: law preset must be one of {', '.join(PRESETS)}")
        share = shares[i]
        g = Group(
            i, str(la.get("name", f"law{i}")), str(ve.get("name", f"vehicle{i}")), la, ve, share
        )
        try:  # the law's own checks (assumption (9), ε, gains) now, not on a worker
            g.controller()
            _check_flown(g)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{where} law {g.law_name}: {exc}") from exc
        if "delay_steps" in ve:
            _number(f"{where} vehicle {g.vehicle_name}", "delay_steps", ve["delay_steps"], int)
        if "settle_s" in ve:
            _number(f"{where} vehicle {g.vehicle_name}", "settle_s", ve["settle_s"], float)
        for k in (*VEHICLE_PARAMS, "wind_m_s"):
            if k in ve:
                Dist.parse(f"{where} vehicle {g.vehicle_name}.{k}", ve[k])
        groups.append(g)
    spec = CampaignSpec(
        name=str(camp.get("name", "campaign")),
        runs=total,
        chunk_runs=chunk_runs,
        seed=_number(where, "seed", camp.get("seed", 0), int),
        dt_s=_number(where, "dt_s", camp.get("dt_s", 0.02), float),
        horizon_s=_number(where, "horizon_s", camp.get("horizon_s", 10.0), float),
        initial=initial,
        groups=tuple(groups),  # a group may get 0 runs (a small --runs): it has no chunk
        source=json.dumps({"data": data, "runs": total}, sort_keys=True, default=str),
    )
    for g in spec.groups:
        spec.settings(g)
    return spec


def _check_flown(g: Group) -> None:
    """A FlightLaw group's settings: the flag a boolean, the flight options only with it
    (checked as ``fly`` checks them), a sampled vehicle with a rate loop (FlightLaw commands
    body rates once a step)."""
    flag = g.law.get("flight_law", False)
    if not isinstance(flag, bool):
        raise ConfigError(f"flight_law must be true or false, got {flag!r}")
    given = [k for k in FLIGHT_OPTIONS if k in g.law]
    if not flag:
        if given:
            raise ConfigError(f"{', '.join(given)} set a FlightLaw: they need flight_law = true")
        return
    g.flight_config()
    if g.vehicle.get("control") != "sampled" or "rate_lag_s" not in g.vehicle:
        raise ConfigError(
            f"FlightLaw flies a sampled vehicle with a rate loop: vehicle {g.vehicle_name} "
            'needs control = "sampled" and rate_lag_s > 0'
        )


def _number(where: str, key: str, value: Any, kind: type[_N]) -> _N:
    """A finite number of ``kind`` from the spec, or a one-line :class:`ConfigError`."""
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or (kind is int and value != int(value)):
        name = "a whole number" if kind is int else "a number"
        raise ConfigError(f"{where}: {key} must be {name}, got {value!r}")
    return kind(value)


def _split(total: int, weights: list[float]) -> list[int]:
    """``total`` runs in proportion to ``weights`` (largest remainder; the sum is exact)."""
    wsum = sum(weights)
    exact = [total * w / wsum for w in weights]
    counts = [math.floor(x) for x in exact]
    order = sorted(range(len(weights)), key=lambda i: counts[i] - exact[i])
    for i in order[: total - sum(counts)]:
        counts[i] += 1
    return counts


def load_spec(path: str | Path, *, runs: int | None = None) -> CampaignSpec:
    """Parse a spec file."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read campaign spec {path}: {exc}") from exc
    return parse_spec(text, runs=runs, where=str(path))


def preset_spec(name: str, *, runs: int | None = None) -> CampaignSpec:
    """A named campaign (``robustness``, ``flight``)."""
    if name not in PRESET_SPECS:
        raise ConfigError(f"unknown campaign preset {name!r}; known: {', '.join(PRESET_SPECS)}")
    return parse_spec(PRESET_SPECS[name], runs=runs, where=f"preset {name}")


def _unit(rng: np.random.Generator, count: int) -> Array:
    """(count, 3) directions uniform on the sphere."""
    d = rng.normal(size=(count, 3))
    return np.asarray(d / np.linalg.norm(d, axis=1, keepdims=True), dtype=float)


@dataclass(frozen=True, slots=True)
class ChunkRuns:
    """A chunk's runs plus the sampled scalars the report slices on."""

    runs: Runs
    run_id: NDArray[np.int64]
    columns: dict[str, Array]


def chunk_runs(spec: CampaignSpec, chunk: Chunk) -> ChunkRuns:
    """The runs of ``chunk``: a function of (spec, chunk index) alone."""
    rng = np.random.default_rng([spec.seed, chunk.index])
    group = spec.groups[chunk.group]
    n = chunk.count
    j = np.arange(chunk.start, chunk.start + n, dtype=np.int64)  # the run's index in its group
    # grids: a mixed-radix counter over every grid quantity, in key order
    radix = 1
    cols: dict[str, Array] = {}
    for key in INITIAL_KEYS:
        d = spec.initial[key]
        cols[key] = d.sample(rng, n, j // radix)
        if d.kind == "grid":
            radix *= len(d.args)
    tilt = np.radians(cols["tilt_deg"])
    az = rng.uniform(0.0, 2.0 * math.pi, n)
    n0 = np.stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)], axis=1)
    p0 = _unit(rng, n) * cols["position_error_m"][:, None]
    v0 = _unit(rng, n) * cols["velocity_m_s"][:, None]
    w_dir = _unit(rng, n)
    w_dir -= (w_dir * n0).sum(axis=1, keepdims=True) * n0  # a rate about an axis ⊥ n
    w_norm = np.linalg.norm(w_dir, axis=1, keepdims=True)
    w_dir = np.where(w_norm > 1e-9, w_dir / np.maximum(w_norm, 1e-300), 0.0)
    omega0 = w_dir * cols["rate_rad_s"][:, None]
    cols["azimuth_deg"] = np.degrees(az)
    params: dict[str, Any] = {}
    ve = group.vehicle
    for key in VEHICLE_PARAMS:
        if key in ve:
            params[key] = Dist.parse(key, ve[key]).sample(rng, n, j)
            cols[key] = params[key]
    if "wind_m_s" in ve:
        speed = Dist.parse("wind_m_s", ve["wind_m_s"]).sample(rng, n, j)
        heading = rng.uniform(0.0, 2.0 * math.pi, n)
        params["wind_mean_m_s"] = np.stack(
            [speed * np.cos(heading), speed * np.sin(heading), np.zeros(n)], axis=1
        )
        cols["wind_m_s"] = speed
    run_id = np.arange(chunk.first_run_id, chunk.first_run_id + n, dtype=np.int64)
    with np.errstate(over="ignore"):  # modulo 2⁶⁴
        seed_key = np.uint64((spec.seed * 0x9E3779B97F4A7C15) % 2**64)
        seed = seed_key ^ run_id.astype(np.uint64)
    runs = Runs(p0=p0, v0=v0, n0=n0, omega0=omega0, seed=seed, **params)
    for i, ax in enumerate("xyz"):
        cols[f"p0_{ax}"] = p0[:, i]
        cols[f"v0_{ax}"] = v0[:, i]
        cols[f"omega0_{ax}"] = omega0[:, i]
    return ChunkRuns(runs, run_id, cols)
