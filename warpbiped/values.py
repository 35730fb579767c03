"""Values typed on the command line, read as the type of the dataclass field they set.

The run overrides ``--set section.field=value`` (:mod:`warpbiped.train.config`) and the soil specs
``PRESET:FIELD=VALUE`` (:func:`warpbiped.soil.soil_preset`) both read their values with :func:`parse_value`, so a
flag takes the same words (true/false, yes/no, on/off, 1/0) everywhere. :func:`field_docs` gives the command-line
help of a field from the docstring written under it, so that a flag's help is not a second copy of it.
"""

from __future__ import annotations

import ast
import inspect
import textwrap
import types
import typing

TRUE, FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def parse_value(text: str, annotation, key: str):
    """``text`` as a value of type ``annotation`` (int, float, bool, str, ``tuple[X, ...]``, ``X | None``).

    ``key`` names the field in the error: ValueError("env.seed='x' is not an int").
    """
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        if text.strip().lower() == "none" and type(None) in args:
            return None
        (annotation,) = [arg for arg in args if arg is not type(None)]
        return parse_value(text, annotation, key)
    if origin is tuple:
        items = [item.strip() for item in text.strip().strip("()[]").split(",") if item.strip()]
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(parse_value(item, args[0], key) for item in items)
        if len(items) != len(args):
            raise ValueError(f"{key}={text!r} needs {len(args)} comma-separated values")
        return tuple(parse_value(item, arg, key) for item, arg in zip(items, args))
    if annotation is bool:
        if text.strip().lower() in TRUE + FALSE:
            return text.strip().lower() in TRUE
        raise ValueError(f"{key}={text!r} is not a bool ({', '.join(f'{t}/{f}' for t, f in zip(TRUE, FALSE))})")
    if annotation is int:
        try:
            number = float(text)
        except ValueError:
            raise ValueError(f"{key}={text!r} is not an int") from None
        if not number.is_integer():
            raise ValueError(f"{key}={text!r} is not an int")
        return int(number)
    if annotation is float:
        try:
            return float(text)
        except ValueError:
            raise ValueError(f"{key}={text!r} is not a float") from None
    if annotation is str:
        return text
    raise ValueError(f"{key} has a type ({annotation}) that cannot be set from the command line")


def field_docs(cls: type) -> dict[str, str]:
    """Each field's attribute docstring (the string literal right below ``name: type = default`` in the class body
    of ``cls``), whitespace collapsed to single spaces; fields without one are left out."""
    (node,) = ast.parse(textwrap.dedent(inspect.getsource(cls))).body
    docs = {}
    for statement, below in zip(node.body, node.body[1:]):
        if (
            isinstance(statement, ast.AnnAssign)
            and isinstance(statement.target, ast.Name)
            and isinstance(below, ast.Expr)
            and isinstance(below.value, ast.Constant)
            and isinstance(below.value.value, str)
        ):
            docs[statement.target.id] = " ".join(below.value.value.split())
    return docs
