"""Typed YAML loading for every config of the station (scenarios, datagen, trials): one place
that turns YAML syntax errors, unknown keys and wrong types into one-line ``ScenarioError``s."""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydrake.common.yaml import yaml_load_typed

from station.errors import ScenarioError

T = TypeVar("T")


def _yaml_problem(e: yaml.YAMLError) -> str:
    """A YAML syntax error in one line: what is wrong and where (line, column: 1-based)."""
    mark = getattr(e, "problem_mark", None)
    problem = getattr(e, "problem", None) or str(e).splitlines()[0]
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    return f"{problem}{where}"


def load_typed(
    schema: type[T],
    what: str,
    *,
    filename: str | Path | None = None,
    data: str | None = None,
    defaults: T | None = None,
    child_name: str | None = None,
) -> T:
    """``yaml_load_typed`` with one-line errors naming ``what`` (e.g. "scenario").

    Exactly one of ``filename`` and ``data`` is given; ``defaults`` supplies the fields the
    YAML leaves out; ``child_name`` picks a top-level key of the document.
    """
    kwargs: dict[str, Any] = {"schema": schema}
    if filename is not None:
        if not Path(filename).is_file():
            raise ScenarioError(f"{what} file {str(filename)!r} does not exist")
        kwargs["filename"] = str(filename)
    else:
        kwargs["data"] = data
    if defaults is not None:
        kwargs["defaults"] = defaults
    if child_name is not None:
        kwargs["child_name"] = child_name
    source = f"{what} file {str(filename)!r}" if filename is not None else f"{what} text"
    try:
        return yaml_load_typed(**kwargs)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{source} is not valid YAML: {_yaml_problem(e)}") from None
    except RuntimeError as e:
        raise ScenarioError(f"{what}: {' '.join(str(e).split())}") from None
    except (AttributeError, KeyError) as e:  # e.g. a key YAML reads as a bool (on, yes, no)
        raise ScenarioError(
            f"{source} has a key that is not a name ({type(e).__name__}: "
            f"{' '.join(str(e).split())}); quote keys such as on, off, yes, no, which YAML "
            "reads as booleans"
        ) from None
    except (ValueError, TypeError, AssertionError, OverflowError) as e:
        if isinstance(e, ScenarioError):
            raise
        raise ScenarioError(
            f"{what} has a value of the wrong type or shape: {' '.join(str(e).split())}"
        ) from None
