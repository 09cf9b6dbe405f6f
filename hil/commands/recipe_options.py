"""``hil campaign``'s recipe options, one per field of :class:`hil.scenario.recipe.Recipe`.

Each option defaults to None, "the scenario's": its ``[training]`` value, else the field's default.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import click

from hil.scenario.recipe import RECIPE_FIELDS, field_type

F = TypeVar("F", bound=Callable[..., Any])


def _option(f: Any) -> Callable[[F], F]:
    meta, kind = f.metadata, field_type(f)
    flag = meta["flag"] or "--" + f.name.replace("_", "-")
    default = "the scenario's [training]." + f.name + (f", else {f.default}" if f.default is not None else "")
    help_text = f"{meta['help']} Default: {default}."
    if kind is bool:
        return click.option(f"{flag}/--no-{flag[2:]}", f.name, default=None, help=help_text)
    if kind is str:
        return click.option(flag, f.name, type=click.Choice(meta["choices"]), default=None, help=help_text)
    number = click.IntRange if kind is int else click.FloatRange
    return click.option(flag, f.name, type=number(min=meta["lo"], max=meta["hi"]), default=None, help=help_text)


def recipe_options(func: F) -> F:
    """Add one option per recipe field to a click command (keyword names: the field names)."""
    for f in reversed(RECIPE_FIELDS):
        func = _option(f)(func)
    return func


def recipe_overrides(kwargs: dict[str, Any]) -> dict[str, Any]:
    """Pop the recipe options from a command's keyword arguments: field name -> value given (or None)."""
    return {f.name: kwargs.pop(f.name) for f in RECIPE_FIELDS}
