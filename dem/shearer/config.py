"""The shearer scene configuration: every dimension of drum, coal wall, conveyor and arm.

A config is a frozen tree of dataclasses, resolved from a named preset plus overrides with
dotted keys (``drum.barrel_ratio=0.6``) and validated as a whole before anything is built:
every error names the key and the allowed range.

Units: SI (m, s, kg, deg for angles) except where the key says otherwise, following mining
practice: ``drum.rpm`` (rev/min) and ``haulage_speed`` (m/min). Derived SI values are
properties (:attr:`DrumConfig.omega` rad/s, :attr:`ShearerConfig.haulage_velocity` m/s).

Coordinates (docs/design.md §3): x = haulage direction along the face (+x), y = drum axis pointing
into the coal (face at y = 0, end plate at y = B), z up, floor at z = 0, conveyor on the
−y side. At t = 0 the drum axis passes through x = 0.

>>> from dem.shearer.config import resolve
>>> cfg = resolve("paper", {"drum.barrel_ratio": 0.6}, loading_mode="pushing")
>>> round(cfg.drum.barrel_diameter, 3)
0.54
"""
from __future__ import annotations

import dataclasses
import functools
import json
import math
import typing
from collections.abc import Iterable, Mapping
from dataclasses import field
from typing import Any, Literal

from pydantic import Field, StrictBool, StrictFloat, StrictInt, StrictStr
from pydantic.dataclasses import dataclass

from ..schema import CONFIG
from ..schema import validate as _validate_schema

__all__ = [
    "LOADING_MODES",
    "PRESETS",
    "PRESET_SCOPE",
    "ConfigError",
    "DrumConfig",
    "PicksConfig",
    "CoalWallConfig",
    "ConveyorConfig",
    "RangingArmConfig",
    "FloorConfig",
    "MeshConfig",
    "ZonesConfig",
    "MetricsConfig",
    "CoalConfig",
    "BondsConfig",
    "RunConfig",
    "CowlConfig",
    "ShearerConfig",
    "resolve",
    "parse_set",
    "allowed_keys",
]

LoadingMode = Literal["ejection", "pushing"]
LOADING_MODES: tuple[str, ...] = typing.get_args(LoadingMode)


class ConfigError(ValueError):
    """A shearer config value is unknown, of the wrong type, or outside its allowed range."""


# --------------------------------------------------------------------------- sections


@dataclass(frozen=True, config=CONFIG)
class DrumConfig:
    """The cutting drum (m unless stated)."""

    vane_diameter: StrictFloat = Field(0.90, gt=0.0, description="Dy: outer diameter of the helical vanes (blade tips), m")
    width: StrictFloat = Field(0.90, gt=0.0, description="B: drum width = web depth, face end (y = 0) to end plate outer face, m")
    barrel_ratio: StrictFloat = Field(0.50, gt=0.0, lt=1.0, description="Dg/Dy: barrel (hub) diameter over vane diameter")
    helical_angle: StrictFloat = Field(15.0, gt=0.0, lt=60.0, description="alpha, deg, from the plane perpendicular to the axis, at Dy")
    n_vanes: StrictInt = Field(3, ge=2, le=4, description="Z: number of vanes")
    vane_thickness: StrictFloat = Field(0.030, gt=0.0, description="normal thickness of a vane plate, m")
    end_plate_thickness: StrictFloat = Field(0.040, gt=0.0, description="end plate (deep end, y = B) thickness, m; its diameter is Dy")
    rpm: StrictFloat = Field(45.0, gt=0.0, description="rev/min; the sense of rotation follows loading_mode")
    min_vane_height: StrictFloat = Field(0.020, gt=0.0, description="smallest allowed (Dy - Dg)/2, m")
    floor_clearance: StrictFloat = Field(0.010, ge=0.0, description="lowest pick tip above the floor, m")
    start_engagement: StrictFloat = Field(1.0, ge=0.0, le=1.0, description="how far the drum is sumped in at t = 0: 1 = fully engaged (a steady cut), 0 = tangent")

    @property
    def barrel_diameter(self) -> float:
        """Dg = barrel_ratio·Dy, m."""
        return self.barrel_ratio * self.vane_diameter

    @property
    def vane_height(self) -> float:
        """Radial height of a vane, (Dy − Dg)/2, m."""
        return 0.5 * (self.vane_diameter - self.barrel_diameter)

    @property
    def lead(self) -> float:
        """Lead S = π·Dy·tan α: axial advance of one vane per turn, m."""
        return math.pi * self.vane_diameter * math.tan(math.radians(self.helical_angle))

    @property
    def axial_pitch(self) -> float:
        """S/Z: axial distance between adjacent vanes (centre lines, at fixed angle), m."""
        return self.lead / self.n_vanes

    @property
    def hub_helix_angle(self) -> float:
        """Helix angle at the barrel, deg: tan β_g = S/(π·Dg) = tan α/(Dg/Dy) (steepest)."""
        return math.degrees(math.atan(self.lead / (math.pi * self.barrel_diameter)))

    def vane_clearance(self, radius: float | None = None) -> float:
        """Clear gap between adjacent vanes measured normal to them at ``radius`` (m;
        default the barrel, where it is smallest): (S/Z)·cos β(r) − t, tan β(r) = S/(2πr)."""
        r = 0.5 * self.barrel_diameter if radius is None else radius
        cos_b = 2 * math.pi * r / math.hypot(2 * math.pi * r, self.lead)
        return self.axial_pitch * cos_b - self.vane_thickness

    @property
    def omega(self) -> float:
        """Magnitude of the angular velocity, rad/s (its sign: geometry.rotation_sign)."""
        return self.rpm * 2.0 * math.pi / 60.0


