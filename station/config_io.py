"""Typed YAML loading for every config of the station (scenarios, datagen, trials): the shared
loader (:func:`perception.config_io.load_typed`) with its one-line errors as
``ScenarioError``s."""

from __future__ import annotations

from pathlib import Path
from typing import TypeVar

from perception.config_io import load_typed as _load_typed
from station.errors import ScenarioError

T = TypeVar("T")


def load_typed(
    schema: type[T],
    what: str,
    *,
    filename: str | Path | None = None,
    data: str | None = None,
    defaults: T | None = None,
    child_name: str | None = None,
) -> T:
    """``yaml_load_typed`` with one-line ``ScenarioError``s naming ``what`` (e.g. "scenario");
    see :func:`perception.config_io.load_typed`."""
    return _load_typed(
        schema,
        what,
        filename=filename,
        data=data,
        defaults=defaults,
        child_name=child_name,
        error=ScenarioError,
    )
