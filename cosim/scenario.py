"""Scenario files: the TOML schema, loading and validation.

A scenario describes one search problem up to its random draws (the seed picks the instance). Every key is
checked; a wrong one stops with a `ScenarioError` that names the file, the key and what would be accepted.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from datetime import datetime, timezone
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator


class ScenarioError(ValueError):
    """Bad user input in a scenario (or on the command line that overrides it)."""

    def __init__(self, file: str | Path | None, key: str | None, message: str):
        self.file = str(file) if file is not None else None
        self.key = key
        self.message = message
        where = self.file or "<scenario>"
        super().__init__(f"{where}: {key}: {message}" if key else f"{where}: {message}")


class _Strict(BaseModel):
    # strict: a TOML `true` is not a particle count and "3" is not a seed; no NaN or infinity anywhere.
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class LatLon(_Strict):
    lat_deg: Annotated[float, Field(ge=-90, le=90)]
    lon_deg: Annotated[float, Field(ge=-180, le=180)]


class Takeoff(LatLon):
    alt_m: Annotated[float, Field(ge=0)] = 0.0


class Targets(_Strict):
    """Missing objects. Either `distance_m` (positions drawn per instance) or explicit `positions`."""

    count: int | list[int] | None = None  # default 1, or a range [min, max]; with `positions`, their number
    distance_m: Annotated[float, Field(gt=0, le=120_000)] | None = None
    positions: list[LatLon] | None = None
    object_type: Annotated[int, Field(ge=1)] = 26
    spread_m: Annotated[float, Field(ge=0, le=50_000)] = 600.0
    particles: Annotated[int, Field(ge=1, le=200_000)] = 10_000
    lead_time_s: Annotated[float, Field(ge=0, le=48 * 3600)] = 0.0
    # The object's size (critical dimension) for the camera detection model; None: from `object_type`
    # (cosim.sensor.detection.default_size_m: a person in the water 0.5 m, a small life raft 2 m).
    size_m: Annotated[float, Field(gt=0, le=500)] | None = None

    @field_validator("count")
    @classmethod
    def _count(cls, v):
        if v is None:
            return v
        if isinstance(v, list) and len(v) != 2:
            raise ValueError("must be a count 1..8 or a range [min, max] with 1 <= min <= max <= 8")
        lo, hi = (v, v) if isinstance(v, int) else v
        if not (1 <= lo <= hi <= 8):
            raise ValueError("must be a count 1..8 or a range [min, max] with 1 <= min <= max <= 8")
        return v

    @model_validator(mode="after")
    def _placement(self):
        if (self.distance_m is None) == (self.positions is None):
            raise ValueError("give exactly one of 'distance_m' (drawn per instance) or 'positions'")
        if self.positions is not None:
            if not self.positions:
                raise ValueError("'positions' must list at least one position")
            if self.count is not None and self.count_range() != (len(self.positions),) * 2:
                raise ValueError(f"'count' ({self.count}) disagrees with the {len(self.positions)} 'positions'; "
                                 "leave 'count' out when giving positions")
        return self

    def count_range(self) -> tuple[int, int]:
        if self.count is None:
            n = len(self.positions) if self.positions is not None else 1
            return n, n
        return (self.count, self.count) if isinstance(self.count, int) else tuple(self.count)


class ConstantForcing(_Strict):
    current_east_mps: Annotated[float, Field(ge=-5, le=5)] = 0.0
    current_north_mps: Annotated[float, Field(ge=-5, le=5)] = 0.0
    wind_speed_mps: Annotated[float, Field(ge=0, le=60)] = 0.0
    wind_from_deg: Annotated[float, Field(ge=0, le=360)] = 0.0


class SyntheticForcing(_Strict):
    """German-Bight-like defaults: M2 rotary tide, weak residual drift, slowly changing wind.

    Near-shore German Bight tidal currents reach 0.5-1 m/s at springs (BSH tidal atlas); the residual
    circulation is a few cm/s towards the north-east.
    """

    tide_major_mps: Annotated[float, Field(ge=0, le=3)] = 0.55
    tide_minor_mps: Annotated[float, Field(ge=0, le=3)] = 0.20
    tide_major_axis_deg: Annotated[float, Field(ge=0, le=360)] = 75.0
    tide_phase_deg: float = 0.0
    residual_east_mps: Annotated[float, Field(ge=-2, le=2)] = 0.04
    residual_north_mps: Annotated[float, Field(ge=-2, le=2)] = 0.03
    wind_speed_mps: Annotated[float, Field(ge=0, le=40)] = 7.0
    wind_speed_swing_mps: Annotated[float, Field(ge=0, le=20)] = 2.0
    wind_from_deg: Annotated[float, Field(ge=0, le=360)] = 240.0
    wind_veer_deg: Annotated[float, Field(ge=0, le=180)] = 30.0
    wind_period_h: Annotated[float, Field(gt=0, le=240)] = 18.0

    @model_validator(mode="after")
    def _ellipse(self):
        if self.tide_minor_mps > self.tide_major_mps:
            raise ValueError("'tide_minor_mps' must not exceed 'tide_major_mps'")
        return self


class TruthError(_Strict):
    """Forecast error for the hidden truth only: the truth drifts in the forecast plus a constant bias
    vector per instance, each component drawn from N(0, sigma^2) on the instance's "truth-forcing" stream,
    while the belief and the aircraft keep the forecast. 0 (the default) drifts the truth in the forecast.
    (Wind forecasts at sea typically err by 1-2 m/s and surface-current models by 0.1-0.2 m/s: Breivik and
    Allen 2008, "An operational search and rescue model for the Norwegian Sea and the North Sea".)"""

    wind_sigma_mps: Annotated[float, Field(ge=0, le=20)] = 0.0
    current_sigma_mps: Annotated[float, Field(ge=0, le=2)] = 0.0

    @property
    def active(self) -> bool:
        return self.wind_sigma_mps > 0 or self.current_sigma_mps > 0


class Forcing(_Strict):
    """Where currents and wind come from. `file` takes CF-netCDF `files` read by OpenDrift."""

    current: Literal["synthetic", "constant", "file"] = "synthetic"
    wind: Literal["synthetic", "constant", "file"] = "synthetic"
    # Dryden turbulence (MIL-F-8785C) for the jsbsim flight model, seeded from the instance.
    turbulence: Literal["off", "light", "moderate", "severe"] = "off"
    files: list[str] = []
    constant: ConstantForcing = ConstantForcing()
    synthetic: SyntheticForcing = SyntheticForcing()
    truth_error: TruthError = TruthError()

    @model_validator(mode="after")
    def _files(self):
        if "file" in (self.current, self.wind) and not self.files:
            raise ValueError("'current' or 'wind' is \"file\" but 'files' lists no CF-netCDF file")
        return self


class Drift(_Strict):
    """OpenDrift settings. The time step is a speed/accuracy trade measured in benchmarks/bench_drift.py.

    (No advection-scheme key: OpenDrift 1.14's Leeway always steps forward Euler and ignores
    drift:advection_scheme, so offering the choice would be a lie.)
    """

    # 300 s: 2 x 10,000 particles x 5 h in 2.9 s here, cloud centroid within 131 m of a 60 s reference
    # after 5 h (900 s: 1.7 s but 450 m, Euler's phase lag on the rotary tide). benchmarks/bench_drift.py
    time_step_s: Annotated[float, Field(ge=10, le=3600)] = 300.0
    output_step_s: Annotated[float, Field(ge=10, le=3600)] = 900.0
    margin_s: Annotated[float, Field(ge=0, le=48 * 3600)] = 1800.0

    @model_validator(mode="after")
    def _ratio(self):
        ratio = self.output_step_s / self.time_step_s
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError("'output_step_s' must be a whole multiple of 'time_step_s'")
        return self


class Uav(_Strict):
    airspeed_mps: Annotated[float, Field(ge=5, le=60)] = 18.0
    altitude_m: Annotated[float, Field(ge=10, le=3000)] = 100.0
    endurance_s: Annotated[float, Field(gt=0, le=24 * 3600)] = 7200.0
    camera_fov_deg: Annotated[float, Field(gt=1, lt=170)] = 53.13
    # strapdown: the camera looks down the body axis, so a bank moves the footprint; gimbal: stabilised.
    camera_mount: Literal["strapdown", "gimbal"] = "strapdown"
    # air: the flying models start over the takeoff at search altitude; takeoff: a catapult launch and climb.
    start: Literal["air", "takeoff"] = "air"
    # kalman: the autopilot flies on a navigation filter fusing noisy GPS, baro and airspeed; truth: on truth.
    estimator: Literal["kalman", "truth"] = "kalman"
    bank_max_deg: Annotated[float, Field(ge=35, le=45)] = 40.0
    # Pixels across the horizontal field of view, for the camera detection model; 1920: a 1080p camera.
    camera_resolution_px: Annotated[int, Field(ge=16, le=100_000)] = 1920


class Detection(_Strict):
    """The detection model (cosim.sensor.detection, where the curves and their sources are).

    cookie-cutter: POD = 1 - miss_probability inside the footprint. inverse-cube: Koopman's lateral-range
    curve for `sweep_width_m` (enter IAMSAR Manual Vol. II Appendix N's sweep width for the object, height
    and visibility, or your own trials'). camera: Johnson's TTPF on the pixels on target, with
    `n50_cycles` and `look_probability`.
    """

    model: Literal["cookie-cutter", "inverse-cube", "camera"] = "cookie-cutter"
    miss_probability: Annotated[float, Field(ge=0, le=1)] = 0.0
    # 100 m: the default camera's footprint from 100 m, so inverse-cube and cookie-cutter runs compare
    # at the same sweep width; a choice, not a table value.
    sweep_width_m: Annotated[float, Field(gt=0, le=100_000)] = 100.0
    # Cycles across the critical dimension for 50 % probability (Johnson 1958: detection 1.0,
    # orientation 1.4, recognition 4.0, identification 6.4). At sea an object must be told from whitecaps,
    # glint and debris, so the default is recognition's 4.0; 1.0 is detection against a plain background.
    n50_cycles: Annotated[float, Field(gt=0, le=50)] = 4.0
    # Probability that the detector (or operator) reports a target the pixels resolve; 1: an ideal
    # detector, only the pixels limit.
    look_probability: Annotated[float, Field(ge=0, le=1)] = 1.0

    @model_validator(mode="after")
    def _keys_of_the_model(self):
        own = {"cookie-cutter": {"miss_probability"}, "inverse-cube": {"sweep_width_m"},
               "camera": {"n50_cycles", "look_probability"}}
        for model, keys in own.items():
            # a key of another model set away from its default would be silently ignored: refuse it
            # (a copy made by `with_overrides` carries every key at its value, so defaults pass)
            given = sorted(k for k in keys if getattr(self, k) != type(self).model_fields[k].default)
            if model != self.model and given:
                raise ValueError(f"'{given[0]}' belongs to model \"{model}\", not \"{self.model}\"")
        return self

    @property
    def pod(self) -> float:
        return 1.0 - self.miss_probability


class Search(_Strict):
    planner: str = "spiral"
    flight: Literal["grid", "pointmass", "jsbsim"] = "grid"
    frame_hz: Literal[2, 4, 5, 10] = 2  # sensor frames per second of the flying models
    cell_m: Annotated[float, Field(ge=5, le=2000)] = 100.0
    grid_size_m: Annotated[float, Field(ge=1000, le=1_000_000)] = 250_000.0
    connectivity: Literal[4, 8] = 8
    # Options per planner name, e.g. [search.options.bnb] node_cap = 100000; a preset (bnb15) takes its
    # base's table (bnb) first, then its own.
    options: dict[str, dict[str, Any]] = {}
    detection: Detection = Detection()

    def planner_options(self, name: str) -> dict[str, Any]:
        import planners

        base = planners.base_of(name)
        merged = {}
        if base != name:
            # The base's table applies to a preset except for what defines the preset (bnb15's 900 s).
            fixed = planners.preset_options(name)
            merged = {k: v for k, v in self.options.get(base, {}).items() if k not in fixed}
        merged.update(self.options.get(name, {}))
        return merged


class Scenario(_Strict):
    # Used in output folder names: letters, digits, '.', '_' and '-' only.
    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]{0,79}$")] = "scenario"
    start_time: datetime = datetime(2024, 6, 1, 6, 0, tzinfo=timezone.utc)
    seed: Annotated[int, Field(ge=0, lt=2**63)] = 0
    takeoff: Takeoff
    targets: Targets
    forcing: Forcing = Forcing()
    drift: Drift = Drift()
    uav: Uav = Uav()
    search: Search = Search()
    # The file this came from; relative forcing paths resolve against its folder.
    source: str | None = Field(default=None, exclude=True)

    @field_validator("start_time")
    @classmethod
    def _utc(cls, v: datetime):
        if v.tzinfo is None:  # a local time is ambiguous by hours of drift; never guessed as UTC
            raise ValueError(START_TIME_HINT)
        return v.astimezone(timezone.utc)

    @property
    def footprint_m(self) -> float:
        """Side of the square footprint: the camera's field of view from the search altitude."""
        from cosim.sensor import nadir_footprint_side_m

        return nadir_footprint_side_m(self.uav.altitude_m, self.uav.camera_fov_deg)

    @property
    def target_size_m(self) -> float | None:
        """The object's size: `targets.size_m`, else the default of its Leeway type (None if none)."""
        from cosim.sensor.detection import default_size_m

        return self.targets.size_m if self.targets.size_m is not None else default_size_m(self.targets.object_type)

    def forcing_files(self) -> list[Path]:
        base = Path(self.source).parent if self.source else Path.cwd()
        return [(base / f) if not Path(f).is_absolute() else Path(f) for f in self.forcing.files]

    def to_toml(self) -> str:
        """The scenario as a TOML file that `load` reads back to the same scenario from anywhere: every key
        (defaults included, so a later change of a default does not change what it says), forcing files as
        absolute paths."""
        import tomli_w

        data = self.model_dump(mode="python", exclude_none=True)
        if self.forcing.files:
            data["forcing"]["files"] = [str(p.resolve()) for p in self.forcing_files()]
        head = f"# the scenario as run{f', from {self.source}' if self.source else ''} (written by cosim)\n"
        return head + tomli_w.dumps(data)

    def with_overrides(self, **section_values: dict[str, Any]) -> "Scenario":
        """A copy with some keys replaced, validated like the file (e.g. search={"planner": "bnb15"})."""
        data = self.model_dump(mode="python", exclude_none=False)
        for section, values in section_values.items():
            if isinstance(values, dict):
                data[section] = {**data[section], **values}
            else:
                data[section] = values
        return validate(data, self.source)


# --------------------------------------------------------------------------------------------------
# Loading and error messages


def _model_at(loc: tuple) -> type[BaseModel] | None:
    """The schema class of the table at `loc` (to list its allowed keys)."""
    model: Any = Scenario
    for part in loc:
        if isinstance(part, int):
            continue
        fld = getattr(model, "model_fields", {}).get(part)
        if fld is None:
            return None
        ann = fld.annotation
        candidates = [ann, *getattr(ann, "__args__", ())]
        for c in candidates:
            for cc in (c, *getattr(c, "__args__", ())):
                if isinstance(cc, type) and issubclass(cc, BaseModel):
                    model = cc
                    break
            else:
                continue
            break
        else:
            return None
    return model


def _describe(err: dict) -> tuple[str, str]:
    loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p.startswith(("function-", "tuple["))))
    loc = tuple(p for p in loc if p not in ("int", "tuple[int,int]", "list[LatLon]", "float", "none"))
    key = ".".join(str(p) for p in loc) or "<top level>"
    typ = err["type"]
    if typ == "extra_forbidden":
        parent = _model_at(loc[:-1])
        allowed = sorted(parent.model_fields) if parent else []
        allowed = [a for a in allowed if a != "source"]
        close = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        return key, f"unknown key{hint}; allowed keys here: {', '.join(allowed)}"
    if typ == "missing":
        return key, "required key is missing"
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    allowed = _allowed(loc)
    if allowed and "allowed" not in msg:
        msg = f"{msg}; allowed: {allowed}"
    return key, msg


