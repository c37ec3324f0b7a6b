"""Where the shipped data (scenarios/, aircraft/) lives, in a checkout or an installed wheel."""

from __future__ import annotations

from pathlib import Path

_PKG = Path(__file__).resolve().parent


def data_dir(name: str) -> Path:
    """Folder of shipped data `name` ("scenarios" or "aircraft").

    A wheel carries it under cosim/_data/ (see pyproject's force-include); a source checkout or an
    editable install has it at the top of the repository.
    """
    for candidate in (_PKG / "_data" / name, _PKG.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"shipped data folder '{name}' not found beside {_PKG}")


def scenario_path(name_or_path: str | Path) -> Path:
    """A scenario given as a path, or as the name of a shipped one ("demo", "paper-20km")."""
    p = Path(name_or_path)
    if p.exists() or p.suffix == ".toml" or len(p.parts) > 1:
        return p
    return data_dir("scenarios") / f"{p.name}.toml"