@dataclass(frozen=True, config=CONFIG)
class PicksConfig:
    """Picks: tapered square-section bits, radial, on the vane tips and the end plate rim."""

    per_vane: StrictInt = Field(6, ge=0, description="picks along each vane tip")
    end_plate: StrictInt = Field(8, ge=0, description="picks around the end plate rim")
    protrusion: StrictFloat = Field(0.060, gt=0.0, description="pick tip beyond the vane tip (radial), m")
    size: StrictFloat = Field(0.030, gt=0.0, description="side of the square pick base, m")
    tip_ratio: StrictFloat = Field(0.4, gt=0.0, le=1.0, description="side of the tip / side of the base")


@dataclass(frozen=True, config=CONFIG)
class CoalWallConfig:
    """The coal wall box ahead of the drum (m)."""

    length: StrictFloat = Field(2.5, gt=0.0, description="along x (haulage), m")
    depth: StrictFloat = Field(0.9, gt=0.0, description="along y (web depth), from the face y = 0, m")
    height: StrictFloat = Field(1.05, gt=0.0, description="along z, from the floor, m")


@dataclass(frozen=True, config=CONFIG)
class ConveyorConfig:
    """Armoured face conveyor along x on the −y side (m)."""

    gap: StrictFloat = Field(0.10, gt=0.0, description="face (y = 0) to the outer face of the near sidewall (y = −gap), m")
    width: StrictFloat = Field(0.70, gt=0.0, description="outer width, near sidewall to far sidewall, m")
    pan_height: StrictFloat = Field(0.10, gt=0.0, description="top of the pan (the groove floor) above the floor, m")
    pan_thickness: StrictFloat = Field(0.020, gt=0.0, description="pan plate thickness, m")
    sidewall_height: StrictFloat = Field(0.25, gt=0.0, description="near (face-side) sidewall top above the floor, m")
    far_sidewall_height: StrictFloat = Field(0.45, gt=0.0, description="far (spill plate) sidewall top above the floor, m")
    sidewall_thickness: StrictFloat = Field(0.020, gt=0.0, description="sidewall plate thickness, m")
    prefill_gap: StrictBool = Field(True, description="the gap behind the drum axis starts full of loose coal (a cut under way)")
    carries_away: StrictBool = Field(True, description="the chain carries off coal that lies in the groove (no pile builds up)")


@dataclass(frozen=True, config=CONFIG)
class RangingArmConfig:
    """Ranging arm: a box beside the drum's face end (y < 0), behind the axis (m)."""

    length: StrictFloat = Field(1.2, gt=0.0, description="from the drum axis back along −x, m")
    thickness: StrictFloat = Field(0.20, gt=0.0, description="along y, m")
    height: StrictFloat = Field(0.30, gt=0.0, description="along z, centred on the drum axis, m")
    clearance: StrictFloat = Field(0.010, gt=0.0, description="between the arm (y = −clearance) and the drum face end (y = 0), m")
    hauls: StrictBool = Field(True, description="the arm carries the drum: it moves with the haulage (no rotation)")


@dataclass(frozen=True, config=CONFIG)
class CowlConfig:
    """Cowl: a curved steel plate behind the drum (the side away from the uncut coal), carried
    by the ranging arm, as most shearers have; off by default (the source study's model names
    none). It wraps the back of the drum over the drum width (y from 0 to B) from its lower edge,
    ``floor_gap`` above the floor, up to ``top_angle`` above the horizontal through the axis."""

    enabled: StrictBool = Field(False, description="build the cowl")
    clearance: StrictFloat = Field(0.050, gt=0.0, description="radial gap between the pick-tip circle and the cowl's inner face, m (about 1.5 lump diameters)")
    thickness: StrictFloat = Field(0.020, gt=0.0, description="plate thickness, m")
    top_angle: StrictFloat = Field(45.0, ge=-60.0, le=90.0, description="upper edge, deg above the horizontal through the drum axis at its back")
    floor_gap: StrictFloat = Field(0.020, gt=0.0, description="lower edge above the floor, m")


@dataclass(frozen=True, config=CONFIG)
class FloorConfig:
    """Floor plane z = 0 (m)."""

    margin: StrictFloat = Field(0.30, ge=0.0, description="extent beyond the other parts on every side, m")


@dataclass(frozen=True, config=CONFIG)
class MeshConfig:
    """Mesh resolution."""

    segments_per_turn: StrictInt = Field(96, ge=12, le=2048, description="vane segments per 2π of wrap")
    vane_radial_divisions: StrictInt = Field(2, ge=1, le=64, description="vane triangles between barrel and vane tip")
    barrel_segments: StrictInt = Field(48, ge=8, le=1024, description="segments around the barrel")
    end_plate_segments: StrictInt = Field(64, ge=8, le=1024, description="segments around the end plate")
    floor_tile: StrictFloat = Field(0.25, gt=0.0, description="floor triangle pairs of about this size, m")