def _allowed(loc: tuple) -> str:
    """The accepted values of the field at `loc`, from its type and bounds, for the error message."""
    parent = _model_at(loc[:-1]) if loc else None
    fld = getattr(parent, "model_fields", {}).get(loc[-1]) if parent and isinstance(loc[-1], str) else None
    if fld is None:
        return ""
    ann = fld.annotation
    args = getattr(ann, "__args__", ())
    if getattr(ann, "__origin__", None) is Literal:
        return ", ".join(repr(a) for a in args)
    kind = getattr(ann, "__name__", str(ann))
    lo = hi = None
    lo_op = hi_op = ""
    for m in fld.metadata:
        for attr, op in (("ge", "<="), ("gt", "<")):
            if getattr(m, attr, None) is not None:
                lo, lo_op = getattr(m, attr), op
        for attr, op in (("le", "<="), ("lt", "<")):
            if getattr(m, attr, None) is not None:
                hi, hi_op = getattr(m, attr), op
        if getattr(m, "pattern", None):
            return f"a {kind} matching {m.pattern}"
    if lo is None and hi is None:
        return f"a {kind}" if kind in ("int", "float", "str", "bool", "datetime") else ""
    left = f"{lo} {lo_op} " if lo is not None else ""
    right = f" {hi_op} {hi}" if hi is not None else ""
    return f"a {kind}: {left}value{right}"


