"""Typed YAML loading for every config (detectors here; scenarios, datagen and trials through
``station.config_io``): one place that turns YAML syntax errors, unknown keys and wrong types
into one-line errors of the caller's package."""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydrake.common.yaml import yaml_load_typed

from perception.errors import InvalidParameterError, PerceptionError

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
    error: type[Exception] = InvalidParameterError,
) -> T:
    """``yaml_load_typed`` with one-line errors naming ``what`` (e.g. "scenario").

    Exactly one of ``filename`` and ``data`` is given; ``defaults`` supplies the fields the
    YAML leaves out; ``child_name`` picks a top-level key of the document. Every problem is
    raised as one line of type ``error``; errors the schema's own checks raise pass through.
    """
    kwargs: dict[str, Any] = {"schema": schema}
    if filename is not None:
        if not Path(filename).is_file():
            raise error(f"{what} file {str(filename)!r} does not exist")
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
        raise error(f"{source} is not valid YAML: {_yaml_problem(e)}") from None
    except RuntimeError as e:
        raise error(f"{what}: {' '.join(str(e).split())}") from None
    except (AttributeError, KeyError) as e:  # e.g. a key YAML reads as a bool (on, yes, no)
        raise error(
            f"{source} has a key that is not a name ({type(e).__name__}: "
            f"{' '.join(str(e).split())}); quote keys such as on, off, yes, no, which YAML "
            "reads as booleans"
        ) from None
    except (ValueError, TypeError, AssertionError, OverflowError) as e:
        if isinstance(e, (error, PerceptionError)):
            raise
        raise error(
            f"{what} has a value of the wrong type or shape: {' '.join(str(e).split())}"
        ) from None


def rebuilt(config: T) -> T:
    """``config`` rebuilt field by field, nested dataclasses first, so every
    ``__post_init__`` check runs on the loaded values (typed YAML loading sets fields on a
    copy of the defaults without calling them)."""
    import dataclasses

    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        return config
    values = {}
    for f in dataclasses.fields(config):
        v = getattr(config, f.name)
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            v = rebuilt(v)
        elif isinstance(v, list):
            v = [rebuilt(x) for x in v]
        values[f.name] = v
    init = {f.name: values[f.name] for f in dataclasses.fields(config) if f.init}
    out = type(config)(**init)
    for f in dataclasses.fields(config):
        if not f.init:
            object.__setattr__(out, f.name, values[f.name])
    return out
