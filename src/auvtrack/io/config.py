"""Loading TOML configuration into validated, frozen pydantic models.

Every model used for configuration derives from :class:`Frozen`, which forbids unknown
keys. :func:`validate` turns pydantic's errors into one :class:`~auvtrack.errors.ConfigError`
that names the file, the dotted key, the value and what is allowed, and suggests the
nearest valid key for a misspelt one.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError

from auvtrack.errors import ConfigError

M = TypeVar("M", bound=BaseModel)


class Frozen(BaseModel):
    """Base of every configuration model: immutable, unknown keys rejected."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=False)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, raising :class:`ConfigError` naming the file on any problem."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError("file not found", file=str(p)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML ({exc})", file=str(p)) from None


def shipped_files(folder: str) -> dict[str, Path]:
    """Names (file stems) and paths of the TOML files shipped in ``auvtrack/data/<folder>``."""
    from importlib import resources

    base = Path(str(resources.files("auvtrack") / "data" / folder))
    return {p.stem: p for p in sorted(base.glob("*.toml"))}


def resolve_file(name_or_path: str | Path, folder: str, what: str) -> Path:
    """The file of a shipped ``what`` (by name, ``_`` and ``-`` alike, any case) or a path.

    Raises
    ------
    ConfigError
        For a name that is neither shipped nor an existing or ``.toml`` path.
    """
    text = str(name_or_path)
    shipped = shipped_files(folder)
    key = text.replace("_", "-").lower()
    if key in shipped:
        return shipped[key]
    path = Path(text)
    if path.suffix != ".toml" and not path.exists():
        raise ConfigError(
            f"unknown {what}; shipped {what}s are {', '.join(shipped)}, or give the path of a "
            f".toml {what} file",
            key=what,
            value=text,
        )
    return path


def _fields_at(model: type[BaseModel], loc: tuple[Any, ...]) -> list[str]:
    """Names of the fields allowed at ``loc`` (the parent of an unknown key)."""
    current: Any = model
    for part in loc:
        if isinstance(part, int) or current is None:
            continue
        fields = getattr(current, "model_fields", None)
        if not fields or part not in fields:
            return []
        annotation = fields[part].annotation
        current = _model_in(annotation)
    fields = getattr(current, "model_fields", None)
    return list(fields) if fields else []


def _model_in(annotation: Any) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()) or ():
        found = _model_in(arg)
        if found is not None:
            return found
    return None


def _dotted(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def validate(model: type[M], data: Any, *, file: str | Path | None = None) -> M:
    """Validate ``data`` against ``model``; every problem becomes a :class:`ConfigError`.

    Only the first problem is reported (with the count of the others), so the message stays
    readable; fixing it and re-running reports the next.
    """
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        # an unknown key explains a "missing" one next to it (a misspelling): report it first
        errors.sort(key=lambda e: 0 if e["type"] == "extra_forbidden" else 1)
        first = errors[0]
        loc = tuple(
            p for p in first["loc"] if not (isinstance(p, str) and p.startswith("function-"))
        )
        key = _dotted(loc) or None
        kind = first["type"]
        if kind == "extra_forbidden":
            allowed = _fields_at(model, loc[:-1])
            near = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
            hint = f"; did you mean '{near[0]}'?" if near else ""
            problem = f"unknown key; allowed keys here: {', '.join(allowed)}{hint}"
            value = first.get("input")
        elif kind == "missing" and loc and isinstance(loc[-1], int):
            problem = f"too few entries: entry [{loc[-1]}] is missing"
            key = _dotted(loc[:-1]) or None
            value = first.get("input")
            kind = "too_short"
        elif kind == "missing":
            problem = "required key is missing"
            value = None
        else:
            msg = first["msg"]
            if msg.startswith("Value error, "):
                msg = msg[len("Value error, ") :]
            problem = msg
            value = first.get("input")
        if len(errors) > 1:
            problem += f" (and {len(errors) - 1} more problem(s))"
        raise ConfigError(
            problem,
            file=None if file is None else str(file),
            key=key,
            value=value,
            has_value=kind not in ("missing",),
        ) from None


def check_finite(values: Any, what: str) -> None:
    """Raise ``ValueError`` (pydantic turns it into a located error) on non-finite numbers."""
    flat: list[float] = []

    def walk(v: Any) -> None:
        if isinstance(v, (list, tuple)):
            for item in v:
                walk(item)
        else:
            flat.append(float(v))

    walk(values)
    if not all(math.isfinite(x) for x in flat):
        raise ValueError(f"{what} must be finite numbers")