def validate(data: dict, source: str | Path | None = None) -> Scenario:
    """Validate a scenario mapping; raise one ScenarioError naming file and key.

    Before the schema: the nesting depth and the Leeway object type (by number or name). After it: the
    planner and its options, and the memory/time the settings would cost (`check_budget`)."""
    data = _before_schema(data, source)
    try:
        scenario = Scenario.model_validate({**data, "source": str(source) if source else None})
    except RecursionError:
        raise ScenarioError(source, None, f"nested deeper than {MAX_DEPTH} levels; a scenario is a few "
                            "tables of plain keys") from None
    except ValidationError as exc:
        errors = exc.errors()
        # Report the most specific error first: unknown keys, then missing, then values.
        order = {"extra_forbidden": 0, "missing": 1}
        errors.sort(key=lambda e: order.get(e["type"], 2))
        key, message = _describe(errors[0])
        raise ScenarioError(source, key, message) from None
    _check_planner(scenario, source)
    _check_detection(scenario, source)
    check_budget(scenario)
    return scenario


def make_planner(scenario: Scenario, name: str, key: str = "search.planner"):
    """A fresh planner `name` with the scenario's options for it; bad names or options are ScenarioErrors."""
    import planners

    try:
        return planners.make(name, scenario.search.planner_options(name))
    except planners.UnknownPlanner as exc:
        raise ScenarioError(scenario.source, key, str(exc)) from None
    except planners.PlannerOptionError as exc:
        raise ScenarioError(scenario.source, f"search.options.{name}.{exc.key}", exc.message) from None


