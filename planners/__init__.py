"""Search planners, registered by name and configured from the scenario's [search] table.

`make(name, options)` returns a fresh planner for one run. Presets are names that stand for a planner
plus fixed options (`bnb15` = `bnb` with a 15 minute search per target).
"""

from __future__ import annotations

import difflib
from typing import Any

from pydantic import ValidationError

from planners.base import Options, Plan, Planner, TargetView, VehicleState, View, Waypoint, Limits

__all__ = ["Options", "Plan", "Planner", "TargetView", "VehicleState", "View", "Waypoint", "Limits",
           "register", "make", "names", "UnknownPlanner", "PlannerOptionError"]

_REGISTRY: dict[str, type] = {}
_PRESETS: dict[str, tuple[str, dict[str, Any]]] = {}


class UnknownPlanner(ValueError):
    pass


class PlannerOptionError(ValueError):
    def __init__(self, key: str, message: str):
        self.key, self.message = key, message
        super().__init__(f"{key}: {message}")


def register(cls: type) -> type:
    _REGISTRY[cls.name] = cls
    return cls


def preset(name: str, base: str, **options: Any) -> None:
    _PRESETS[name] = (base, options)


def preset_options(name: str) -> dict[str, Any]:
    """The options that define a preset (empty for a registered planner)."""
    return dict(_PRESETS[name][1]) if name in _PRESETS else {}


def base_of(name: str) -> str:
    """The registered planner a name stands for (itself, or a preset's base)."""
    return _PRESETS[name][0] if name in _PRESETS else name


def names() -> list[str]:
    return sorted([*_REGISTRY, *_PRESETS])


def make(name: str, options: dict[str, Any] | None = None) -> Planner:
    options = dict(options or {})
    if name in _PRESETS:
        base, fixed = _PRESETS[name]
        options = {**fixed, **options}
        name = base
    cls = _REGISTRY.get(name)
    if cls is None:
        close = difflib.get_close_matches(name, names(), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise UnknownPlanner(f"unknown planner '{name}'{hint}; known planners: {', '.join(names())}")
    try:
        opts = cls.Options.model_validate(options)
    except ValidationError as exc:
        err = exc.errors()[0]
        key = ".".join(str(p) for p in err["loc"]) or "<options>"
        if err["type"] == "extra_forbidden":
            msg = f"unknown option for planner '{cls.name}'; allowed: {', '.join(sorted(cls.Options.model_fields))}"
        else:
            msg = err["msg"]
        raise PlannerOptionError(key, msg) from None
    return cls(opts)


# Importing the modules registers the planners.
from planners import spiral, boustrophedon, bnb  # noqa: E402,F401
