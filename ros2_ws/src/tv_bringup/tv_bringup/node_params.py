"""The nodes' declared parameters (`tv_common.ros_params.Param`) as the one source of the ranges
and choices the ``tv`` commands check their options against, before any process starts.

``tv launch --mu 5`` must fail as the sim node would (``mu`` in [0, 1.5], 0 = the scenario's),
but at once and naming the flag: :func:`parameter_type` is an argparse ``type=`` built from the
node's declaration, and :func:`parameter_problem` checks a value the launcher is about to pass
(e.g. one read from a node's YAML file).
"""

from __future__ import annotations

import argparse
import ast
import functools
import importlib
import importlib.util
import math
import operator
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

# executable (= node name) -> module declaring its PARAMS
NODE_MODULES = {
    "tv_sim": "tv_sim.node",
    "tv_controller": "tv_controller.node",
    "tv_tuner": "tv_rl_tuner.node",
    "tv_recorder": "tv_bag.recorder_node",
    "tv_player": "tv_bag.player_node",
    "tv_foxglove": "tv_foxglove.node",
}


def node_specs(node: str) -> dict[str, Any]:
    """``{name: Param}`` of the node's declared parameters (imports the node's module)."""
    module = importlib.import_module(NODE_MODULES[node])
    return {spec.name: spec for spec in module.PARAMS}


_ARITHMETIC = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
               ast.Pow: operator.pow, ast.LShift: operator.lshift}


def _literal(node: ast.expr) -> Any:
    """`ast.literal_eval`, plus arithmetic on numbers (``2**31 - 1``, ``1 << 20``)."""
    if isinstance(node, ast.BinOp) and type(node.op) in _ARITHMETIC:
        left, right = _literal(node.left), _literal(node.right)
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in (left, right)):
            raise ValueError("not a number")
        return _ARITHMETIC[type(node.op)](left, right)
    return ast.literal_eval(node)


@functools.cache
def declared_literals(node: str) -> dict[str, SimpleNamespace]:
    """The node's ``PARAMS = [Param(...), …]`` read from its source without importing it (a
    node module loads rclpy, messages and numba kernels: up to a second of the launcher's
    start-up): ``{name: (name, default, low, high)}`` for the declarations whose default and
    range (and choices) are literals."""
    spec = importlib.util.find_spec(NODE_MODULES[node])
    if spec is None or spec.origin is None:
        return {}
    tree = ast.parse(Path(spec.origin).read_text())
    out = {}
    for stmt in tree.body:
        targets = [t.id for t in getattr(stmt, "targets", []) if isinstance(t, ast.Name)]
        if "PARAMS" not in targets or not isinstance(stmt.value, ast.List):
            continue
        for call in stmt.value.elts:
            if not (isinstance(call, ast.Call) and getattr(call.func, "id", "") == "Param"):
                continue
            given = dict(zip(("name", "default", "description", "low", "high"), call.args,
                             strict=False))
            given.update({k.arg: k.value for k in call.keywords if k.arg})
            try:
                values = {k: _literal(given[k]) if k in given else None
                          for k in ("name", "default", "low", "high", "choices")}
            except ValueError:  # not a literal: ask the module itself
                continue
            values["choices"] = tuple(values["choices"] or ())
            out[values["name"]] = SimpleNamespace(**values)
    return out


def spec_of(node: str, name: str) -> Any:
    """The declaration of parameter ``name`` of ``node`` (from its source where its default,
    range and choices are literals, else the imported `Param`); KeyError if there is none."""
    spec = declared_literals(node).get(name)
    return spec if spec is not None else node_specs(node)[name]


def range_text(spec: Any, exclusive_low: bool = False) -> str:
    """``[0, 65535]``, or ``(0, 1.5]`` with ``exclusive_low``."""
    def text(v: float | int) -> str:
        return str(v) if isinstance(v, int) else f"{v:g}"

    return f"{'(' if exclusive_low else '['}{text(spec.low)}, {text(spec.high)}]"


def parameter_problem(spec: Any, value: object, exclusive_low: bool = False) -> str | None:
    """What is wrong with ``value`` for parameter ``spec`` (type, finite, range, choices), or
    None. ``exclusive_low``: the low end is not allowed (it means "the scenario's")."""
    kind = type(spec.default)
    if kind is bool:
        if not isinstance(value, bool):
            return f"{value!r} is not true or false"
    elif kind in (int, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"{value!r} is not a number"
        if kind is int and not isinstance(value, int):
            return f"{value!r} is not an integer"
        if not math.isfinite(value):
            return f"{value!r} is not a finite number"
        if spec.low is not None and spec.high is not None:
            low_ok = value > spec.low if exclusive_low else value >= spec.low
            if not (low_ok and value <= spec.high):
                return f"{value:g} is out of range: must be in {range_text(spec, exclusive_low)}"
    elif kind is str:
        if not isinstance(value, str):
            return f"{value!r} is not a string"
        if spec.choices and value not in spec.choices:
            return f"{value!r} is not one of {', '.join(spec.choices)}"
    elif kind is list and not isinstance(value, list | tuple):
        return f"{value!r} is not a list"
    return None


def parameter_type(node: str, name: str, exclusive_low: bool = False) -> Callable[[str], Any]:
    """argparse ``type=`` for an option that sets parameter ``name`` of ``node``: the text as
    the parameter's type, checked against its declared range or choices (the node's module is
    imported only when the option is given, so ``--help`` stays fast)."""

    def convert(text: str) -> Any:
        spec = spec_of(node, name)
        kind = type(spec.default)
        try:
            value = kind(text) if kind in (int, float) else text
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        problem = parameter_problem(spec, value, exclusive_low)
        if problem is None and kind is str and not text.strip():
            problem = "must not be empty"
        if problem is not None:
            raise argparse.ArgumentTypeError(f"{problem} (the {node} parameter {name})")
        return value

    convert.__name__ = f"{node}.{name}"
    return convert
