"""Resolving a checkpoint config's ``${...}`` interpolations without executing anything.

UMI configs are OmegaConf trees saved **unresolved**: values such as ``${task.shape_meta}``,
``${..horizon}`` or ``${eval:'(${task.camera_obs_latency} - ${task.robot_obs_latency}) * 60'}``.
UMI registers Python's ``eval`` as the ``eval`` resolver; that would run arbitrary code from an
untrusted file, so this module implements the subset of the interpolation language the
configs use on a plain (already unpickled, ``OmegaConf.to_container(resolve=False)``) tree:

* node references: absolute ``${a.b.c}`` (list items ``${a.0}`` or ``${a[0]}``) and relative
  ``${.sibling}``, ``${..uncle}`` (one leading dot per level, as OmegaConf);
* ``${eval:'<expr>'}``: interpolations inside the quoted expression are substituted first, the
  result is evaluated by :func:`evaluate_arithmetic`, an AST walker that only knows numbers,
  ``+ - * / // % **``, parentheses and ``int float abs round min max``;
* any other resolver (``now``, ``oc.env`` ...) is *not* evaluated: the value becomes an
  :class:`Unresolved` marker and only an attempt to use it raises.

A value that is exactly one interpolation keeps the referenced value's type; text mixed with
interpolations becomes a string (as in OmegaConf).
"""

from __future__ import annotations

import ast
import operator
import re
from dataclasses import dataclass
from typing import Any

from core.errors import CheckpointError

#: Largest exponent ``**`` accepts (guards against ``9**9**9``-style resource exhaustion).
MAX_EXPONENT = 64
#: Longest expression :func:`evaluate_arithmetic` parses [characters].
MAX_EXPRESSION_LENGTH = 1000

_BINOPS = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.FloorDiv: operator.floordiv,
    ast.Mod: operator.mod,
    ast.Pow: operator.pow,
}
_UNARYOPS = {ast.UAdd: operator.pos, ast.USub: operator.neg}
_FUNCTIONS = {"int": int, "float": float, "abs": abs, "round": round, "min": min, "max": max}
_RESOLVER_RE = re.compile(r"^\s*([A-Za-z_][\w.\-]*)\s*:(.*)$", re.DOTALL)


@dataclass(frozen=True)
class Unresolved:
    """Stands in for a value that could not be resolved; ``reason`` says why."""

    path: str
    reason: str


class _ResolveError(Exception):
    pass


def evaluate_arithmetic(expression: str) -> int | float:
    """Value of an arithmetic expression, computed by walking its syntax tree (never ``eval``).

    Raises :class:`~core.errors.CheckpointError` naming the construct for anything beyond
    numbers, arithmetic operators, parentheses and the functions ``int float abs round min max``.
    """
    if len(expression) > MAX_EXPRESSION_LENGTH:
        raise CheckpointError(f"eval expression is {len(expression)} characters; at most {MAX_EXPRESSION_LENGTH} allowed")
    try:
        tree = ast.parse(expression.strip(), mode="eval")
    except SyntaxError as exc:
        raise CheckpointError(f"eval expression {expression!r} is not valid arithmetic: {exc.msg}") from None

    def walk(node: ast.AST) -> int | float:
        if isinstance(node, ast.Expression):
            return walk(node.body)
        if isinstance(node, ast.Constant) and type(node.value) in (int, float, bool):
            return node.value
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            left, right = walk(node.left), walk(node.right)
            if isinstance(node.op, ast.Pow) and abs(right) > MAX_EXPONENT:
                raise CheckpointError(f"eval expression {expression!r}: exponent {right} exceeds {MAX_EXPONENT}")
            try:
                return _BINOPS[type(node.op)](left, right)
            except ZeroDivisionError:
                raise CheckpointError(f"eval expression {expression!r} divides by zero") from None
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARYOPS:
            return _UNARYOPS[type(node.op)](walk(node.operand))
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id in _FUNCTIONS
            and not node.keywords
        ):
            return _FUNCTIONS[node.func.id](*[walk(a) for a in node.args])
        raise CheckpointError(
            f"eval expression {expression!r} uses {type(node).__name__!s} "
            f"({ast.unparse(node)}); only numbers, + - * / // % **, "
            f"parentheses and {', '.join(_FUNCTIONS)} are evaluated (the file is untrusted)"
        )

    return walk(tree)


def _split_interpolations(text: str) -> list[tuple[bool, str]]:
    """``[(is_interpolation, piece)]``: literal text and the bodies of top-level ``${...}``."""
    pieces: list[tuple[bool, str]] = []
    i, start = 0, 0
    while i < len(text):
        if text.startswith("${", i):
            if i > start:
                pieces.append((False, text[start:i]))
            # quotes make a "}" literal, except the one closing an interpolation opened inside them
            depth, j, quote, quote_depth = 1, i + 2, None, 0
            while j < len(text) and depth:
                c = text[j]
                if text.startswith("${", j):
                    depth += 1
                    j += 1
                elif quote is not None:
                    if c == quote and depth == quote_depth:
                        quote = None
                    elif c == "}" and depth > quote_depth:
                        depth -= 1
                elif c in "'\"":
                    quote, quote_depth = c, depth
                elif c == "}":
                    depth -= 1
                j += 1
            if depth:
                raise _ResolveError(f"unbalanced interpolation in {text!r}")
            pieces.append((True, text[i + 2 : j - 1]))
            i = start = j
        else:
            i += 1
    if start < len(text):
        pieces.append((False, text[start:]))
    return pieces