def _check_planner(scenario: Scenario, source) -> None:
    search = scenario.search
    for name in [search.planner, *[n for n in search.options if n != search.planner]]:
        make_planner(scenario, name, "search.planner" if name == search.planner else f"search.options.{name}")


def _check_detection(scenario: Scenario, source) -> None:
    if scenario.search.detection.model == "camera" and scenario.target_size_m is None:
        raise ScenarioError(source, "targets.size_m",
                            f"the camera detection model needs the object's size; Leeway object type "
                            f"{scenario.targets.object_type} has no default (persons 1-6: 0.5 m, small life rafts "
                            f"7-14, 18-30, 32: 2 m); give targets.size_m in metres")


def load(path: str | Path) -> Scenario:
    """Read and validate a scenario file; a name without a suffix picks a shipped scenario."""
    from cosim.resources import scenario_path

    p = scenario_path(path)
    if not p.is_file():
        raise ScenarioError(p, None, "scenario file not found")
    try:
        if p.stat().st_size > MAX_FILE_BYTES:
            raise ScenarioError(p, None, f"is {p.stat().st_size:,} bytes; a scenario file is at most "
                                f"{MAX_FILE_BYTES:,} bytes (a few tables of keys)")
        text = p.read_text(encoding="utf-8")
        _check_text_depth(text, p)
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(p, None, f"not valid TOML: {str(exc).splitlines()[0] if str(exc) else exc}") from None
    except RecursionError:
        raise ScenarioError(p, None, f"not valid TOML: nested deeper than {MAX_DEPTH} levels") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(p, None, f"cannot read: {exc}") from None
    data.setdefault("name", p.stem)
    return validate(data, p)


