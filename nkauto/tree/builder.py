"""Builds py_trees trees from the routines of a mission, enforcing the control levels.

A tree node in YAML is a mapping with one key:

- a composite: ``sequence``/``selector`` (a list of children, or ``{children, memory, name}``),
  ``parallel`` (``{children, policy: all|one}``);
- a decorator: ``retry {attempts, child}``, ``repeat {count, child}``, ``inverter: node``,
  ``timeout {seconds, child}`` (simulated time), ``with_recovery {attempts, child}`` (the ISC
  pool), ``for_each_segment: node`` (once per PSL segment), ``for_each {items, as, child}``
  (expanded when the tree is built);
- a leaf type contributed by a plugin, with its arguments: ``rotate_to: {heading_deg: 90}``;
- a routine of the library, with its arguments: ``reach_site: {site: $site}``.

A bare string is a leaf or routine without arguments. ``$name`` stands for an argument of the
enclosing routine. Every check reports the file, line and column of the offending text.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import py_trees

from nkauto import levels, spec
from nkauto.contract.build import Build
from nkauto.errors import Collected, Mark, MissionError, did_you_mean
from nkauto.host.registry import Registry
from nkauto.mission.format import PARAM_TYPES, SITE, SITES
from nkauto.spec import check_args
from nkauto.tree.blackboard import RunBlackboard
from nkauto.tree.context import RunContext
from nkauto.tree.nodes import (
    ForEachSegment,
    Recovery,
    SimTimeout,
    StrategyGuard,
    StrategyPool,
)
from nkauto.yaml_source import key_mark_of, mark_of

COMPOSITES = ("sequence", "selector", "parallel")
#: the name of every with_recovery's strategy pool node (paths through it are ISC's, not the mission's)
POOL_NAME = "ISC strategy pool"
DECORATORS = ("retry", "repeat", "inverter", "timeout", "with_recovery", "for_each_segment", "for_each")
KEYWORDS = COMPOSITES + DECORATORS


STRATEGY_LEVEL = "task"  # ISC strategy trees may use what a task may use


@dataclass
class Scope:
    """Where a node is being built: the routine's level and its arguments."""

    level: str
    owner: str  # "routine 'x'" / "isc strategy 'y'" / "plan"
    params: dict[str, str]  # declared parameter -> type
    args: dict[str, tuple[Any, Mark | None]] | None  # None: checking only, nothing built
    in_isc: bool = False
    stack: tuple[str, ...] = field(default_factory=tuple)

    @property
    def building(self) -> bool:
        return self.args is not None


