"""JSON Schema of behaviour trees, typed from the plugin registry and the routines known.

The mission format's own schema (:func:`nkauto.mission.mission_json_schema`) types a routine's
``tree`` as free-form: the tree builder checks it against the installed plugins. This module
makes the schema an editor can use to complete and check trees: every tree node is a mapping
with exactly one key, and that key is a composite, a decorator, a leaf type (its parameters
typed, with units) or a routine (its declared parameters typed); a bare name is a leaf or
routine whose parameters all have defaults. ISC strategy trees may also use strategy steps.

Routine names cannot be known from the format alone (a mission declares its own), so the schema
is made for a set of routines: those of ``nkauto:standard`` by default, or a given mission's or
library's (``nkauto schema FILE``).
"""
from __future__ import annotations

import copy
from typing import Any

from nkauto.mission.format import PARAM_TYPES, SITE, SITES
from nkauto.spec import Spec

#: a ``$param`` reference to a routine parameter, allowed wherever a value is
REF = {"type": "string", "pattern": r"^\$[a-z_][a-z0-9_]*$",
       "description": "a parameter of the routine this node is in: $name"}
_COMPOSITE_OPTIONS = {"name": {"type": "string"}, "memory": {"type": "boolean"}}
_COUNT = {"retry": "attempts", "repeat": "count", "with_recovery": "attempts", "timeout": "seconds"}


def _value(pspec: Any) -> dict[str, Any]:
    """The schema of one parameter value: its spec's, or a ``$param`` reference."""
    if pspec == SITE:
        own: dict[str, Any] = {"type": "string", "description": "a site name of the mission"}
    elif pspec == SITES:
        own = {"type": "array", "minItems": 1, "items": {"type": "string"},
               "description": "site names of the mission"}
    elif isinstance(pspec, Spec):
        own = pspec.json_schema()
    else:
        own = {}
    return {"anyOf": [own, REF], **({"description": own["description"]} if "description" in own else {})}


def _args(params: dict[str, Any], doc: str = "") -> dict[str, Any]:
    """The schema of an argument mapping for ``params`` (name -> spec or routine type)."""
    required = [name for name, p in params.items() if not (isinstance(p, Spec) and p.has_default)]
    schema: dict[str, Any] = {"type": "object", "additionalProperties": False,
                              "properties": {name: _value(p) for name, p in params.items()}}
    if required:
        schema["required"] = required
    else:
        schema = {"anyOf": [schema, {"type": "null"}]}
    if doc:
        schema["description"] = doc
    return schema


def _callables(leaves: Any, routines: dict[str, dict[str, Any]]) -> tuple[dict[str, Any], list[str]]:
    """(name -> argument schema, names usable bare) for leaf types and routines."""
    args: dict[str, Any] = {}
    bare: list[str] = []
    for name, entry in leaves.entries.items():
        args[name] = _args(entry.params, f"{entry.level or ''} leaf: {entry.doc}".strip(": "))
        if all(isinstance(p, Spec) and p.has_default for p in entry.params.values()):
            bare.append(name)
    for name, params in routines.items():
        specs = {p: PARAM_TYPES[t] for p, t in params.items()}
        args.setdefault(name, _args(specs, "routine"))
        if not specs:
            bare.append(name)
    return args, bare