def _parse_path(ref: str, here: tuple) -> tuple:
    ref = ref.strip()
    dots = len(ref) - len(ref.lstrip("."))
    rest = ref[dots:]
    segments: list[Any] = []
    for part in re.split(r"\.", rest.replace("[", ".").replace("]", "")) if rest else []:
        if part == "":
            raise _ResolveError(f"malformed node reference ${{{ref}}}")
        segments.append(int(part) if part.isdigit() else part)
    if dots == 0:
        return tuple(segments)
    base = here[:-1]
    up = dots - 1
    if up > len(base):
        raise _ResolveError(f"relative reference ${{{ref}}} climbs above the config root")
    return tuple(base[: len(base) - up]) + tuple(segments)


def _fmt(path: tuple) -> str:
    return ".".join(str(p) for p in path) or "(root)"


class ConfigResolver:
    """Resolves every interpolation of a plain config tree (dicts, lists, scalars)."""

    def __init__(self, root: dict) -> None:
        self.root = root
        self._cache: dict[tuple, Any] = {}
        self._active: list[tuple] = []

    def _raw(self, path: tuple) -> Any:
        node: Any = self.root
        for i, key in enumerate(path):
            if isinstance(node, dict) and key in node:
                node = node[key]
            elif isinstance(node, dict) and str(key) in node:
                node = node[str(key)]
            elif isinstance(node, list) and isinstance(key, int) and 0 <= key < len(node):
                node = node[key]
            else:
                raise _ResolveError(f"the config has no key {_fmt(path[: i + 1])!r}")
        return node

    def value(self, path: tuple) -> Any:
        """Resolved value at ``path`` (containers are resolved deeply). Raises on failure."""
        if path in self._cache:
            return self._cache[path]
        if path in self._active:
            cycle = " -> ".join(_fmt(p) for p in [*self._active[self._active.index(path):], path])
            raise _ResolveError(f"interpolation cycle: {cycle}")
        self._active.append(path)
        try:
            raw = self._raw(path)
            if isinstance(raw, dict):
                out: Any = {k: self.value((*path, k)) for k in raw}
            elif isinstance(raw, list):
                out = [self.value((*path, i)) for i in range(len(raw))]
            elif isinstance(raw, str) and "${" in raw:
                out = self._interpolate(raw, path)
            else:
                out = raw
        finally:
            self._active.pop()
        self._cache[path] = out
        return out

    def _interpolate(self, text: str, here: tuple) -> Any:
        pieces = _split_interpolations(text)
        if len(pieces) == 1 and pieces[0][0]:
            return self._body(pieces[0][1], here)
        return "".join(self._as_text(self._body(p, here)) if is_i else p for is_i, p in pieces)

    @staticmethod
    def _as_text(value: Any) -> str:
        if isinstance(value, (dict, list)):
            raise _ResolveError("a container cannot be interpolated into a string")
        return str(value)

    def _body(self, body: str, here: tuple) -> Any:
        m = _RESOLVER_RE.match(body)
        if m is None:
            return self.value(_parse_path(body, here))
        name, arg = m.group(1), m.group(2).strip()
        if name != "eval":
            raise _ResolveError(
                f"resolver {name!r} is not evaluated when loading a checkpoint (only node references and "
                f"arithmetic ${{eval:...}} are)"
            )
        if len(arg) >= 2 and arg[0] in "'\"" and arg[-1] == arg[0]:
            arg = arg[1:-1]
        expression = self._interpolate(arg, here) if "${" in arg else arg
        try:
            return evaluate_arithmetic(str(expression))
        except CheckpointError as exc:
            raise _ResolveError(str(exc)) from None

    def resolve(self) -> dict:
        """The whole tree resolved; values that fail become :class:`Unresolved` markers."""

        def walk(node: Any, path: tuple) -> Any:
            if isinstance(node, dict):
                return {k: walk(v, (*path, k)) for k, v in node.items()}
            if isinstance(node, list):
                return [walk(v, (*path, i)) for i, v in enumerate(node)]
            if isinstance(node, str) and "${" in node:
                try:
                    return self.value(path)
                except _ResolveError as exc:
                    self._active.clear()
                    return Unresolved(_fmt(path), str(exc))
            return node

        return walk(self.root, ())


def resolve_config(tree: dict) -> dict:
    """A resolved copy of a plain config tree (see the module docstring)."""
    return ConfigResolver(tree).resolve()


_REQUIRED = object()


def cfg_get(tree: dict, dotted: str, default: Any = _REQUIRED) -> Any:
    """``tree[a][b][c]`` for ``"a.b.c"`` in a resolved tree, with errors that name the key.

    A missing key returns ``default`` when given; an :class:`Unresolved` value always raises.
    """
    node: Any = tree
    parts = dotted.split(".")
    for i, key in enumerate(parts):
        if isinstance(node, Unresolved):
            break
        if isinstance(node, dict) and key in node:
            node = node[key]
        elif isinstance(node, list) and key.isdigit() and int(key) < len(node):
            node = node[int(key)]
        else:
            if default is not _REQUIRED:
                return default
            have = sorted(node) if isinstance(node, dict) else type(node).__name__
            raise CheckpointError(
                f"the checkpoint config has no {'.'.join(parts[: i + 1])!r} (needed: {dotted!r}); "
                f"keys there: {have}"
            )
    if isinstance(node, Unresolved):
        raise CheckpointError(f"checkpoint config value {node.path!r} cannot be resolved: {node.reason}")
    return _check_resolved(node, dotted)


def _check_resolved(node: Any, where: str) -> Any:
    if isinstance(node, Unresolved):
        raise CheckpointError(f"checkpoint config value {node.path!r} cannot be resolved: {node.reason}")
    if isinstance(node, dict):
        for k, v in node.items():
            _check_resolved(v, f"{where}.{k}")
    elif isinstance(node, list):
        for i, v in enumerate(node):
            _check_resolved(v, f"{where}.{i}")
    return node