# --------------------------------------------------------------------------------------------------
# Limits checked before any work: file size and nesting, object types by name, zone-less times, and the
# memory and time the settings would cost. (Kept apart from the schema classes above.)

MAX_FILE_BYTES = 1 << 20
MAX_DEPTH = 32  # tables and arrays inside each other; the deepest real key (search.options.bnb.x) is 3
START_TIME_HINT = ("has no time zone; give one, e.g. start_time = 2024-06-01T06:00:00Z (UTC) or "
                   "2024-06-01T08:00:00+02:00")
MEMORY_BUDGET_BYTES = 8 << 30  # of the 24 GiB machine: a run, the landmask and a few workers side by side
TIME_BUDGET_S = 6 * 3600.0

# Measured with tracemalloc around cosim.drift.run_leeway (20,001 elements x 121 stored outputs): OpenDrift's
# Leeway run peaks at about 136 bytes per element and stored output step (its history of the element and
# environment variables, then cosim's float64 copies). It steps about 2.4 us per element and time step
# (README's drift benchmark: 2 x 10,000 particles x 5 h at 300 s in 2.9 s). Both rounded up.
DRIFT_BYTES_PER_ELEMENT_OUTPUT = 140
DRIFT_SECONDS_PER_ELEMENT_STEP = 3e-6
FRAME_BYTES = 600  # a sensor frame's footprint and track rows kept for the outputs