@dataclass(frozen=True, config=CONFIG)
class ZonesConfig:
    """Zones for the loading metrics (docs/design.md §4)."""

    conveyor_height: StrictFloat = Field(0.45, gt=0.0, description="top of the conveyor zone above the floor, m")
    n_sections: StrictInt = Field(6, ge=1, le=1000, description="web-depth sections of the wall (paper: 6 × 150 mm)")


@dataclass(frozen=True, config=CONFIG)
class MetricsConfig:
    """Metric settings (s, kg/m³)."""

    steady_window_start: StrictFloat = Field(4.0, ge=0.0, description="earliest start of the steady window, s (its start is chosen by MSER)")
    steady_window_end: StrictFloat = Field(10.0, gt=0.0, description="end of the steady window, s")
    bulk_density: StrictFloat = Field(0.0, ge=0.0, description="rho_bulk for the filling rate (Eq. 3), kg/m³; 0 = the named coal's measured pour")
    rest_speed: StrictFloat = Field(0.05, gt=0.0, description="cut coal out of the drum's reach and slower than this (m/s) has a fate")


@dataclass(frozen=True, config=CONFIG)
class CoalConfig:
    """Coal particles (docs/design.md §3.1): material, size and the named coal whose contact coefficients
    and rolling law they take (``model``, :mod:`dem.coals`; default ``coal-calibrated``, the
    coal whose heap `drumopt calibrate fit` matched to the source study's 37.8°). A named coal
    is a particle: its shape and size spread must be ``shape`` and ``radius_spread``, which
    default to the named coal's when ``coal.model`` is given (:func:`resolve`).

    ``youngs_modulus`` is the *reduced* stiffness of DEM practice (the source study's coal is
    4.25 GPa): 1e8 Pa makes the time step ~6.5x longer, and the metrics here are about
    particle transport, not contact stresses. It is reported in every summary."""

    model: StrictStr = Field("coal-calibrated", description="named coal (dem.coals): rolling law and friction pairs, calibrated to the heap")
    shape: StrictStr = Field("sphere", description='"sphere" or a lump of dem.clumps.SHAPES ("pyramid": the source study\'s)')
    radius: StrictFloat = Field(0.015, gt=0.0, description="volume-equivalent radius of a lump, m")
    radius_spread: StrictFloat = Field(0.10, ge=0.0, lt=0.5, description="radii uniform in radius × (1 ± spread)")
    density: StrictFloat = Field(1280.0, gt=0.0, description="particle density, kg/m³")
    youngs_modulus: StrictFloat = Field(1.0e8, gt=0.0, description="Pa (reduced; the source study's coal: 4.25e9)")
    poisson_ratio: StrictFloat = Field(0.28, ge=0.0, lt=0.5, description="Poisson's ratio")


@dataclass(frozen=True, config=CONFIG)
class BondsConfig:
    """Parallel bonds of the coal wall (docs/design.md §3.3; dem.bonds).

    Stiffness per unit area kn = Ē/(R1 + R2) with the bond modulus Ē = modulus_ratio × E
    (E = coal.youngs_modulus), ks = kn/(2(1 + ν)). With Ē = E (the default, PFC's convention)
    the bonds' stable step is ~0.55 of the contact (Rayleigh) step and sets dt. A quarter of E
    would make dt the contact step again (~1.8x fewer steps), but it was measured to stop a
    paper run: a parallel bond has no compressive failure, and a pick pressing a face lump
    into its bonded neighbours (716 N) compressed that bond to 30 % of a radius, the overlap
    limit. So the default stays 1; lower it only with a compressive check in mind.
    Strength: with the reduced E, the strain at failure of real coal (σt ≈ 1 MPa over
    E = 4.25 GPa, ε ≈ 2.4e-4) would give σc ≈ 2.5e4 Pa — only twice the weight stress of a
    1 m seam (ρ g H ≈ 1.3e4 Pa), and such a wall sheds its face lumps under gravity alone.
    Gravity does not scale with E, so σc = 2.5e5 Pa (≈ 20 ρ g H at full scale): the intact
    wall stands (tested), and the strain at failure, 2.4e-3, is still a displacement of
    tens of µm for 16–30 mm lumps, far below the picks' reach. τc = 2σc (coal's cohesion is
    about twice its tensile strength). σcc = 10σc: coal's uniaxial compressive strength is about
    ten times its tensile strength (as for most rock); a bond crushed past it breaks, as the
    source study's bonding model does, and the contact law acts in parallel with every intact
    bond whose spheres overlap (dem.bonds). The break displacement σc/kn does not depend on the
    bond radius; λ = 0.5 makes the bonded wall ~4x softer than λ = 1 (still as stiff as its
    particles' contacts) and doubles the bonds' stable step."""

    normal_strength: StrictFloat = Field(2.5e5, gt=0.0, description="σc, Pa")
    shear_strength: StrictFloat = Field(5.0e5, gt=0.0, description="τc, Pa")
    compressive_strength: StrictFloat = Field(2.5e6, gt=0.0, description="σcc, Pa: 10 σc, coal's ratio of compressive to tensile strength")
    radius_multiplier: StrictFloat = Field(0.5, gt=0.0, le=1.0, description="λ: bond radius λ·min(R1, R2)")
    modulus_ratio: StrictFloat = Field(1.0, gt=0.0, le=10.0, description="bond modulus Ē over the coal's Young's modulus")
    gap: StrictFloat = Field(0.1, ge=0.0, le=0.25, description="bond every pair closer than gap × the smallest radius")
    damping: StrictFloat = Field(0.1, ge=0.0, le=1.0, description="ratio of critical damping of the bond springs")