class TreeBuilder:
    """Checks a mission's routine library and builds the behaviour tree of its plan."""

    def __init__(self, mission: Any, leaves: Registry, strategies: Registry, ctx: RunContext | None = None,
                 hypotheses: Registry | None = None):
        self.mission = mission
        self.leaves = leaves
        self.strategies = strategies
        self.hypotheses = hypotheses
        self.ctx = ctx
        self.blackboard = ctx.blackboard if ctx is not None else RunBlackboard()
        self.sites_used: list[str] = []  # sites named by leaves of the built tree, in order
        self._collect_sites = False
        clash = set(mission.routines) & (set(leaves.entries) | set(KEYWORDS))
        for name in sorted(clash):
            raise MissionError(f"routine '{name}' has the name of a built-in node or leaf type",
                               mission.routines[name].mark)

    # ----------------------------------------------------------------- public API
    def check(self) -> None:
        """Check every routine, strategy and plan step without building anything. Each is
        checked even when another failed: every problem is raised, together
        (:class:`~nkauto.errors.MissionErrors`)."""
        errors = Collected()
        for routine in self.mission.routines.values():
            errors.run(self._node, routine.tree,
                       Scope(routine.level, f"routine '{routine.name}'", routine.params, None), routine.mark)
        for strategy in self.mission.strategies:
            errors.run(self._check_strategy, strategy)
        for step in self.mission.plan:
            errors.run(self._plan_step, step, build=False)
        errors.raise_any()

    def _check_strategy(self, strategy: Any) -> None:
        self._node(strategy.tree, Scope(STRATEGY_LEVEL, f"isc strategy '{strategy.name}'", {}, None,
                                        in_isc=True), strategy.mark)
        if self.hypotheses is not None:
            for kind, kmark in zip(strategy.hypotheses, strategy.hypothesis_marks or
                                   [strategy.mark] * len(strategy.hypotheses)):
                if kind not in self.hypotheses:
                    known = ", ".join(self.hypotheses.names()) or "none installed"
                    raise MissionError(f"isc strategy '{strategy.name}': unknown fault hypothesis '{kind}' "
                                       f"(known: {known})", kmark, did_you_mean(kind, self.hypotheses.entries))

    def build(self) -> py_trees.behaviour.Behaviour:
        """The whole mission: a sequence of the plan's compound tasks."""
        self.check()
        self._collect_sites = True
        children = [self._plan_step(step, build=True) for step in self.mission.plan]
        self._collect_sites = False
        root = py_trees.composites.Sequence(f"mission {self.mission.name}", memory=True, children=children)
        _tag(root, kind="mission", level=None)
        return root

    def build_routine(self, name: str, args: dict[str, Any] | None = None) -> py_trees.behaviour.Behaviour:
        """One routine of any level on its own (for tests and tools), its arguments given as the
        YAML would write them (``{"site": "A"}``, ``{"distance": "0.5 m"}``) and checked like a
        call's."""
        routine = self.mission.routines.get(name)
        if routine is None:
            raise MissionError(f"unknown routine '{name}'", None, did_you_mean(name, self.mission.routines))
        scope = Scope("plan", f"build_routine('{name}')", {}, {})
        located = self._call_args(routine, dict(args or {}), routine.mark, scope)
        return self._instantiate(routine, located, scope)

    def build_pool(self) -> py_trees.behaviour.Behaviour:
        """A fresh ISC strategy pool: a selector of guard -> strategy branches, first fit wins."""
        branches: list[py_trees.behaviour.Behaviour] = []
        for strategy in self.mission.strategies:
            scope = Scope(STRATEGY_LEVEL, f"isc strategy '{strategy.name}'", {}, {}, in_isc=True)
            guard = StrategyGuard(f"fits {strategy.name}?", strategy.name, strategy.events,
                                  strategy.max_attempts, self.ctx, category=strategy.category,
                                  hypotheses=strategy.hypotheses, min_severity=strategy.min_severity,
                                  max_remaining_m=strategy.max_remaining_m, cost=strategy.cost)
            _tag(guard, kind="guard", level=None)
            body = self._node(strategy.tree, scope, strategy.mark)
            branch = py_trees.composites.Sequence(strategy.name, memory=True, children=[guard, body])
            _tag(branch, kind="strategy", level=None)
            branches.append(branch)
        pool = StrategyPool(POOL_NAME, branches, [s.cost for s in self.mission.strategies], self.ctx)
        _tag(pool, kind="isc_pool", level=None)
        return pool

    # ----------------------------------------------------------------- plan
    def _plan_step(self, step: Any, build: bool) -> Any:
        routine = self.mission.routines.get(step.routine)
        if routine is None:
            raise MissionError(f"unknown routine '{step.routine}' in the plan", step.mark,
                               did_you_mean(step.routine, self.mission.routines))
        if routine.level != "compound_task":
            raise MissionError(f"the plan lists compound tasks only; '{step.routine}' is {_a(routine.level)}"
                               " routine", step.mark)
        scope = Scope("compound_task", "plan", {}, {} if build else None)
        scope.level = "plan"  # the plan may call compound tasks
        located = self._call_args(routine, step.args, step.mark, scope)
        if not build:
            return None
        return self._instantiate(routine, located, scope)

    # ----------------------------------------------------------------- nodes
    def _node(self, node: Any, scope: Scope, mark: Mark | None) -> Any:
        if isinstance(node, str):
            return self._named(node, None, scope, mark)
        if not isinstance(node, dict) or len(node) != 1:
            raise MissionError(
                f"a tree node in {scope.owner} must be a leaf or routine name, or a mapping with one key "
                "(a composite, decorator, leaf type or routine)", mark)
        (key, value), = node.items()
        kmark, vmark = key_mark_of(node, key), mark_of(node, key)
        if key in COMPOSITES:
            return self._composite(key, value, scope, kmark, vmark)
        if key in DECORATORS:
            return self._decorator(key, value, scope, kmark, vmark)
        return self._named(key, value, scope, kmark, vmark)

    def _children(self, value: Any, vmark: Mark | None, what: str, scope: Scope) -> list[Any]:
        children = value.get("children") if isinstance(value, dict) else value
        cmark = mark_of(value, "children") if isinstance(value, dict) else vmark
        if not isinstance(children, list) or not children:
            raise MissionError(f"'{what}' needs a non-empty list of children", cmark)
        errors = Collected()   # siblings are independent: a misspelt one does not hide the next's mistake
        built = [errors.run(self._node, child, scope, mark_of(children, i) or cmark)
                 for i, child in enumerate(children)]
        errors.raise_any()
        return built

    def _options(self, value: Any, vmark: Mark | None, what: str, allowed: dict[str, Any]) -> dict[str, Any]:
        """Check the option keys of a composite/decorator mapping; returns converted values."""
        if not isinstance(value, dict):
            return {}
        out = {}
        for key in value:
            if key not in allowed:
                raise MissionError(f"unknown option '{key}' of '{what}' (options: {', '.join(allowed)})",
                                   key_mark_of(value, key), did_you_mean(key, allowed))
            check = allowed[key]
            out[key] = value[key] if check is None else check.check(value[key], mark_of(value, key))
        return out

    def _composite(self, kind: str, value: Any, scope: Scope, kmark: Mark | None, vmark: Mark | None) -> Any:
        allowed: dict[str, Any] = {"children": None, "name": spec.Str()}
        if kind == "parallel":
            allowed["policy"] = spec.Enum(["all", "one"])
        else:
            allowed["memory"] = spec.Bool()
        opts = self._options(value, vmark, kind, allowed)
        children = self._children(value, vmark, kind, scope)
        if not scope.building:
            return None
        name = opts.get("name") or kind
        node: py_trees.composites.Composite
        if kind == "sequence":
            node = py_trees.composites.Sequence(name, memory=opts.get("memory", True), children=children)
        elif kind == "selector":
            node = py_trees.composites.Selector(name, memory=opts.get("memory", True), children=children)
        else:
            policy = (py_trees.common.ParallelPolicy.SuccessOnOne() if opts.get("policy") == "one"
                      else py_trees.common.ParallelPolicy.SuccessOnAll())
            node = py_trees.composites.Parallel(name, policy=policy, children=children)
        _tag(node, kind="composite", level=None, mark=kmark)
        return node

    def _decorator(self, kind: str, value: Any, scope: Scope, kmark: Mark | None, vmark: Mark | None) -> Any:
        node: py_trees.behaviour.Behaviour
        if kind in ("inverter", "for_each_segment"):
            child = self._node(value, scope, vmark)
            if not scope.building:
                return None
            node = (py_trees.decorators.Inverter(kind, child) if kind == "inverter"
                    else ForEachSegment("for each segment", child, self.blackboard))
        elif kind == "for_each":
            return self._for_each(value, scope, kmark, vmark)
        else:
            count = {"retry": "attempts", "repeat": "count", "timeout": "seconds",
                     "with_recovery": "attempts"}[kind]
            count_spec = spec.Num(unit="s", min=0) if kind == "timeout" else spec.Int(min=1)
            opts = self._options(value, vmark, kind, {count: count_spec, "child": None})
            if count not in opts or "child" not in opts:
                raise MissionError(f"'{kind}' needs '{count}' and 'child'", vmark)
            child = self._node(value["child"], scope, mark_of(value, "child"))
            if not scope.building:
                if kind == "with_recovery" and scope.in_isc:
                    raise MissionError("'with_recovery' cannot be used inside an ISC strategy", kmark)
                return None
            n = opts[count]
            if kind == "retry":
                node = py_trees.decorators.Retry(f"retry x{n}", child, n)
            elif kind == "repeat":
                node = py_trees.decorators.Repeat(f"repeat x{n}", child, n)
            elif kind == "timeout":
                node = SimTimeout(f"timeout {n:g} s", child, n, self.ctx)
            else:
                node = Recovery(f"with recovery x{n}", child, self.build_pool(), n, self.ctx)
        _tag(node, kind="decorator", level=None, mark=kmark)
        return node

    def _for_each(self, value: Any, scope: Scope, kmark: Mark | None, vmark: Mark | None) -> Any:
        opts = self._options(value, vmark, "for_each", {"items": None, "as": spec.Str(pattern=r"^[a-z_][a-z0-9_]*$"),
                                                        "child": None})
        if not all(k in opts for k in ("items", "as", "child")):
            raise MissionError("'for_each' needs 'items', 'as' and 'child'", vmark)
        var = opts["as"]
        inner_params = dict(scope.params)
        inner_params[var] = "any"
        imark = mark_of(value, "items")
        items, items_mark = self._resolve(value["items"], scope, imark)
        if scope.args is None:  # checking only: a literal must be a list now, not when the run gets there
            raw = value["items"]
            if not isinstance(raw, list) and not (isinstance(raw, str) and raw.startswith("$")):
                raise MissionError(f"'for_each' items must be a list or a $parameter; got {raw!r}", imark or vmark)
            self._node(value["child"], Scope(scope.level, scope.owner, inner_params, None, scope.in_isc,
                                             scope.stack), mark_of(value, "child"))
            return None
        if not isinstance(items, list):
            raise MissionError("'for_each' items must be a list", items_mark)
        children = []
        for i, item in enumerate(items):
            args = dict(scope.args)
            args[var] = (item, mark_of(items, i) or items_mark)
            inner = Scope(scope.level, scope.owner, inner_params, args, scope.in_isc, scope.stack)
            children.append(self._node(value["child"], inner, mark_of(value, "child")))
        node = py_trees.composites.Sequence(f"for each {var}", memory=True, children=children)
        _tag(node, kind="composite", level=None, mark=kmark)
        return node

    # ----------------------------------------------------------------- leaves and routines
    def _named(self, name: Any, value: Any, scope: Scope, kmark: Mark | None, vmark: Mark | None = None) -> Any:
        vmark = vmark or kmark
        if name in self.leaves or (name in self.strategies):
            return self._leaf(name, value, scope, kmark, vmark)
        routine = self.mission.routines.get(name)
        if routine is None:
            known = list(self.leaves.entries) + list(self.mission.routines) + list(KEYWORDS)
            if scope.in_isc:
                known += list(self.strategies.entries)
            raise MissionError(f"unknown leaf type or routine '{name}' in {scope.owner}", kmark,
                               did_you_mean(name, known))
        if scope.level != "plan" and not levels.routine_allowed(scope.level, routine.level):
            raise MissionError(
                f"level violation: {scope.owner} is {_a(scope.level)} routine and may call only lower-level "
                f"routines, but '{name}' is {_a(routine.level)} routine", kmark)
        if name in scope.stack:
            raise MissionError(f"routine '{name}' calls itself (through {' -> '.join(scope.stack)})", kmark)
        located = self._call_args(routine, value, vmark, scope)
        if not scope.building:
            return None
        return self._instantiate(routine, located, scope)

    def _leaf(self, name: str, value: Any, scope: Scope, kmark: Mark | None, vmark: Mark | None) -> Any:
        is_strategy = name in self.strategies and name not in self.leaves
        entry = (self.strategies if is_strategy else self.leaves).entries[name]
        if is_strategy and not scope.in_isc:
            raise MissionError(f"'{name}' is an ISC strategy step and may be used only in isc.strategies", kmark)
        if entry.level and scope.level != "plan" and not levels.leaf_allowed(scope.level, entry.level):
            raise MissionError(
                f"level violation: '{name}' is {_a(entry.level)} leaf, above {scope.owner} "
                f"({_a(scope.level)} routine may use leaves of its own level or below)", kmark)
        raw = value or {}
        args = check_args(f"'{name}' (in {scope.owner})", entry.params, raw, vmark,
                          lambda pspec, v, m: self._check_value(pspec, *self._resolve(v, scope, m)),
                          skip=None if scope.building else (lambda v, m: self._declared_ref(v, scope, m)))
        if not scope.building:
            return None
        label = name if not raw else f"{name}({', '.join(f'{k}={_short(raw[k], scope)}' for k in raw)})"
        registry = self.strategies if is_strategy else self.leaves
        build = Build(label, args, self.mission, self.ctx.rng if self.ctx is not None else np.random.default_rng(0),
                      self.ctx)
        node = registry.make(name, build, kmark)
        node.nk_kind, node.nk_level, node.nk_mark = ("strategy_step" if is_strategy else "leaf"), entry.level, kmark
        node.nk_plugin = entry.plugin
        return node

    def _call_args(self, routine: Any, value: Any, vmark: Mark | None, scope: Scope) -> dict[str, tuple[Any, Any]]:
        """Check a routine call's arguments against its declared parameters; returns each
        argument as (value with ``$refs`` substituted, mark of where it was written)."""

        def located(pspec: Any, raw: Any, mark: Mark | None) -> tuple[Any, Any]:
            resolved, rmark = self._resolve(raw, scope, mark)
            if scope.building or not _is_ref(raw):
                self._check_value(pspec, resolved, rmark)
            return resolved, rmark

        params = {name: PARAM_TYPES[ptype] for name, ptype in routine.params.items()}
        return check_args(f"routine '{routine.name}'", params, value, vmark, located)

    def _instantiate(self, routine: Any, located: dict[str, tuple[Any, Any]], outer: Scope) -> Any:
        scope = Scope(routine.level, f"routine '{routine.name}'", routine.params, located,
                      stack=outer.stack + (routine.name,))
        body = self._node(routine.tree, scope, routine.mark)
        label = routine.name if not located else (
            f"{routine.name}({', '.join(f'{k}={_short(v[0], scope)}' for k, v in located.items())})")
        node: py_trees.composites.Composite
        if isinstance(body, py_trees.composites.Composite) and body.name in COMPOSITES:
            body.name, node = label, body  # the routine's own composite stands for it
        else:
            node = py_trees.composites.Sequence(label, memory=True, children=[body])
        _tag(node, kind="routine", level=routine.level, mark=routine.mark)
        return node

    def _resolve(self, value: Any, scope: Scope, mark: Mark | None) -> tuple[Any, Mark | None]:
        """Substitute ``$param`` references (also inside lists) by the routine's arguments."""
        if _is_ref(value):
            pname = value[1:]
            if pname not in scope.params:
                raise MissionError(f"'{value}' is not a parameter of {scope.owner}", mark,
                                   did_you_mean(pname, scope.params))
            if scope.args is None:  # checking only
                return value, mark
            return scope.args[pname]
        if isinstance(value, list) and any(_is_ref(v) for v in value):
            out = []
            for i, item in enumerate(value):
                out.append(self._resolve(item, scope, mark_of(value, i) or mark)[0])
            return out, mark
        return value, mark

    def _declared_ref(self, value: Any, scope: Scope, mark: Mark | None) -> bool:
        """True for a ``$param`` reference (checked to be declared), False for a literal."""
        if not _is_ref(value):
            return False
        self._resolve(value, scope, mark)
        return True

    def _check_value(self, pspec: Any, value: Any, mark: Mark | None) -> Any:
        if pspec is None:
            return value
        if pspec == SITE:
            site = self._site(value, mark)
            if self._collect_sites and not _is_ref(site) and site not in self.sites_used:
                self.sites_used.append(site)
            return site
        if pspec == SITES:
            if not isinstance(value, list) or not value:
                raise MissionError("expected a non-empty list of site names", mark)
            return [self._site(v, mark_of(value, i) or mark) for i, v in enumerate(value)]
        return pspec.check(value, mark)

    def _site(self, value: Any, mark: Mark | None) -> str:
        if _is_ref(value):
            return value
        if not isinstance(value, str) or value not in self.mission.sites:
            known = ", ".join(self.mission.sites) or "none"
            raise MissionError(f"unknown site '{value}' (sites: {known})", mark,
                               did_you_mean(str(value), self.mission.sites))
        return value


def _tag(node: py_trees.behaviour.Behaviour, **attrs: Any) -> None:
    """Set the builder's ``nk_<name>`` attributes on a py_trees node (the report and the dry run
    read them with getattr)."""
    for name, value in attrs.items():
        setattr(node, f"nk_{name}", value)


def _a(level: str) -> str:
    """'an activity', 'a task': the level name with its article."""
    return f"{'an' if level[0] in 'aeiou' else 'a'} {level.replace('_', ' ')}"


def _is_ref(value: Any) -> bool:
    return isinstance(value, str) and value.startswith("$")


def _short(value: Any, scope: Scope) -> str:
    if _is_ref(value) and scope.args and value[1:] in scope.args:
        value = scope.args[value[1:]][0]
    text = ",".join(map(str, value)) if isinstance(value, list) else str(value)
    return text if len(text) <= 24 else text[:21] + "..."