def _check_text_depth(text: str, source) -> None:
    """Refuse TOML nested deeper than MAX_DEPTH ([[[...]]] or {a = {b = ...}}) before the recursive parser
    meets it. Brackets inside strings and comments are skipped; table headers ([a.b], [[a]]) do not nest."""
    depth = deepest = 0
    i, n = 0, len(text)
    in_value = False  # after '=' on a line, or inside an open bracket: brackets nest values
    while i < n:
        c = text[i]
        if c in "\"'":
            q3 = text.startswith(c * 3, i)
            end = text.find(c * 3, i + 3) if q3 else i + 1
            if not q3:
                while end < n and text[end] != c and text[end] != "\n":
                    end += 2 if (c == '"' and text[end] == "\\") else 1
            i = (end + 3 if q3 else end + 1) if end >= 0 else n
            continue
        if c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        if c == "=":
            in_value = True
        elif c == "\n" and depth == 0:
            in_value = False
        elif c in "[{" and (in_value or depth):
            depth += 1
            if depth > deepest:
                deepest = depth
                if deepest > MAX_DEPTH:
                    raise ScenarioError(source, None, f"not valid TOML for a scenario: values nested deeper "
                                        f"than {MAX_DEPTH} levels (line {text.count(chr(10), 0, i) + 1})")
        elif c in "]}" and depth:
            depth -= 1
        i += 1