def _node_schema(ref: str, callables: dict[str, Any], bare: list[str]) -> dict[str, Any]:
    node = {"$ref": ref}
    children = {"type": "array", "minItems": 1, "items": node}
    composite = {"anyOf": [children, {"type": "object", "additionalProperties": False, "required": ["children"],
                                      "properties": {"children": children, **_COMPOSITE_OPTIONS,
                                                     "policy": {"enum": ["all", "one"]}}}]}
    keys: dict[str, Any] = {k: composite for k in ("sequence", "selector", "parallel")}
    for kind, count in _COUNT.items():
        amount = {"anyOf": [{"type": "number", "exclusiveMinimum": 0}, {"type": "string"}]} if kind == "timeout" \
            else {"type": "integer", "minimum": 1}
        keys[kind] = {"type": "object", "additionalProperties": False, "required": [count, "child"],
                      "properties": {count: amount, "child": node}}
    keys["inverter"] = node
    keys["for_each_segment"] = node
    keys["for_each"] = {"type": "object", "additionalProperties": False, "required": ["items", "as", "child"],
                        "properties": {"items": {"anyOf": [{"type": "array"}, REF]},
                                       "as": {"type": "string", "pattern": r"^[a-z_][a-z0-9_]*$"}, "child": node}}
    keys.update((k, v) for k, v in callables.items() if k not in keys)
    return {"anyOf": [
        {"type": "string", "enum": sorted(set(bare))},
        {"type": "object", "minProperties": 1, "maxProperties": 1, "additionalProperties": False,
         "properties": keys},
    ], "description": "a tree node: a composite, a decorator, a leaf type or a routine (one key)"}


def _fault_item(base_item: dict[str, Any], fault_types: Any) -> dict[str, Any]:
    """A fault entry typed per installed fault type: its ``kind`` one of them, its own
    parameters (with units) beside the timing keys, nothing else."""
    timing = {k: v for k, v in base_item["properties"].items() if k != "kind"}
    variants = []
    for kind, entry in sorted(fault_types.entries.items()):
        props = {"kind": {"const": kind, "description": entry.doc or f"fault type {kind}"}, **timing,
                 **{name: p.json_schema() for name, p in entry.params.items() if isinstance(p, Spec)}}
        required = ["kind", *(n for n, p in entry.params.items() if isinstance(p, Spec) and not p.has_default)]
        variants.append({"type": "object", "properties": props, "required": required,
                         "additionalProperties": False})
    return {"oneOf": variants, "description": base_item.get("description", "a fault to inject")}


def typed_schema(base: dict[str, Any], leaves: Any, strategies: Any,
                 routines: dict[str, dict[str, Any]], parts: dict[str, list[str]] | None = None,
                 fault_types: Any = None) -> dict[str, Any]:
    """``base`` (a mission or library schema) with every routine's and strategy's ``tree`` and
    every plan step typed: ``leaves``/``strategies`` are the registries, ``routines`` maps the
    routine names known to their declared parameters (name -> type); ``parts`` (role -> the
    installed names) types the ``plugins`` choices, ``fault_types`` (the registry) the faults."""
    schema = copy.deepcopy(base)
    callables, bare = _callables(leaves, routines)
    steps = {name: _args(e.params, f"ISC strategy step: {e.doc}") for name, e in strategies.entries.items()}
    step_bare = [n for n, e in strategies.entries.items()
                 if all(isinstance(p, Spec) and p.has_default for p in e.params.values())]
    defs = schema.setdefault("$defs", {})
    defs["node"] = _node_schema("#/$defs/node", callables, bare)
    defs["isc_node"] = _node_schema("#/$defs/isc_node", {**steps, **callables}, bare + step_bare)
    props = schema["properties"]
    props["routines"]["items"]["properties"]["tree"] = {"$ref": "#/$defs/node"}
    props["isc"]["properties"]["strategies"]["items"]["properties"]["tree"] = {"$ref": "#/$defs/isc_node"}
    if "plan" in props:
        calls = {name: _args({p: PARAM_TYPES[t] for p, t in params.items()}, "routine")
                 for name, params in routines.items()}
        props["plan"]["items"] = {"type": "object", "minProperties": 1, "maxProperties": 1,
                                  "additionalProperties": False, "properties": calls,
                                  "description": "one routine call: routine name -> arguments"}
    plugins = props.get("plugins", {}).get("properties", {})
    for role, names in (parts or {}).items():
        if role in plugins:
            plugins[role] = {**plugins[role], "enum": [*sorted(names), None]}
    if fault_types is not None and "faults" in props:
        props["faults"]["items"] = _fault_item(props["faults"]["items"], fault_types)
    return schema
