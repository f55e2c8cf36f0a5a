"""Forms generated from the settings contract: every field with its default, unit (as a coach
reads it), bounds and help; submitted values turned back into SI settings; the contract's
refusals shown next to the field they name."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from pydantic import BaseModel, ValidationError

from frontend.units import DisplayUnit, display, nice

# fields a form leaves out: chosen from lists (athlete, trial) or too structured for a form
# (they stay settable through the API)
HIDDEN = {"athlete", "trial", "weights", "sigma", "ipopt_extra", "tyre", "guess_hip_offset"}
TOTAL_ANGLES = {"crank_upper", "guess_final_angle"}  # shown in revolutions
NESTED = ("solver", "bicycle")  # groups of their own
# what a coach sets; every other field of a problem is under "advanced" with the solver's
COACH_FIELDS = {
    "duration",
    "crank_inertia",
    "crank_load",
    "initial_crank",
    "prelaunch",
    "launch",
    "cda",
    "inertia_guess",
    "hip_box",
}


@dataclass
class FormField:
    path: str  # dotted settings path; a pair's inputs are path.0 and path.1
    label: str
    kind: str  # "number" | "integer" | "select" | "checkbox"
    unit: DisplayUnit
    help: str = ""
    value: Any = None  # displayed value(s); a pair: a list of two
    default: Any = None
    optional: bool = False  # None allowed: an empty input means "the default / none"
    options: list[str] = field(default_factory=list)
    minimum: float | None = None
    maximum: float | None = None
    pair: bool = False
    group: str = ""  # "" (the coach's), "problem" (advanced), "solver", "bicycle"
    error: str = ""

    @property
    def step(self) -> str:
        return "1" if self.kind == "integer" else "any"


def _resolve(schema: dict, node: dict) -> dict:
    while "$ref" in node:
        node = schema["$defs"][node["$ref"].rsplit("/", 1)[-1]]
    return node


def _without_unit(description: str, unit: DisplayUnit) -> str:
    """The help text without the SI unit it starts with (the label shows the page's unit)."""
    head, sep, rest = description.partition(", ")
    if unit.si and head == unit.si:
        return rest
    if unit.si and description.startswith(unit.si + " "):
        return description[len(unit.si) + 1 :]
    return "" if description == unit.si else description


def _show(unit: DisplayUnit, v: Any) -> Any:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return v
    return nice(unit.show(float(v)))


def _scalar_field(path: str, prop: dict, schema: dict, group: str) -> FormField | None:
    node = _resolve(schema, prop)
    options = [o for o in node.get("anyOf", []) if o.get("type") != "null"]
    optional = len(options) < len(node.get("anyOf", []))
    core = _resolve(schema, options[0]) if options else node
    name = path.rsplit(".", 1)[-1]
    unit = display(prop.get("description"), total_angle=name in TOTAL_ANGLES)
    f = FormField(
        path=path,
        label=name.replace("_", " "),
        kind="number",
        unit=unit,
        help=_without_unit(prop.get("description", ""), unit),
        optional=optional,
        group=group,
    )
    if "enum" in core:
        f.kind, f.options = "select", list(core["enum"])
    elif core.get("type") == "boolean":
        f.kind = "checkbox"
    elif core.get("type") in ("number", "integer"):
        f.kind = core["type"]
        lo = core.get("minimum", core.get("exclusiveMinimum"))
        hi = core.get("maximum", core.get("exclusiveMaximum"))
        f.minimum = _show(unit, lo) if lo is not None else None
        f.maximum = _show(unit, hi) if hi is not None else None
    elif core.get("type") == "array" and len(core.get("prefixItems", [])) == 2:
        f.pair = True
        item = core["prefixItems"][0]
        lo, hi = item.get("minimum"), item.get("maximum")
        f.minimum = _show(unit, lo) if lo is not None else None
        f.maximum = _show(unit, hi) if hi is not None else None
    else:
        return None
    return f


def form_fields(model: type[BaseModel], values: dict | None = None) -> list[FormField]:
    """The form of `model`: its own scalar fields, then the solver's and the bicycle's
    (folded); displayed values from `values` (SI settings) over the contract's defaults."""
    schema = model.model_json_schema()
    defaults = model().model_dump(mode="json") if _has_defaults(model) else {}
    current = _merge(defaults, values or {})
    out: list[FormField] = []
    for name, prop in schema["properties"].items():
        if name in HIDDEN:
            continue
        node = _resolve(schema, prop)
        if name in NESTED and node.get("type") == "object":
            for sub, sprop in node["properties"].items():
                if sub not in HIDDEN:
                    _add(out, f"{name}.{sub}", sprop, schema, name, current, defaults)
        else:
            group = "" if name in COACH_FIELDS else "problem"
            _add(out, name, prop, schema, group, current, defaults)
    return out


def _add(out, path, prop, schema, group, current, defaults) -> None:  # noqa: ANN001
    f = _scalar_field(path, prop, schema, group)
    if f is None:
        return
    f.value = _display_value(f, _get(current, path))
    f.default = _display_value(f, _get(defaults, path))
    out.append(f)


def _display_value(f: FormField, v: Any) -> Any:
    if f.pair and v is not None:
        return [_show(f.unit, x) for x in v]
    return _show(f.unit, v)


def _has_defaults(model: type[BaseModel]) -> bool:
    return all(not f.is_required() for f in model.model_fields.values())


def _get(d: dict, path: str) -> Any:
    for k in path.split("."):
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def _set(d: dict, path: str, value: Any) -> None:
    keys = path.split(".")
    for k in keys[:-1]:
        d = d.setdefault(k, {})
    d[keys[-1]] = value


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


class FormError(ValueError):
    """Inputs that are not numbers: path -> message."""

    def __init__(self, errors: dict[str, str]) -> None:
        super().__init__("; ".join(f"{k}: {v}" for k, v in errors.items()))
        self.errors = errors


def _number(text: str, integer: bool) -> float | int:
    v = float(text.replace(",", "."))
    if not math.isfinite(v):
        raise ValueError("not a finite number")
    if integer:
        if v != int(v):
            raise ValueError("a whole number")
        return int(v)
    return v


def parse(fields: list[FormField], form: dict[str, str]) -> dict:
    """The settings (SI) the form changed from the contract's defaults; FormError names the
    inputs that are not numbers."""
    out: dict = {}
    errors: dict[str, str] = {}
    for f in fields:
        try:
            value = _parsed(f, form)
        except ValueError as exc:
            errors[f.path] = str(exc) if "number" in str(exc) else "a number"
            continue
        if value is _UNCHANGED:
            continue
        _set(out, f.path, value)
    if errors:
        raise FormError(errors)
    return out


_UNCHANGED = object()


def _parsed(f: FormField, form: dict[str, str]) -> Any:
    if f.kind == "checkbox":
        v = f.path in form
        return _UNCHANGED if v == bool(f.default) else v
    if f.pair:
        texts = [form.get(f"{f.path}.{i}", "").strip() for i in (0, 1)]
        if not any(texts):
            return None if f.optional and f.default is not None else _UNCHANGED
        shown = [_number(t, False) for t in texts]
        if shown == f.default:
            return _UNCHANGED
        return [f.unit.si_value(v) for v in shown]
    text = form.get(f.path, "").strip()
    if f.kind == "select":
        return _UNCHANGED if text in ("", f.default) else text
    if text == "":
        return None if f.optional and f.default is not None else _UNCHANGED
    shown = _number(text, f.kind == "integer")
    if f.default is not None and shown == f.default:
        return _UNCHANGED
    return shown if f.kind == "integer" else f.unit.si_value(shown)


def attach_errors(fields: list[FormField], exc: ValidationError, prefix: tuple = ()) -> list[str]:
    """Put each refusal of the contract next to its field; the ones no field shows are
    returned (for the top of the form)."""
    by_path = {f.path: f for f in fields}
    loose = []
    for e in exc.errors():
        loc = [str(p) for p in e["loc"][len(prefix) :] if not isinstance(p, int)]
        msg = e["msg"].removeprefix("Value error, ")
        path = ".".join(loc)
        target = by_path.get(path) or next(
            (f for p, f in by_path.items() if path.startswith(p + ".")), None
        )
        if target is not None:
            target.error = _in_display_units(target, e["type"], msg)
        else:
            loose.append(f"{path}: {msg}" if path else msg)
    return loose


def fill(fields: list[FormField], form: dict[str, str]) -> None:
    """Show what the coach typed (after a refusal) rather than the defaults."""
    for f in fields:
        if f.kind == "checkbox":
            f.value = f.path in form
        elif f.pair:
            f.value = [form.get(f"{f.path}.{i}", "") for i in (0, 1)]
        elif f.path in form:
            f.value = form[f.path]


RANGE_ERRORS = {"less_than", "less_than_equal", "greater_than", "greater_than_equal"}


def _in_display_units(f: FormField, kind: str, msg: str) -> str:
    """A range refusal in the units the form shows (the contract speaks SI)."""
    if kind in RANGE_ERRORS and f.minimum is not None and f.maximum is not None:
        return f"between {f.minimum:g} and {f.maximum:g} {f.unit.label}".rstrip()
    return msg
