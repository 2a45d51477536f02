"""Domain exceptions of auvtrack.

Every exception subclasses a built-in so callers can catch either the precise type or
the built-in one. Messages always say where (file, key), what (the value) and what is
allowed.
"""

from __future__ import annotations

from typing import Any


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class ConfigError(ValueError):
    """Invalid configuration: a vehicle, schedule, mission or scenario file or object.

    Parameters
    ----------
    problem : str
        What is wrong and what is allowed.
    file : str, optional
        The file the value came from (``None`` for objects built in code).
    key : str, optional
        Dotted path of the offending key inside the file, e.g. ``rigid_body.mass``.
    value : object, optional
        The offending value (shown with ``repr``, shortened).
    """

    def __init__(
        self,
        problem: str,
        *,
        file: str | None = None,
        key: str | None = None,
        value: Any = None,
        has_value: bool | None = None,
    ) -> None:
        self.problem = problem
        self.file = file
        self.key = key
        self.value = value
        show_value = has_value if has_value is not None else value is not None
        parts = []
        if file is not None:
            parts.append(str(file))
        if key is not None:
            parts.append(f"key '{key}'")
        if show_value:
            parts.append(f"value {_short(value)}")
        where = ": ".join(parts)
        super().__init__(f"{where}: {problem}" if where else problem)