def _deepest(data, limit: int) -> int:
    """Nesting depth of dicts/lists in `data`, counted without recursion, stopping past `limit`."""
    stack, deepest = [(data, 0)], 0
    while stack:
        obj, d = stack.pop()
        if d > limit:
            return d
        deepest = max(deepest, d)
        if isinstance(obj, dict):
            stack.extend((v, d + 1) for v in obj.values())
        elif isinstance(obj, (list, tuple)):
            stack.extend((v, d + 1) for v in obj)
    return deepest


def _before_schema(data, source) -> dict:
    if not isinstance(data, dict):
        raise ScenarioError(source, None, f"a scenario is a table of keys, not a {type(data).__name__}")
    if _deepest(data, MAX_DEPTH) > MAX_DEPTH:
        raise ScenarioError(source, None, f"nested deeper than {MAX_DEPTH} levels; a scenario is a few "
                            "tables of plain keys")
    targets = data.get("targets")
    if isinstance(targets, dict) and "object_type" in targets:
        from cosim import leeway

        try:
            number = leeway.resolve(targets["object_type"])
        except ValueError as exc:
            raise ScenarioError(source, "targets.object_type", str(exc)) from None
        data = {**data, "targets": {**targets, "object_type": number}}
    return data


def estimate(scenario: Scenario) -> dict:
    """What the settings cost before anything is allocated: the drift's elements x stored output steps
    (memory) and elements x time steps (time), the grid model's moves and the flying models' frames."""
    t, d, u = scenario.targets, scenario.drift, scenario.uav
    run_s = t.lead_time_s + u.endurance_s + d.margin_s
    outputs = int(math.ceil(run_s / d.output_step_s)) + 1
    steps = int(math.ceil(run_s / d.time_step_s))
    elements = t.count_range()[1] * (t.particles + 1)
    frames = int(math.ceil(u.endurance_s * scenario.search.frame_hz))
    grid_moves = int(math.ceil(u.endurance_s * u.airspeed_mps / scenario.search.cell_m))
    drift_bytes = elements * outputs * DRIFT_BYTES_PER_ELEMENT_OUTPUT
    return {
        "elements": elements, "outputs": outputs, "time_steps": steps, "frames": frames, "grid_moves": grid_moves,
        "drift_bytes": drift_bytes, "frame_bytes": frames * FRAME_BYTES,
        "memory_bytes": drift_bytes + frames * FRAME_BYTES,
        "drift_s": elements * steps * DRIFT_SECONDS_PER_ELEMENT_STEP * (2 if scenario.forcing.truth_error.active
                                                                         else 1),
    }


def _gib(b: float) -> str:
    return f"{b / 2**30:,.1f} GiB"


def check_budget(scenario: Scenario) -> None:
    """Refuse settings whose run would exceed the machine (MEMORY_BUDGET_BYTES, TIME_BUDGET_S), naming the
    estimate and the key to change. The budgets can be raised with COSIM_MEMORY_BUDGET_GIB / COSIM_TIME_BUDGET_H."""
    import os

    e = estimate(scenario)
    mem_budget = float(os.environ.get("COSIM_MEMORY_BUDGET_GIB", MEMORY_BUDGET_BYTES / 2**30)) * 2**30
    time_budget = float(os.environ.get("COSIM_TIME_BUDGET_H", TIME_BUDGET_S / 3600)) * 3600
    t, d = scenario.targets, scenario.drift
    if e["drift_bytes"] > mem_budget:
        key = "drift.output_step_s" if d.output_step_s < 900 else "targets.particles"
        raise ScenarioError(scenario.source, key,
                            f"the drift would hold {e['elements']:,} elements x {e['outputs']:,} output steps, "
                            f"about {_gib(e['drift_bytes'])}, over the {_gib(mem_budget)} budget; raise "
                            f"drift.output_step_s (now {d.output_step_s:g} s) or lower targets.particles (now "
                            f"{t.particles}), drift.margin_s or targets.lead_time_s")
    if e["memory_bytes"] > mem_budget:
        raise ScenarioError(scenario.source, "search.frame_hz",
                            f"the run would keep {e['frames']:,} sensor frames, about {_gib(e['memory_bytes'])} "
                            f"with the drift, over the {_gib(mem_budget)} budget; lower search.frame_hz or "
                            "uav.endurance_s")
    if e["drift_s"] > time_budget:
        raise ScenarioError(scenario.source, "drift.time_step_s",
                            f"the drift would take about {e['drift_s'] / 3600:,.1f} h ({e['elements']:,} elements "
                            f"x {e['time_steps']:,} time steps), over the {time_budget / 3600:g} h budget; raise "
                            f"drift.time_step_s (now {d.time_step_s:g} s) or lower targets.particles (now "
                            f"{t.particles})")


