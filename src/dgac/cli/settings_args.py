"""Generate argparse options from settings dataclasses.

Each field becomes ``--field-name`` (nested dataclasses become
``--outer-inner``), typed from its annotation, with the first paragraph of its
attribute docstring as help, so the CLI cannot drift from the settings it
mirrors. Further paragraphs are for readers of the code and stay out of
``--help``, which is a reference of one or two lines per option.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import json
import textwrap
import types
import typing
from collections.abc import Callable, Iterable, Sequence
from typing import Any


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """First paragraphs of a dataclass's attribute docstrings (the string literal after each field)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError):
            continue
        body = tree.body[0].body  # type: ignore[attr-defined]
        for node, nxt in zip(body, body[1:], strict=False):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)
            ):
                summary = inspect.cleandoc(nxt.value.value).split("\n\n", 1)[0]
                docs[node.target.id] = " ".join(summary.replace("``", "").split())
    return docs


def _base_type(annotation: Any) -> tuple[Any, bool]:
    """Strip ``X | None``; return ``(X, optional)``."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(args) == 1:
            return args[0], True
    return annotation, False


def _optional(convert: Callable[[str], Any]) -> Callable[[str], Any]:
    def parse(text: str) -> Any:
        return None if text.lower() == "none" else convert(text)

    parse.__name__ = getattr(convert, "__name__", "value")
    return parse


def _json_object(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not valid JSON ({exc.msg}): {text!r}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object such as '{{\"gamma\": 0.9999}}', got {text!r}")
    return value


class DataclassArguments:
    """Adds a dataclass's fields to a parser and builds the instance back.

    Args:
        cls: The settings dataclass.
        prefix: Prefix of the option names (for nested settings).
        exclude: Field names not to expose (they keep their defaults or are given
            to :meth:`build`).
        renames: Option names to use instead of a field's (e.g. ``env_id -> env``).
        choices: Allowed values of a field's option, by field name (listed in its help).
    """

    def __init__(
        self,
        cls: type,
        *,
        prefix: str = "",
        exclude: Iterable[str] = (),
        renames: dict[str, str] | None = None,
        choices: dict[str, Sequence[str]] | None = None,
    ) -> None:
        self.cls = cls
        self.prefix = prefix
        self.exclude = set(exclude)
        self.renames = renames or {}
        self.choices = choices or {}
        self._children: dict[str, DataclassArguments] = {}
        self._optional_children: set[str] = set()
        self._dests: dict[str, str] = {}

    def add_to(self, parser: argparse.ArgumentParser) -> None:
        """Add one option per field to ``parser``."""
        hints = typing.get_type_hints(self.cls)
        docs = field_docs(self.cls)
        for f in dataclasses.fields(self.cls):
            if f.name in self.exclude or not f.init:
                continue
            annotation, optional = _base_type(hints[f.name])
            if dataclasses.is_dataclass(annotation):
                child = DataclassArguments(
                    annotation,  # type: ignore[arg-type]
                    prefix=f"{self.prefix}{f.name}-",
                    exclude={n.split(".", 1)[1] for n in self.exclude if n.startswith(f.name + ".")},
                )
                child.add_to(parser)
                self._children[f.name] = child
                if optional:
                    self._optional_children.add(f.name)
                continue
            name = self.renames.get(f.name, f.name)
            flag = "--" + (self.prefix + name).replace("_", "-")
            dest = (self.prefix + name).replace("-", "_")
            self._dests[f.name] = dest
            kwargs: dict[str, Any] = {"dest": dest, "help": docs.get(f.name, "")}
            has_default = f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
            if has_default:
                default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
                kwargs["default"] = default
                # A tuple is shown as it is typed (``--seeds 0 1 2``), not as Python's repr.
                shown = " ".join(map(str, default)).replace("%", "%%") if isinstance(default, tuple) else "%(default)s"
                # An unset default is named by the help itself ("None: the preset's"), not as "None".
                if not (default is None and "None:" in kwargs["help"]):
                    kwargs["help"] += f" (default: {shown})"
            else:
                kwargs["required"] = True
            if annotation is bool:
                kwargs["action"] = argparse.BooleanOptionalAction
            elif typing.get_origin(annotation) is tuple:
                (item, *_rest) = typing.get_args(annotation)
                kwargs.update(type=item, nargs="+")
            elif typing.get_origin(annotation) is dict or annotation is dict:
                kwargs.update(type=_json_object, metavar="JSON")
            elif annotation in (int, float, str):
                kwargs["type"] = _optional(annotation) if optional else annotation
                kwargs["metavar"] = name.upper().replace("-", "_")
            else:
                continue
            if f.name in self.choices:
                kwargs["choices"] = list(self.choices[f.name])
                kwargs["help"] += f"; one of {', '.join(kwargs['choices'])}"
            parser.add_argument(flag, **kwargs)

    def build(self, namespace: argparse.Namespace, **overrides: Any) -> Any:
        """Create the dataclass from parsed options (``overrides`` win)."""
        values: dict[str, Any] = {}
        for name, dest in self._dests.items():
            value = getattr(namespace, dest)
            if isinstance(value, list):
                value = tuple(value)
            values[name] = value
        for name, child in self._children.items():
            built = child.build(namespace)
            # An optional block (``X | None``, None meaning X's defaults) left at its
            # defaults stays None, as it would be in the library.
            values[name] = None if name in self._optional_children and built == child.cls() else built
        values.update(overrides)
        return self.cls(**values)
