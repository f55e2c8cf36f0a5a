"""Reading the settings contract's published JSON schema: the numeric bounds of every field
(to build out-of-range requests) and hypothesis strategies of in-range settings. Everything
here comes from the schema the API serves, so a bound added to the contract is tested
without touching the tests."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from hypothesis import strategies as st


def resolve(schema: dict, node: dict) -> dict:
    while "$ref" in node:
        node = schema["$defs"][node["$ref"].rsplit("/", 1)[-1]]
    return node


@dataclass(frozen=True)
class Bound:
    path: tuple[str | int, ...]  # field path; an int indexes a tuple
    kind: str  # "minimum" | "exclusiveMinimum" | "maximum" | "exclusiveMaximum"
    limit: float
    integer: bool

    def outside(self) -> float | int:
        """A value the bound refuses, just beyond it."""
        step = 1 if self.integer else max(abs(self.limit) * 0.01, 1e-9)
        if self.kind == "maximum":
            v = self.limit + step
        elif self.kind == "exclusiveMaximum":
            v = self.limit
        elif self.kind == "minimum":
            v = self.limit - step
        else:
            v = self.limit
        return int(v) if self.integer else float(v)

    def dotted(self) -> str:
        return ".".join(str(p) for p in self.path)


def _numeric(node: dict) -> bool:
    return node.get("type") in ("number", "integer")


def bounds(schema: dict, node: dict | None = None, path: tuple = ()) -> Iterator[Bound]:
    """Every numeric bound of the schema, with the path of its field. Dict-valued fields
    (strength per joint, weights per signal) are reached through their first allowed key."""
    node = resolve(schema, schema if node is None else node)
    for option in node.get("anyOf", []):
        if option.get("type") != "null":
            yield from bounds(schema, option, path)
    if _numeric(node):
        for kind in ("minimum", "exclusiveMinimum", "maximum", "exclusiveMaximum"):
            if kind in node:
                yield Bound(path, kind, node[kind], node["type"] == "integer")
    if node.get("type") == "array" and "prefixItems" in node:
        for i, item in enumerate(node["prefixItems"]):
            yield from bounds(schema, item, (*path, i))
    if node.get("type") == "object":
        for name, prop in node.get("properties", {}).items():
            yield from bounds(schema, prop, (*path, name))
        extra = node.get("additionalProperties")
        keys = node.get("propertyNames", {}).get("enum")
        if isinstance(extra, dict) and keys:
            yield from bounds(schema, extra, (*path, keys[0]))


def with_value(base: dict, path: tuple, value: Any, defaults: dict) -> dict:
    """`base` with `value` at `path`; a tuple element is set inside the field's default."""
    out = dict(base)
    node, default = out, defaults
    for i, key in enumerate(path[:-1]):
        nxt = path[i + 1]
        default = default.get(key) if isinstance(default, dict) else None
        if isinstance(nxt, int):  # the tuple field itself (a pair; None by default: zeros)
            node[key] = list(default) if default is not None else [0.0, 0.0]
            node[key][nxt] = value
            return out
        node[key] = dict(node.get(key, {}))
        node = node[key]
    node[path[-1]] = value
    return out


def settings_strategy(schema: dict, node: dict | None = None, depth: int = 0) -> st.SearchStrategy:
    """Values the schema allows, field by field (any subset of an object's fields)."""
    node = resolve(schema, schema if node is None else node)
    if "anyOf" in node:
        return st.one_of([settings_strategy(schema, o, depth) for o in node["anyOf"]])
    if "enum" in node:
        return st.sampled_from(node["enum"])
    if "const" in node:
        return st.just(node["const"])
    t = node.get("type")
    if t == "null":
        return st.none()
    if t == "boolean":
        return st.booleans()
    if t == "integer":
        lo = node.get("minimum", node.get("exclusiveMinimum", -(10**6) - 1) + 1)
        hi = node.get("maximum", node.get("exclusiveMaximum", 10**6 + 1) - 1)
        return st.integers(int(lo), int(hi))
    if t == "number":
        lo = node.get("minimum", node.get("exclusiveMinimum", -1e6))
        hi = node.get("maximum", node.get("exclusiveMaximum", 1e6))
        return st.floats(
            lo,
            hi,
            exclude_min="exclusiveMinimum" in node,
            exclude_max="exclusiveMaximum" in node,
            allow_nan=False,
            allow_infinity=False,
        ).filter(math.isfinite)
    if t == "array" and "prefixItems" in node:
        return st.tuples(*(settings_strategy(schema, i, depth) for i in node["prefixItems"])).map(
            list
        )
    if t == "object" and "properties" in node:
        props = {k: settings_strategy(schema, v, depth + 1) for k, v in node["properties"].items()}
        return st.fixed_dictionaries({}, optional=props)
    if t == "object" and node.get("propertyNames", {}).get("enum"):
        keys = node["propertyNames"]["enum"]
        return st.dictionaries(
            st.sampled_from(keys), settings_strategy(schema, node["additionalProperties"], depth)
        )
    raise ValueError(f"no strategy for schema node {node}")