# --------------------------------------------------------------------------------------------------
# Settings from the command line (`--sweep` of campaigns, `--set` of run, plan and rehearse)


def parse_value(text: str):
    """A command-line value, read as a TOML value (true, 3, 2.5, 2024-06-01T12:00:00Z, ["a.nc"], "text"), else
    the text itself (severe, a.nc). True/False in any case are booleans."""
    t = text.strip()
    if t.lower() in ("true", "false"):
        return t.lower() == "true"
    try:
        return tomllib.loads(f"v = {t}")["v"]
    except tomllib.TOMLDecodeError:
        return t


def parse_sweep(spec: str) -> tuple[str, list]:
    """"targets.distance_m=10000,20000" -> ("targets.distance_m", [10000, 20000])."""
    if "=" not in spec:
        raise ScenarioError(None, "--sweep", f"'{spec}': expected KEY=V1,V2,... (e.g. targets.distance_m=10000,20000)")
    key, _, values = spec.partition("=")
    key = key.strip()
    vals = [parse_value(v) for v in values.split(",") if v.strip()]
    if not key or not vals:
        raise ScenarioError(None, "--sweep", f"'{spec}': expected KEY=V1,V2,... with at least one value")
    return key, vals


def parse_set(spec: str) -> tuple[str, object, str]:
    """"forcing.turbulence=severe" -> ("forcing.turbulence", "severe", "severe"): key, value, the value as typed
    (`--set` of run, plan and rehearse)."""
    key, _, value = spec.partition("=")
    key = key.strip()
    if "=" not in spec or not key or not value.strip():
        raise ScenarioError(None, "--set", f"'{spec}': expected KEY=VALUE (e.g. forcing.turbulence=severe)")
    return key, parse_value(value), value.strip()


def with_setting(scenario: "Scenario", key: str, value, option: str = "--sweep", raw: str | None = None
                 ) -> "Scenario":
    """The scenario with one dotted key set (validated like the file; a bad key or value names the key and
    the command-line option it came from). `raw`: the value as typed, used where the key takes text."""
    parts = key.split(".")
    data = scenario.model_dump(mode="python", exclude_none=False)
    node = data
    for i, part in enumerate(parts[:-1]):
        if parts[:i] == ["search", "options"] and isinstance(node, dict) and part not in node:
            node[part] = {}  # a planner's options table the file lacks (the planner checks its keys)
        if not isinstance(node, dict) or part not in node or not isinstance(node[part], dict):
            raise ScenarioError(scenario.source, f"{option} {key}",
                                f"'{'.'.join(parts[:i + 1])}' is not a table of the scenario")
        node = node[part]
    current = node.get(parts[-1]) if isinstance(node, dict) else None
    if isinstance(value, int) and not isinstance(value, bool) and isinstance(current, float):
        value = float(value)  # 10000 for a float key is 10000.0 (the schema is strict)
    elif isinstance(current, str) and not isinstance(value, str) and raw is not None:
        value = raw  # name=2024: the text, for a text key
    elif isinstance(current, list) and not isinstance(value, list):
        value = [value]  # forcing.files=a.nc: a list of one
    node[parts[-1]] = value
    section = parts[0]
    try:
        return scenario.with_overrides(**{section: data[section]})
    except ScenarioError as exc:
        raise ScenarioError(scenario.source, f"{option} {exc.key or key}", f"value {value!r}: {exc.message}") from None