@dataclass(frozen=True, config=CONFIG)
class RunConfig:
    """Run settings that the scene needs to check (the wall must last the run)."""

    duration: StrictFloat = Field(10.0, gt=0.0, description="simulated time, s")
    # 0.3 of the bonds' Gershgorin period: 62 % of the stable limit measured on every preset's wall
    # (0.48; benchmarks/bond_step.py, docs/performance.md)
    dt_fraction: StrictFloat = Field(0.3, gt=0.0, le=1.0, description="time step as a fraction of the smaller of Rayleigh and bond steps")
    sample_interval: StrictFloat = Field(0.05, gt=0.0, description="timeseries sampling, s")
    activation_margin: StrictFloat = Field(2.0, ge=0.0, description="wall particles wake within the cutting radius + this × diameter")
    packing_friction: StrictFloat = Field(0.3, ge=0.0, le=2.0, description="sliding friction while the wall packing settles")
    crush_limit: StrictFloat = Field(0.01, gt=0.0, le=0.2, description=(
        "the run stops once more than this fraction of its particles (at least 20) was taken out as crushed fines"))


@dataclass(frozen=True, config=CONFIG)
class ShearerConfig:
    """The whole resolved scene config (frozen; :meth:`to_dict` is JSON-serialisable)."""

    preset: StrictStr = Field("paper", description="the preset the config was resolved from (smoke, lab, paper)")
    loading_mode: LoadingMode = Field("ejection", description="sense of rotation (see geometry.rotation_sign)")
    haulage_speed: StrictFloat = Field(1.65, ge=0.0, description="haulage speed along +x, m/min")
    drum: DrumConfig = field(default_factory=DrumConfig)
    picks: PicksConfig = field(default_factory=PicksConfig)
    coal_wall: CoalWallConfig = field(default_factory=CoalWallConfig)
    conveyor: ConveyorConfig = field(default_factory=ConveyorConfig)
    ranging_arm: RangingArmConfig = field(default_factory=RangingArmConfig)
    floor: FloorConfig = field(default_factory=FloorConfig)
    mesh: MeshConfig = field(default_factory=MeshConfig)
    zones: ZonesConfig = field(default_factory=ZonesConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    coal: CoalConfig = field(default_factory=CoalConfig)
    bonds: BondsConfig = field(default_factory=BondsConfig)
    run: RunConfig = field(default_factory=RunConfig)
    cowl: CowlConfig = field(default_factory=CowlConfig)

    # ---------------------------------------------------------------- layout (m)
    @property
    def haulage_velocity(self) -> float:
        """Haulage speed in m/s (along +x)."""
        return self.haulage_speed / 60.0

    @property
    def bulk_density(self) -> float:
        """Loose bulk density of the coal for the filling rate, kg/m³: ``metrics.bulk_density``
        if set (> 0), else the named coal's measured pour (``drumopt calibrate bulk-density``:
        its bulk solid fraction × ``coal.density``)."""
        if self.metrics.bulk_density > 0.0:
            return self.metrics.bulk_density
        from ..coals import load_coal

        return float(load_coal(self.coal.model).calibration["bulk_solid_fraction"]) * self.coal.density

    @property
    def cutting_radius(self) -> float:
        """Radius of the pick-tip circle, Dy/2 + protrusion, m."""
        return 0.5 * self.drum.vane_diameter + self.picks.protrusion

    @property
    def drum_center(self) -> tuple[float, float, float]:
        """Centre of the drum at t = 0: on its axis, at mid-width, m."""
        return (0.0, 0.5 * self.drum.width, self.cutting_radius + self.drum.floor_clearance)

    @property
    def coal_wall_bounds(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(lo, hi) corners of the coal wall box, m. It starts at x = R_c·(1 − e), e =
        ``drum.start_engagement``: at e = 1 (the default) the face ahead of the drum is the
        front half of its cutting circle, as in a cut along the face already under way (the
        swept pocket is removed: :func:`dem.shearer.coal_wall.pocket_mask`); at e = 0 the
        wall is tangent to the circle (a sump-in from outside the seam)."""
        x0 = self.cutting_radius * (1.0 - self.drum.start_engagement)
        w = self.coal_wall
        return (x0, 0.0, 0.0), (x0 + w.length, w.depth, w.height)

    @property
    def cowl_edges(self) -> tuple[float, float]:
        """(ψ_lo, ψ_hi), rad, of the cowl's lower and upper edges (ψ = 0 the top, −π/2 the back):
        the lower edge is the lowest angle at which the plate's outer face stays ``cowl.floor_gap``
        above the floor (the bottom, −π, if it clears the floor all round), the upper edge
        ``cowl.top_angle`` above the horizontal through the axis."""
        c = self.cowl
        r_out = self.cutting_radius + c.clearance + c.thickness
        lo = -math.acos(max(-1.0, min(1.0, (c.floor_gap - self.drum_center[2]) / r_out)))
        return lo, math.radians(c.top_angle) - 0.5 * math.pi

    # ---------------------------------------------------------------- (de)serialisation
    def to_dict(self) -> dict[str, Any]:
        """Nested plain dict (JSON-serialisable). A part added after 0.5.0 (the cowl) is left
        out while it is not enabled, and a key added after 0.5.0 while it is at its default, so
        that runs cached before them keep their keys."""
        d = dataclasses.asdict(self)
        for name in _NEWER_PARTS:
            if not getattr(self, name).enabled:
                d.pop(name)
        for key, default in _NEWER_KEYS.items():
            section, name = key.split(".")
            if d[section][name] == default:
                d[section].pop(name)
        return d

    def to_json(self, **kw: Any) -> str:
        return json.dumps(self.to_dict(), **kw)

    def flat(self) -> dict[str, Any]:
        """``{dotted key: value}`` of every value."""
        return _flatten(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "ShearerConfig":
        """Rebuild (and validate) a config from :meth:`to_dict` output."""
        flat = _flatten(data)
        preset = flat.pop("preset", "paper")
        return resolve(preset, flat)

    def replace(self, overrides: Mapping[str, Any] | Iterable[str]) -> "ShearerConfig":
        """A new validated config with ``overrides`` applied on top of this one."""
        return _apply(self, _normalise_overrides(overrides))


# --------------------------------------------------------------------------- presets

PRESETS: dict[str, dict[str, Any]] = {
    # scaled-down drum: seconds of compute, for tests and CI
    "smoke": {
        "haulage_speed": 1.65,
        "drum": dict(vane_diameter=0.30, width=0.15, barrel_ratio=0.5, helical_angle=15.0, n_vanes=3,
                     vane_thickness=0.010, end_plate_thickness=0.012, rpm=45.0, min_vane_height=0.010,
                     floor_clearance=0.005),
        "picks": dict(per_vane=2, end_plate=4, protrusion=0.020, size=0.012, tip_ratio=0.4),
        "coal_wall": dict(length=0.45, depth=0.15, height=0.36),
        "conveyor": dict(gap=0.05, width=0.20, pan_height=0.03, pan_thickness=0.008, sidewall_height=0.08,
                         far_sidewall_height=0.15, sidewall_thickness=0.008),
        "ranging_arm": dict(length=0.35, thickness=0.06, height=0.08, clearance=0.005),
        "cowl": dict(clearance=0.020, thickness=0.008, floor_gap=0.008),
        "floor": dict(margin=0.10),
        "mesh": dict(segments_per_turn=48, vane_radial_divisions=1, barrel_segments=24,
                     end_plate_segments=32, floor_tile=0.10),
        "zones": dict(conveyor_height=0.15, n_sections=6),
        "metrics": dict(steady_window_start=2.0, steady_window_end=4.0),
        "coal": dict(radius=0.008),
        "run": dict(duration=4.0, sample_interval=0.02),
    },
    # the seed's 1:2 test bench: Dy 0.42 m, width 0.45 m, hub 0.15–0.24 m, 45 rpm, 1 m/min
    "lab": {
        "haulage_speed": 1.0,
        "drum": dict(vane_diameter=0.42, width=0.45, barrel_ratio=0.5, helical_angle=15.0, n_vanes=3,
                     vane_thickness=0.015, end_plate_thickness=0.020, rpm=45.0, min_vane_height=0.010,
                     floor_clearance=0.005),
        "picks": dict(per_vane=4, end_plate=6, protrusion=0.030, size=0.015, tip_ratio=0.4),
        "coal_wall": dict(length=0.60, depth=0.45, height=0.525),
        "conveyor": dict(gap=0.05, width=0.35, pan_height=0.05, pan_thickness=0.010, sidewall_height=0.125,
                         far_sidewall_height=0.225, sidewall_thickness=0.010),
        "ranging_arm": dict(length=0.60, thickness=0.10, height=0.15, clearance=0.005),
        "cowl": dict(clearance=0.030, thickness=0.010, floor_gap=0.010),
        "floor": dict(margin=0.15),
        "mesh": dict(segments_per_turn=72, vane_radial_divisions=2, barrel_segments=36,
                     end_plate_segments=48, floor_tile=0.15),
        "zones": dict(conveyor_height=0.225, n_sections=6),
        "metrics": dict(steady_window_start=3.0, steady_window_end=6.0),
        "coal": dict(radius=0.010),
        "run": dict(duration=6.0),
    },
    # full scale (docs/design.md §4): the dataclass defaults
    "paper": {},
}


# what each preset's answers hold for (reported in every run summary and study report)
PRESET_SCOPE: dict[str, str] = {
    "paper": ("full scale, the source study's model: the preset whose answers are design answers"),
    "lab": ("the source study's 1:2 test bench (Dy 0.42 m, 45 rpm, 1 m/min): it is not dynamically similar to "
            "the full-scale drum (Froude number 0.48 against 1.02); its answers are about the bench, not a "
            "full-scale design. Measured at α 15° (docs/shearer.md), its ejection loading rate had the full-scale "
            "curve's shape in Dg/Dy (flat, then choking at 0.94) and its axial velocity the same trend; confirm "
            "at `paper`"),
    "smoke": ("a 0.30 m test drum for tests and CI (Froude number 0.34 against 1.02 at full scale; a 4 s "
              "cut, measured over its last 2 s): measured at α 15° (docs/shearer.md), only its axial velocity's "
              "trend in Dg/Dy carried to full scale, not its loading rate's; do not read its recommendation "
              "as a design answer"),
}


# --------------------------------------------------------------------------- rules

# parts added after 0.5.0, left out of to_dict() (and so of the run cache keys) while not enabled
_NEWER_PARTS = ("cowl",)
# keys added after 0.5.0, left out of to_dict() at their default
_NEWER_KEYS: dict[str, Any] = {"run.crush_limit": 0.01}

# keys of earlier versions: what replaced them (an old config gets this, not "unknown key")
_RENAMED = {"drum.start_embedment": "drum.start_engagement (a fraction of the cutting radius: 1 = fully "
                                    "engaged at t = 0, the steady cut; 0 = the wall tangent to the cutting circle)"}


@functools.lru_cache(maxsize=1)
def _leaf_types() -> dict[str, type]:
    """``{dotted key: python type}`` of every leaf of :class:`ShearerConfig`."""
    out: dict[str, type] = {}
    hints = typing.get_type_hints(ShearerConfig)
    for name, tp in hints.items():
        if dataclasses.is_dataclass(tp):
            for k, t in typing.get_type_hints(tp).items():
                out[f"{name}.{k}"] = t
        else:
            out[name] = tp
    return out


def allowed_keys() -> list[str]:
    """Every dotted key a config override may set."""
    return sorted(k for k in _leaf_types() if k != "preset")


# --------------------------------------------------------------------------- parsing


def parse_set(items: Iterable[str]) -> dict[str, str]:
    """``["drum.barrel_ratio=0.6", ...]`` (the CLI's ``--set``) -> ``{key: raw string}``."""
    out: dict[str, str] = {}
    for item in items:
        if not isinstance(item, str) or "=" not in item:
            raise ConfigError(f"--set expects key=value (e.g. drum.barrel_ratio=0.6), got {item!r}")
        k, v = item.split("=", 1)
        k, v = k.strip(), v.strip()
        if not k:
            raise ConfigError(f"--set expects key=value, got {item!r} (empty key)")
        out[k] = v
    return out


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _normalise_overrides(overrides: Mapping[str, Any] | Iterable[str] | None) -> dict[str, Any]:
    if overrides is None:
        return {}
    if isinstance(overrides, Mapping):
        return _flatten(overrides)
    if isinstance(overrides, str):
        return parse_set([overrides])
    return parse_set(list(overrides))


def _plain(tp: Any, value: Any) -> Any:
    """``value`` as the schema expects it: a numpy scalar as its Python value, and a string
    given for a number or a flag (the CLI's ``--set``) read as one; anything else unchanged,
    for the schema to judge."""
    if hasattr(value, "item") and callable(value.item) and not isinstance(value, (str, bytes)):
        value = value.item()
    if not isinstance(value, str) or tp is str or typing.get_origin(tp) is Literal:
        return value
    text = value.strip()
    if tp is bool:
        return {"true": True, "false": False, "yes": True, "no": False, "1": True, "0": False}.get(text.lower(), value)
    for convert in ((int,) if tp is int else (int, float) if tp is float else ()):
        try:
            return convert(text)
        except ValueError:
            pass
    return value


def _apply(base: ShearerConfig, flat: Mapping[str, Any]) -> ShearerConfig:
    """``base`` with the dotted-key values of ``flat`` applied, then validated."""
    leaf = {k: t for k, t in _leaf_types().items() if k != "preset"}
    unknown = sorted(k for k in flat if k not in leaf)
    renamed = [f"{k} was replaced by {_RENAMED[k]}" for k in unknown if k in _RENAMED]
    if renamed:
        raise ConfigError("; ".join(renamed))
    if unknown:
        raise ConfigError(
            f"unknown shearer config key(s) {', '.join(unknown)}; allowed keys: {', '.join(sorted(leaf))}")
    data = dataclasses.asdict(base)
    for k, v in flat.items():
        *sections, name = k.split(".")
        node = data
        for sec in sections:
            node = node[sec]
        node[name] = _plain(leaf[k], v)
    cfg, errors = _validate_schema(ShearerConfig, data)
    if errors:
        raise ConfigError("invalid shearer config:\n  - " + "\n  - ".join(errors))
    validate(cfg)
    return cfg


def resolve(preset: str = "paper", overrides: Mapping[str, Any] | Iterable[str] | None = None, *,
            loading_mode: str | None = None) -> ShearerConfig:
    """The validated config of ``preset`` ("smoke" | "lab" | "paper") with ``overrides``.

    ``overrides``: ``{dotted key: value}`` (values may be strings, as from the CLI), a
    nested dict (``{"drum": {"barrel_ratio": 0.6}}``, as from TOML), or a list of
    ``"key=value"`` strings. ``loading_mode`` (if given) wins over an override of it.
    Raises :class:`ConfigError` (a ValueError) naming the key and its allowed range.
    """
    if preset not in PRESETS:
        raise ConfigError(f"unknown shearer preset {preset!r}; choose one of {', '.join(PRESETS)}")
    flat = _flatten(PRESETS[preset])
    given = _normalise_overrides(overrides)
    flat.update(given)
    _particle_of_model(flat, given)
    if flat.pop("preset", preset) != preset:
        raise ConfigError(f"overrides may not change the preset (resolving {preset!r}); pass it as preset")
    if loading_mode is not None:
        flat["loading_mode"] = loading_mode
    return _apply(ShearerConfig(preset=preset), flat)


def _particle_of_model(flat: dict, given: Mapping[str, Any]) -> None:
    """A named coal is a particle: when ``coal.model`` is given, ``coal.shape`` and
    ``coal.radius_spread`` default to the named coal's (unless given too; :func:`validate`
    then checks that they agree)."""
    from ..coals import coal_names, load_coal

    model = given.get("coal.model")
    if not isinstance(model, str) or model not in coal_names():
        return  # validate() names the bad value
    named = load_coal(model)
    for key, value in (("coal.shape", named.shape), ("coal.radius_spread", named.radius_spread)):
        if key not in given:
            flat[key] = value


# --------------------------------------------------------------------------- validation


def validate(cfg: ShearerConfig) -> None:
    """Check what the schema cannot (the named coal, the geometry as a whole); raise one
    ConfigError listing all. Each field's type and range were checked when ``cfg`` was built."""
    errors: list[str] = []
    from ..clumps import SHAPES

    if cfg.coal.shape not in SHAPES:
        errors.append(f"coal.shape must be one of {', '.join(SHAPES)} (got {cfg.coal.shape!r})")
    from ..coals import coal_names, load_coal

    names = coal_names()
    if cfg.coal.model not in names:
        errors.append(f"coal.model must be a named coal: one of {', '.join(names)} (got {cfg.coal.model!r})")
    else:
        named = load_coal(cfg.coal.model)
        shape = named.shape
        if cfg.metrics.bulk_density == 0.0 and "bulk_solid_fraction" not in named.calibration:
            errors.append(f"metrics.bulk_density = 0 takes the named coal's measured bulk density, but coal.model "
                          f"{cfg.coal.model!r} has none: set metrics.bulk_density (kg/m³, > 0) or measure it "
                          f"(drumopt calibrate bulk-density --coal {cfg.coal.model})")
        if shape != cfg.coal.shape:
            errors.append(f"coal.model {cfg.coal.model!r} is calibrated for {shape} particles, "
                          f"but coal.shape is {cfg.coal.shape!r}")
        if not math.isclose(named.radius_spread, cfg.coal.radius_spread, rel_tol=0.0, abs_tol=1e-12):
            errors.append(f"coal.model {cfg.coal.model!r} is calibrated for sizes r(1 ± {named.radius_spread:g}), but "
                          f"coal.radius_spread is {cfg.coal.radius_spread:g}: set coal.radius_spread = "
                          f"{named.radius_spread:g} (the particle the calibration heaped)")
    if not errors:  # cross-checks need sane single values
        errors += _geometry_errors(cfg)
    if errors:
        raise ConfigError("invalid shearer config:\n  - " + "\n  - ".join(errors))


def _geometry_errors(cfg: ShearerConfig) -> list[str]:
    d, p, w, c, a = cfg.drum, cfg.picks, cfg.coal_wall, cfg.conveyor, cfg.ranging_arm
    err: list[str] = []
    Dy = d.vane_diameter
    # barrel: Dg < Dy with a vane of at least min_vane_height
    max_ratio = 1.0 - 2.0 * d.min_vane_height / Dy
    if d.vane_height < d.min_vane_height:
        err.append(
            f"drum.barrel_ratio = {d.barrel_ratio:g} gives Dg = {d.barrel_diameter:.4g} m and a vane height "
            f"(Dy − Dg)/2 = {d.vane_height:.4g} m below drum.min_vane_height = {d.min_vane_height:g} m: "
            f"drum.barrel_ratio must lie in (0, {max(max_ratio, 0.0):.4g}] for drum.vane_diameter (Dy) = {Dy:g} m")
    # vanes: the end plate must leave room for them
    if d.end_plate_thickness >= 0.5 * d.width:
        err.append(f"drum.end_plate_thickness = {d.end_plate_thickness:g} m must be < half of drum.width "
                   f"= {0.5 * d.width:g} m")
    # vanes must not intersect: normal gap between neighbours at the barrel (smallest)
    if not err:
        gap = d.vane_clearance()
        if gap <= 0.0:
            t_max = d.axial_pitch * math.cos(math.radians(d.hub_helix_angle))
            err.append(
                f"drum.vane_thickness = {d.vane_thickness:g} m: adjacent vanes would intersect. With "
                f"drum.n_vanes (Z) = {d.n_vanes}, drum.helical_angle = {d.helical_angle:g} deg "
                f"(lead S = {d.lead:.4g} m) and Dg = {d.barrel_diameter:.4g} m, the normal distance between "
                f"vanes at the barrel is (S/Z)·cos β_g = {t_max:.4g} m (tan β_g = S/(π·Dg)); "
                f"drum.vane_thickness must be < {t_max:.4g} m (or raise drum.helical_angle, lower drum.n_vanes "
                f"or drum.barrel_ratio)")
    # picks fit on the vanes and the end plate
    vane_len = d.width - d.end_plate_thickness
    if p.per_vane > 0:
        helix_len = vane_len / math.sin(math.radians(d.helical_angle))
        if p.per_vane * p.size * 1.2 > helix_len:
            err.append(f"picks.per_vane = {p.per_vane} picks of picks.size = {p.size:g} m do not fit along a vane "
                       f"tip ({helix_len:.3g} m of helix): need picks.per_vane × picks.size × 1.2 <= {helix_len:.3g} m")
    if p.end_plate > 0 and p.end_plate * p.size * 1.2 > math.pi * Dy:
        err.append(f"picks.end_plate = {p.end_plate} picks of picks.size = {p.size:g} m do not fit around the "
                   f"end plate (circumference {math.pi * Dy:.3g} m)")
    if p.size >= vane_len:
        err.append(f"picks.size = {p.size:g} m must be < drum.width − drum.end_plate_thickness = {vane_len:g} m")
    # coal wall fits the drum and the run
    Rc = cfg.cutting_radius
    zc = cfg.drum_center[2]
    if w.depth < d.width:
        err.append(f"coal_wall.depth = {w.depth:g} m is less than drum.width (web depth B) = {d.width:g} m: "
                   f"the drum must cut within the wall; coal_wall.depth must be >= {d.width:g} m")
    top = zc + Rc
    if w.height < top:
        err.append(f"coal_wall.height = {w.height:g} m is below the top of the cutting circle {top:.4g} m "
                   f"(drum.floor_clearance + 2 × (Dy/2 + picks.protrusion)): coal_wall.height must be >= {top:.4g} m")
    travel = cfg.haulage_velocity * cfg.run.duration
    # the wall must reach one cutting radius beyond the cutting circle's front at the end of the
    # run: a thinner remnant at the wall's free end was seen to crumble into the cut (smoke, 0.05 m)
    need = d.start_engagement * Rc + travel + Rc
    if need > w.length + 1e-12:
        err.append(f"coal_wall.length = {w.length:g} m is shorter than the drum's cut over the run plus one "
                   f"cutting radius of wall beyond it (drum.start_engagement × R_c + haulage_speed × run.duration "
                   f"+ R_c = {need:.4g} m): coal_wall.length must be >= {need:.4g} m")
    # conveyor
    if c.pan_thickness > c.pan_height:
        err.append(f"conveyor.pan_thickness = {c.pan_thickness:g} m must be <= conveyor.pan_height = "
                   f"{c.pan_height:g} m (the pan stands on the floor)")
    for k in ("sidewall_height", "far_sidewall_height"):
        if getattr(c, k) <= c.pan_height:
            err.append(f"conveyor.{k} = {getattr(c, k):g} m must be > conveyor.pan_height = {c.pan_height:g} m")
    if c.width <= 2.0 * c.sidewall_thickness:
        err.append(f"conveyor.width = {c.width:g} m must be > 2 × conveyor.sidewall_thickness = "
                   f"{2 * c.sidewall_thickness:g} m")
    if cfg.zones.conveyor_height <= c.pan_height:
        err.append(f"zones.conveyor_height = {cfg.zones.conveyor_height:g} m must be > conveyor.pan_height = "
                   f"{c.pan_height:g} m")
    # ranging arm: above the floor, clear of the conveyor (it may pass over it)
    arm_lo = zc - 0.5 * a.height
    if arm_lo <= 0.0:
        err.append(f"ranging_arm.height = {a.height:g} m reaches below the floor (the arm is centred on the drum "
                   f"axis at z = {zc:.4g} m): ranging_arm.height must be < {2 * zc:.4g} m")
    arm_y_far = -a.clearance - a.thickness
    if arm_y_far < -c.gap and arm_lo < c.sidewall_height:
        err.append(f"ranging_arm: the arm (y from {arm_y_far:.4g} to {-a.clearance:.4g} m, bottom at z = "
                   f"{arm_lo:.4g} m) intersects the conveyor's near sidewall (y <= −conveyor.gap = {-c.gap:g} m, top "
                   f"at conveyor.sidewall_height = {c.sidewall_height:g} m): lower ranging_arm.height or "
                   f"ranging_arm.thickness + ranging_arm.clearance below conveyor.gap, or lower the sidewall")
    if arm_y_far < -(c.gap + c.width - c.sidewall_thickness) and arm_lo < c.far_sidewall_height:
        err.append(f"ranging_arm.thickness = {a.thickness:g} m reaches the conveyor's far sidewall (the arm bottom "
                   f"z = {arm_lo:.4g} m is below conveyor.far_sidewall_height = {c.far_sidewall_height:g} m)")
    # cowl: its plate must span an angle between its lower edge (by the floor) and its top
    if cfg.cowl.enabled:
        lo, hi = cfg.cowl_edges
        if hi - lo < math.radians(10.0):
            err.append(f"cowl.top_angle = {cfg.cowl.top_angle:g} deg leaves the cowl less than 10 deg of plate above "
                       f"its lower edge ({math.degrees(lo) + 90.0:.3g} deg from the horizontal at the back, where it "
                       f"clears the floor by cowl.floor_gap = {cfg.cowl.floor_gap:g} m): raise cowl.top_angle or "
                       f"lower cowl.floor_gap")
    # zones and metrics
    m = cfg.metrics
    if not m.steady_window_start < m.steady_window_end <= cfg.run.duration:
        err.append(f"metrics.steady_window_start = {m.steady_window_start:g} s and metrics.steady_window_end = "
                   f"{m.steady_window_end:g} s must satisfy 0 <= start < end <= run.duration = {cfg.run.duration:g} s")
    return err
