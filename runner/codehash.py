"""What a node's cache key knows of its code: the functions it runs and the code they use.

``code_digests(function, setup)`` returns ``{qualified name: digest}``: one entry for the
node's function, one for its setup, and one for every function, class and module-level
constant of the *followed* packages that they use, transitively::

    {"myplugin.smooth.smooth": "3f1c…",          # the node's function
     "myplugin.helpers.laplacian": "a90e…",     # a function it calls
     "myplugin.helpers.WEIGHT": "77d2…", …}     # a constant it reads

So editing one helper invalidates the nodes that call it, and no others, and editing a
comment or a docstring invalidates nothing. ``ebdt run --explain`` names the entries that
changed.

**Followed.** The ``ebdt`` namespace except the framework ``ebdt.runner`` (it changes
results only through ``cache.FORMAT``), plus the top-level package of the node's own
module: a plugin's helpers, a script's ``__main__``, a test module.

**Digest.** A definition is taken from its module's source as it is on disk, parsed with
``ast``. Statements that are only a string literal (docstrings, attribute docs) are
dropped, and the syntax tree without positions is hashed (xxh3-128): comments, blank
lines, docstrings and moving code up or down the file change nothing. A module-level
constant is the top-level statement(s) binding it (with the ``if``/``try`` around them).

**Speed.** Each version of a file is analysed once per process (known by path, mtime and
size), and the analysis is kept beside the file's ``.pyc`` (``__pycache__``, bound to the
hash of the file's bytes), so a fresh process parses only the files edited since. Where
Python writes no bytecode (``python -B``, ``$PYTHONDONTWRITEBYTECODE``, as many container
images set), the analyses go to a folder of their own instead (``memo_folder``), never
beside the sources. A call whose files have not changed costs one ``os.stat`` per file.

**Use.** What a definition uses is every name its body, decorators, default values and
annotations load (``gradients``, or chains ``geometry.gradients``) that its own scopes do
not bind, and every import inside it. Names are resolved through the module's top-level
bindings as written: definitions, assignments, imports and re-exports, relative and
star imports. A helper imported lazily, inside a function, counts too, and nothing is
imported to find it. A name the source does not bind (made at run time) is looked up in
the function's ``__globals__``, and a nested function's free names in its
``__closure__``. A class counts as its whole body: its methods and what they use.

**Fallbacks.** A function whose source cannot be found (made by ``exec``, a lambda) counts
as the digest of its whole module, plus what the module uses; a function without any
source file (``python -c``) as the digest of its code object.

**Limits.** Code reached only through a value at run time is not seen: a method of an
object whose class no followed code names, or ``getattr(module, name)`` with a computed
name. Bump the node's ``version`` when that matters. Source edited after the module was
imported counts as edited, although the process still runs the old code.
"""

from __future__ import annotations

import ast
import contextlib
import importlib.util
import inspect
import json
import marshal
import os
import sys
import tempfile
import textwrap
import types
from collections.abc import Callable, Iterable, Iterator
from functools import partial
from pathlib import Path
from typing import Any, NamedTuple

from ebdt.runner.cache import canonical, digest
from ebdt.runner.jsonfile import load_json

FRAMEWORK = "ebdt.runner"
"""The framework's package: never followed."""

NAMESPACE = "ebdt"
"""The namespace whose packages are followed (except the framework)."""

_MISSING = object()


def code_digests(*functions: Callable[..., Any] | None) -> dict[str, str]:
    """``{qualified name: digest}`` of ``functions`` and the followed code they use.

    ``None`` entries are skipped (a node without setup). See "Speed" in the module doc.
    """
    entries = tuple(f for f in functions if f is not None)
    memo_key = entries if not any(_closure(f) for f in entries) else None
    if memo_key is not None and memo_key in _RESULTS:
        result, files = _RESULTS[memo_key]
        if all(_signature(path) == signature for path, signature in files.items()):
            return dict(result)
    walk = _Walk(entries)
    for entry in entries:
        walk.entry(entry)
    for module in walk.modules.values():
        if module is not None:
            module.save()
    result = dict(sorted(walk.result.items()))
    if memo_key is not None:
        _RESULTS[memo_key] = (result, walk.files)
    return dict(result)


_RESULTS: dict[tuple[Any, ...], tuple[dict[str, str], dict[str, tuple[int, int] | None]]] = {}


def module_imports(name: str) -> list[str] | None:
    """The top-level packages module ``name``'s source imports anywhere (relative imports
    left out), from the analysis kept beside its ``.pyc``; None when it has no source."""
    path = _source_path(name)
    signature = _signature(path) if path is not None else None
    if path is None or signature is None:
        return None
    module = _module(name, path, signature)
    if module is None:
        return None
    if module.imports is None:
        module.imported()
        module.save()
    return module.imports


# --------------------------------------------------------------------------------------
# What one definition uses, from its AST


class Ref(NamedTuple):
    """A name used by a definition: ``chain`` (``("geometry", "gradients")``) looked up
    in the definition's module (``module`` None) or in ``module`` (an import)."""

    module: str | None
    chain: tuple[str, ...]


_COMPREHENSIONS = (ast.ListComp, ast.SetComp, ast.DictComp, ast.GeneratorExp)


class _Scope:
    """The names one scope binds and the chains it loads; nested scopes are set aside."""

    __slots__ = ("package", "bound", "declared_global", "imports", "loads", "children")

    def __init__(self, package: str) -> None:
        self.package = package
        self.bound: set[str] = set()
        self.declared_global: set[str] = set()
        self.imports: dict[str, Ref] = {}
        self.loads: list[tuple[str, ...]] = []
        self.children: list[ast.AST] = []

    def scan(self, *nodes: ast.AST | None) -> None:
        """Collect what ``nodes`` bind and load (a stack, not ast.NodeVisitor: 2x faster)."""
        stack = [n for n in nodes if n is not None]
        while stack:
            node = stack.pop()
            kind = type(node)
            if kind is ast.Name:
                if type(node.ctx) is ast.Load:  # type: ignore[attr-defined]
                    self.loads.append((node.id,))  # type: ignore[attr-defined]
                else:
                    self.bound.add(node.id)  # type: ignore[attr-defined]
            elif kind is ast.Constant:
                continue
            elif kind is ast.Attribute:
                chain = _chain(node)  # type: ignore[arg-type]
                if chain is None:
                    stack.append(node.value)  # type: ignore[attr-defined]
                else:
                    self.loads.append(chain)
            elif kind in _FUNCTIONS or kind is ast.Lambda:
                # decorators, defaults and annotations are evaluated here; the body later
                args = node.args  # type: ignore[attr-defined]
                if kind is not ast.Lambda:
                    self.bound.add(node.name)  # type: ignore[attr-defined]
                    stack += node.decorator_list  # type: ignore[attr-defined]
                    if node.returns is not None:  # type: ignore[attr-defined]
                        stack.append(node.returns)  # type: ignore[attr-defined]
                stack += [d for d in (*args.defaults, *args.kw_defaults) if d is not None]
                stack += [a.annotation for a in _arguments(args) if a.annotation is not None]
                self.children.append(node)
            elif kind is ast.ClassDef:
                self.bound.add(node.name)  # type: ignore[attr-defined]
                stack += node.decorator_list + node.bases  # type: ignore[attr-defined]
                stack += [k.value for k in node.keywords]  # type: ignore[attr-defined]
                self.children.append(node)
            elif kind in _COMPREHENSIONS:
                stack.append(node.generators[0].iter)  # type: ignore[attr-defined]
                self.children.append(node)
            elif kind is ast.Import:
                for alias in node.names:  # type: ignore[attr-defined]
                    if alias.asname:
                        self._bind_import(alias.asname, Ref(alias.name, ()))
                    else:
                        top = alias.name.partition(".")[0]
                        self._bind_import(top, Ref(top, ()))
            elif kind is ast.ImportFrom:
                base = _absolute(node, self.package)  # type: ignore[arg-type]
                for alias in node.names:  # type: ignore[attr-defined]
                    if alias.name != "*":
                        self._bind_import(alias.asname or alias.name, Ref(base, (alias.name,)))
            elif kind is ast.Global:
                self.declared_global.update(node.names)  # type: ignore[attr-defined]
            else:
                name = getattr(node, "rest" if kind is ast.MatchMapping else "name", None)
                if isinstance(name, str):  # except … as name, match captures
                    self.bound.add(name)
                for field_name in node._fields:
                    value = getattr(node, field_name, None)
                    if type(value) is list:
                        stack += [v for v in value if isinstance(v, ast.AST)]
                    elif isinstance(value, ast.AST) and field_name != "ctx":
                        stack.append(value)

    def _bind_import(self, name: str, ref: Ref) -> None:
        self.bound.add(name)
        self.imports[name] = ref


_FUNCTIONS = (ast.FunctionDef, ast.AsyncFunctionDef)


def _arguments(args: ast.arguments) -> list[ast.arg]:
    every = [*args.posonlyargs, *args.args, *args.kwonlyargs, args.vararg, args.kwarg]
    return [a for a in every if a is not None]


def _chain(node: ast.Attribute) -> tuple[str, ...] | None:
    """``("a", "b", "c")`` for ``a.b.c``; None when the chain does not start at a name."""
    attributes: list[str] = []
    current: ast.expr = node
    while isinstance(current, ast.Attribute):
        attributes.append(current.attr)
        current = current.value
    if not isinstance(current, ast.Name):
        return None
    return (current.id, *reversed(attributes))


def _absolute(node: ast.ImportFrom, package: str) -> str:
    if not node.level:
        return node.module or ""
    parts = package.split(".") if package else []
    if node.level > 1:
        parts = parts[: len(parts) - node.level + 1]
    return ".".join(parts + ([node.module] if node.module else []))


def references(node: ast.AST, package: str) -> list[Ref]:
    """What a top-level statement (a def, a class, an assignment) uses, in order."""
    top = _Scope(package)
    top.scan(node)
    found = [Ref(None, chain) for chain in top.loads]  # module scope: every load is global
    for child in top.children:
        found += _child_references(child, {}, package)
    return list(dict.fromkeys(found))


def _child_references(node: ast.AST, enclosing: dict[str, Ref | None], package: str) -> list[Ref]:
    """The names a nested scope uses that none of its scopes bind (plus its imports)."""
    scope = _Scope(package)
    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
        scope.bound.update(a.arg for a in _arguments(node.args))
        scope.scan(*(node.body if isinstance(node.body, list) else [node.body]))
    elif isinstance(node, ast.ClassDef):
        scope.scan(*node.body)
    elif isinstance(node, _COMPREHENSIONS):
        for i, generator in enumerate(node.generators):
            scope.scan(generator.target, *generator.ifs, generator.iter if i else None)
        parts = [node.key, node.value] if isinstance(node, ast.DictComp) else [node.elt]
        scope.scan(*parts)
    local = {name: scope.imports.get(name) for name in scope.bound - scope.declared_global}
    visible = {**enclosing, **local}
    found = []
    for chain in scope.loads:
        name = chain[0]
        if name in scope.declared_global or name not in visible:
            found.append(Ref(None, chain))
        elif (target := visible[name]) is not None:  # a name bound by an import
            found.append(Ref(target.module, target.chain + chain[1:]))
    # Methods do not see the names of their class body; nested functions see ours.
    inner = enclosing if isinstance(node, ast.ClassDef) else visible
    for child in scope.children:
        found += _child_references(child, inner, package)
    return found


# --------------------------------------------------------------------------------------
# Modules: one analysis per version of a file, kept beside its .pyc


MEMO_FORMAT = 2
"""Version of the analyses kept in ``__pycache__`` (``*.ebdt-code.json``)."""


class _Binding(NamedTuple):
    kind: str  # "code" (def, class, assignment), "module" (import m), "from" (from m import a)
    unit: str = ""  # "code": the id of the statement
    module: str = ""
    attr: str = ""


class _Unit(NamedTuple):
    digest: str
    refs: list[Ref]


class _Module:
    """A version of a module's source: its top-level bindings, and the digest and uses of
    each statement asked for, by statement id (``line:column``).

    Kept beside the module's ``.pyc`` as ``__pycache__/NAME.TAG.ebdt-code.json`` (under
    ``python -B`` / ``$PYTHONDONTWRITEBYTECODE``: in ``memo_folder``), bound to the xxh3 of
    the source bytes, so that a fresh process parses only the files edited since.
    """

    def __init__(self, name: str, path: str, source: str, package: str) -> None:
        self.name, self.path, self.source, self.package = name, path, source, package
        self.is_package = os.path.basename(path) == "__init__.py"
        self.bindings: dict[str, list[_Binding]] = {}
        self.stars: list[str] = []
        self.units: dict[str, _Unit] = {}
        self.found: dict[str, str | None] = {}  # "qualname@first line" -> statement id
        self.imports: list[str] | None = None  # top-level packages imported, anywhere
        self.dirty = False
        self._tree: ast.Module | None = None
        self._nodes: dict[str, ast.AST] = {}

    @classmethod
    def parse(cls, name: str, path: str, data: bytes, package: str) -> _Module | None:
        module = cls(name, path, digest(data), package)
        try:
            module._set_tree(ast.parse(data, filename=path))
        except (SyntaxError, ValueError):
            return None
        for statement in module.tree().body:
            _bind(module, statement, statement)
        module.dirty = True
        return module

    def _set_tree(self, tree: ast.Module) -> None:
        self._tree = tree
        self._nodes = {_id(s): s for s in _statements(tree.body)}
        self._nodes[_WHOLE] = tree

    def tree(self) -> ast.Module:
        """The syntax tree (parsed again for a module read from its memo)."""
        if self._tree is None:
            with open(self.path, "rb") as handle:
                data = handle.read()
            if digest(data) != self.source:  # edited during this computation: keep nothing
                self.source = ""
            self._set_tree(ast.parse(data, filename=self.path))
        return self._tree  # type: ignore[return-value]

    def unit(self, statement: str) -> _Unit:
        """Digest and uses of a statement (``_WHOLE``: the whole module)."""
        if statement not in self.units:
            self.tree()
            node = self._nodes[statement]
            self.units[statement] = _Unit(_dump_digest(node), references(node, self.package))
            self.dirty = True
        return self.units[statement]

    def imported(self) -> list[str]:
        """The top-level packages the module imports anywhere (in functions too), sorted;
        relative imports left out."""
        if self.imports is None:
            found: set[str] = set()
            for node in ast.walk(self.tree()):
                if isinstance(node, ast.Import):
                    found.update(alias.name.split(".")[0] for alias in node.names)
                elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                    found.add(node.module.split(".")[0])
            self.imports = sorted(found)
            self.dirty = True
        return self.imports

    def find(self, qualname: str, first_line: int | None) -> str | None:
        """The id of the def or class of ``qualname`` (``f``, ``C.m``, ``f.<locals>.g``)."""
        memo_key = f"{qualname}@{first_line}"
        if memo_key not in self.found:
            self.found[memo_key] = _find(self.tree(), qualname, first_line)
            self.dirty = True
        return self.found[memo_key]

    # The memo file ----------------------------------------------------------------------

    @classmethod
    def load(cls, name: str, path: str, source: str, package: str) -> _Module | None:
        memo = _memo_path(path)
        try:
            data = load_json(Path(memo), max_depth=32)  # type: ignore[arg-type]  # (None: TypeError)
            if (data["format"], data["module"], data["source"], data["package"]) != (
                MEMO_FORMAT,
                name,
                source,
                package,
            ):
                return None
            module = cls(name, path, source, package)
            module.bindings = {n: [_Binding(*b) for b in bs] for n, bs in data["bindings"].items()}
            module.stars = data["stars"]
            module.found = data["found"]
            module.imports = data["imports"]
            module.units = {
                s: _Unit(d, [Ref(m, tuple(c)) for m, c in refs])
                for s, (d, refs) in data["units"].items()
            }
        except (OSError, TypeError, ValueError, KeyError):
            return None
        return module

    def save(self) -> None:
        """Write the memo if something new was computed (silently skipped if impossible)."""
        memo = _memo_path(self.path)
        if not self.dirty or not self.source or memo is None:
            return
        data = {
            "format": MEMO_FORMAT,
            "module": self.name,
            "source": self.source,
            "package": self.package,
            "bindings": {n: [list(b) for b in bs] for n, bs in self.bindings.items()},
            "stars": self.stars,
            "found": self.found,
            "imports": self.imports,
            "units": {s: [u.digest, [list(r) for r in u.refs]] for s, u in self.units.items()},
        }
        try:
            os.makedirs(os.path.dirname(memo), exist_ok=True)
            descriptor, temporary = tempfile.mkstemp(dir=os.path.dirname(memo), suffix=".tmp")
            try:
                with os.fdopen(descriptor, "w") as handle:
                    handle.write(json.dumps(data, separators=(",", ":")))  # (C encoder)
                os.replace(temporary, memo)
            except BaseException:
                with contextlib.suppress(OSError):
                    os.unlink(temporary)
                raise
        except OSError:
            return
        self.dirty = False


_WHOLE = "module"


def _id(node: ast.AST) -> str:
    return f"{node.lineno}:{node.col_offset}"  # type: ignore[attr-defined]


def memo_folder() -> str:
    """Where the analyses go when Python writes no bytecode beside the sources:
    ``$EBDT_CODE_CACHE``, else ``$XDG_CACHE_HOME/ebdt/code`` (default ``~/.cache``)."""
    if os.environ.get("EBDT_CODE_CACHE"):
        return os.environ["EBDT_CODE_CACHE"]
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(root, "ebdt", "code")


def _memo_path(path: str) -> str | None:
    """The analysis file of the module at ``path``: beside its ``.pyc``, or (no bytecode
    written) in ``memo_folder`` under its name and the hash of its absolute path."""
    try:
        compiled = importlib.util.cache_from_source(path)
    except (NotImplementedError, ValueError):
        return None
    if not sys.dont_write_bytecode:
        return os.path.splitext(compiled)[0] + ".ebdt-code.json"
    where = digest(os.path.abspath(path).encode())[:16]
    name = os.path.splitext(os.path.basename(compiled))[0]  # NAME.TAG
    return os.path.join(memo_folder(), f"{name}.{where}.ebdt-code.json")


def _find(tree: ast.Module, qualname: str, first_line: int | None) -> str | None:
    parts = [p for p in qualname.split(".") if p != "<locals>"]
    candidates: list[ast.AST] = [tree]
    for part in parts:
        candidates = [
            d
            for parent in candidates
            for d in _definitions(parent.body)  # type: ignore[attr-defined]
            if d.name == part  # type: ignore[attr-defined]
        ]
    if not candidates:
        return None
    for candidate in candidates:  # the one whose code object starts at its first line
        if first_line is not None and _first_line(candidate) == first_line:
            return _id(candidate)
    return _id(candidates[-1])  # the one that binds the name last


def _first_line(node: ast.AST) -> int:
    decorators = getattr(node, "decorator_list", [])
    return min([node.lineno, *(d.lineno for d in decorators)])  # type: ignore[attr-defined]


_DEFINITIONS = (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)
_BLOCKS = ("body", "orelse", "handlers", "finalbody", "cases")


def _definitions(body: list[ast.stmt]) -> Iterator[ast.AST]:
    """The defs and classes of a body, also inside its if/try/with/for blocks."""
    for statement in body:
        if isinstance(statement, _DEFINITIONS):
            yield statement
        else:
            for block in _BLOCKS:
                for inner in getattr(statement, block, []):
                    if isinstance(inner, ast.stmt):
                        yield from _definitions([inner])
                    else:  # an except handler or a match case
                        yield from _definitions(inner.body)


def _statements(body: list[ast.stmt]) -> Iterator[ast.stmt]:
    """Every statement of a body, nested ones included (not the expressions: fast)."""
    for statement in body:
        yield statement
        for block in _BLOCKS:
            for inner in getattr(statement, block, []):
                if isinstance(inner, ast.stmt):
                    yield from _statements([inner])
                else:  # an except handler or a match case
                    yield from _statements(inner.body)


def _bind(module: _Module, statement: ast.stmt, top: ast.stmt) -> None:
    """Record the top-level names ``statement`` (part of top-level ``top``) binds."""
    add = module.bindings.setdefault
    if isinstance(statement, _DEFINITIONS):
        add(statement.name, []).append(_Binding("code", _id(statement)))
    elif isinstance(statement, ast.Import):
        for alias in statement.names:
            if alias.asname:
                add(alias.asname, []).append(_Binding("module", module=alias.name))
            else:
                top_name = alias.name.partition(".")[0]
                add(top_name, []).append(_Binding("module", module=top_name))
    elif isinstance(statement, ast.ImportFrom):
        base = _absolute(statement, module.package)
        for alias in statement.names:
            if alias.name == "*":
                module.stars.append(base)
            else:
                binding = _Binding("from", module=base, attr=alias.name)
                add(alias.asname or alias.name, []).append(binding)
    else:
        for block in _BLOCKS:
            for inner in getattr(statement, block, []):
                if isinstance(inner, ast.stmt):
                    _bind(module, inner, top)
                else:
                    for nested in inner.body:
                        _bind(module, nested, top)
        # Names bound by the statement itself (targets, `for x`, `with … as x`), not by
        # the statements of its blocks (handled above) nor inside nested scopes.
        scope = _Scope(module.package)
        scope.scan(*_shallow(statement))
        for name in sorted(scope.bound - set(scope.imports)):
            bindings = add(name, [])
            if not any(b.unit == _id(top) for b in bindings):
                bindings.append(_Binding("code", _id(top)))


def _shallow(statement: ast.stmt) -> list[ast.AST]:
    """The parts of a statement outside its blocks of statements."""
    parts = []
    for name, value in ast.iter_fields(statement):
        if name in _BLOCKS:
            continue
        parts += value if isinstance(value, list) else [value]
    return [p for p in parts if isinstance(p, ast.AST)]


def _is_string_statement(statement: Any) -> bool:
    return (
        isinstance(statement, ast.Expr)
        and isinstance(statement.value, ast.Constant)
        and isinstance(statement.value.value, str)
    )


def _dump_digest(node: ast.AST) -> str:
    """Hash of a syntax tree without positions and without its string statements."""
    out: list[str] = []
    _dump(node, out)
    return digest("\x00".join(out))


def _dump(node: ast.AST, out: list[str]) -> None:
    # ast.dump(node, annotate_fields=False), minus docstrings, about twice as fast
    out.append(type(node).__name__)
    for name in node._fields:
        value = getattr(node, name, None)
        if isinstance(value, list):
            out.append("[")
            for item in value:
                if not isinstance(item, ast.AST):
                    out.append(repr(item))
                elif name not in _BLOCKS or not _is_string_statement(item):
                    _dump(item, out)
            out.append("]")
        elif isinstance(value, ast.AST):
            _dump(value, out)
        else:
            out.append(repr(value))


_MODULES: dict[str, tuple[tuple[int, int], _Module]] = {}
"""In-process memo: path -> (mtime, size) of the version analysed, its analysis."""


def _signature(path: str) -> tuple[int, int] | None:
    try:
        stat = os.stat(path)
    except OSError:
        return None
    return stat.st_mtime_ns, stat.st_size


def _module(name: str, path: str, signature: tuple[int, int]) -> _Module | None:
    """The analysis of module ``name`` at ``path``: in memory, in its memo, or parsed."""
    memo = _MODULES.get(path)
    if memo is not None and memo[0] == signature and memo[1].name == name:
        return memo[1]
    try:
        with open(path, "rb") as handle:
            data = handle.read()
    except OSError:
        return None
    package = getattr(sys.modules.get(name), "__package__", None)
    if not isinstance(package, str):
        is_package = os.path.basename(path) == "__init__.py"
        package = name if is_package else name.rpartition(".")[0]
    module = _Module.load(name, path, digest(data), package)
    if module is None:
        module = _Module.parse(name, path, data, package)
    if module is not None:
        _MODULES[path] = (signature, module)
    return module


# --------------------------------------------------------------------------------------
# Following the uses from the entry points


def _closure(function: Any) -> dict[str, Any]:
    function = _unwrap(function)
    cells = getattr(function, "__closure__", None)
    if not cells:
        return {}
    names = function.__code__.co_freevars
    values = {}
    for name, cell in zip(names, cells, strict=False):
        try:
            values[name] = cell.cell_contents
        except ValueError:  # an empty cell
            continue
    return values


def _unwrap(value: Any) -> Any:
    for _ in range(100):
        if isinstance(value, partial):
            value = value.func
        elif isinstance(value, (staticmethod, classmethod, types.MethodType)):
            value = value.__func__
        elif hasattr(value, "__wrapped__") and not isinstance(value, type):
            value = value.__wrapped__
        else:
            break
    return value


_SIMPLE = (type(None), bool, int, float, complex, str, bytes)


def _simple(value: Any) -> bool:
    if isinstance(value, _SIMPLE):
        return True
    if isinstance(value, (tuple, list, frozenset, set)):
        return all(_simple(v) for v in value)
    if isinstance(value, dict):
        return all(_simple(k) and _simple(v) for k, v in value.items())
    return False


def _value_digest(value: Any) -> str:
    if isinstance(value, (complex, bytes)):
        return digest(repr(value))
    try:
        return digest(canonical(value))
    except (TypeError, ValueError):
        return digest(repr(value))


def _code_digest(code: types.CodeType) -> str:
    """A code object without its positions (file, line table): bytecode, names, constants."""
    consts = tuple(_code_digest(c) if isinstance(c, types.CodeType) else c for c in code.co_consts)
    parts = (code.co_code, code.co_names, code.co_varnames, code.co_freevars, consts)
    try:
        return digest(marshal.dumps(parts))
    except ValueError:
        return digest(repr(parts))


class _Walk:
    """One computation of ``code_digests``: the entries found, the files read."""

    def __init__(self, entries: Iterable[Any]) -> None:
        self.roots = {NAMESPACE}
        for entry in entries:
            module = getattr(_unwrap(entry), "__module__", None)
            if isinstance(module, str):
                self.roots.add(module.partition(".")[0])
                if module == "__main__":  # python -m package.module
                    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
                    if spec is not None and spec.name:
                        self.roots.add(spec.name.partition(".")[0])
        self.result: dict[str, str] = {}
        self.files: dict[str, tuple[int, int] | None] = {}
        self.done: set[Any] = set()
        self.modules: dict[str, _Module | None] = {}
        self._exists: dict[str, bool] = {}

    # Modules --------------------------------------------------------------------------

    def followed(self, module: str) -> bool:
        top = module.partition(".")[0]
        framework = module == FRAMEWORK or module.startswith(FRAMEWORK + ".")
        return top in self.roots and not framework

    def module(self, name: str) -> _Module | None:
        """The analysed source of module ``name`` (None: no source)."""
        if name not in self.modules:
            path = _source_path(name)
            parsed = None
            if path is not None:
                signature = _signature(path)
                self.files[path] = signature
                if signature is not None:
                    parsed = _module(name, path, signature)
            self.modules[name] = parsed
            self._exists[name] = parsed is not None or self._exists.get(name, False)
        return self.modules[name]

    def exists(self, name: str) -> bool:
        """Whether module ``name`` can be imported (a file, a namespace package)."""
        if name not in self._exists:
            found = name in sys.modules
            if not found:
                try:
                    found = importlib.util.find_spec(name) is not None
                except (ImportError, ValueError, AttributeError):
                    found = False
            self._exists[name] = found
        return self._exists[name]

    # Entries --------------------------------------------------------------------------

    def entry(self, function: Any) -> None:
        """A node's function or setup: always hashed, whatever its module."""
        target = _unwrap(function)
        module = getattr(target, "__module__", None)
        qualname = getattr(target, "__qualname__", None)
        if not isinstance(module, str) or not isinstance(qualname, str):  # a callable object
            target = type(target)
            module, qualname = target.__module__, target.__qualname__
        self.definition(target, module, qualname)

    def definition(self, target: Any, module: str, qualname: str) -> None:
        """A function or class object: its def (or a fallback) and what it uses."""
        name = f"{module}.{qualname}"
        if name in self.done:
            return
        self.done.add(name)
        code = getattr(target, "__code__", None)
        first_line = code.co_firstlineno if isinstance(code, types.CodeType) else None
        parsed = self.module(module)
        namespace = getattr(target, "__globals__", None)
        closure = _closure(target)
        statement = parsed.find(qualname, first_line) if parsed is not None else None
        if parsed is not None and statement is not None:
            unit = parsed.unit(statement)
            self.result[name] = unit.digest
            self.follow(module, unit.refs, namespace, closure, name)
            return
        source = _live_source(target)
        if source is not None:  # e.g. defined in a notebook cell (linecache)
            package = parsed.package if parsed is not None else module.rpartition(".")[0]
            self.result[name] = _dump_digest(source)
            self.follow(module, references(source, package), namespace, closure, name)
        elif parsed is not None:  # made by exec, a lambda: the whole module stands for it
            self.whole(module)
        elif isinstance(code, types.CodeType):  # no source at all (python -c)
            self.result[name] = _code_digest(code)
        else:
            self.result[name] = ""

    def whole(self, module: str) -> None:
        """A module used as a whole (or standing for a function without source)."""
        if ("module", module) in self.done:
            return
        self.done.add(("module", module))
        parsed = self.module(module)
        if parsed is None:
            return
        unit = parsed.unit(_WHOLE)
        self.result[module] = unit.digest
        self.follow(module, unit.refs, None, {}, module)

    def top(self, module: str, name: str, rest: tuple[str, ...]) -> bool:
        """Top-level name ``name`` of ``module`` (then ``rest``); False if not bound."""
        parsed = self.module(module)
        bindings = parsed.bindings.get(name, []) if parsed is not None else []
        code = [b.unit for b in bindings if b.kind == "code"]
        key = f"{module}.{name}"
        if code and key not in self.done:
            self.done.add(key)
            units = [parsed.unit(n) for n in code]  # type: ignore[union-attr]
            self.result[key] = (
                units[0].digest if len(units) == 1 else digest("".join(u.digest for u in units))
            )
            for unit in units:
                self.follow(module, unit.refs, None, {}, key)
        for binding in bindings:
            if binding.kind == "module":
                self.chain(binding.module, rest)
            elif binding.kind == "from":
                self.chain(binding.module, (binding.attr, *rest))
        return bool(bindings)

    # Names ----------------------------------------------------------------------------

    def follow(
        self,
        module: str,
        refs: Iterable[Ref],
        namespace: dict[str, Any] | None,
        closure: dict[str, Any],
        owner: str,
    ) -> None:
        """Resolve the uses of a definition of ``module`` (``owner`` names it)."""
        for ref in refs:
            if ref.module is not None:
                self.chain(ref.module, ref.chain)
            elif ref.chain[0] in closure:
                self.live(closure[ref.chain[0]], f"{owner}.{ref.chain[0]}", ref.chain[1:])
            else:
                self.name(module, ref.chain, namespace)

    def name(self, module: str, chain: tuple[str, ...], namespace: dict[str, Any] | None) -> None:
        """``chain`` looked up in the global scope of ``module``."""
        first, rest = chain[0], chain[1:]
        if self.top(module, first, rest):
            return
        parsed = self.module(module)
        is_package = parsed.is_package if parsed is not None else self.exists(module)
        if is_package and self.exists(f"{module}.{first}"):  # a submodule
            self.chain(f"{module}.{first}", rest)
            return
        for star in parsed.stars if parsed is not None else []:
            if self.followed(star) and self.defines(star, first):
                self.name(star, chain, None)
                return
        if first.startswith("__") and first.endswith("__"):
            return  # __file__, __name__ and the like
        if namespace is None:
            namespace = getattr(sys.modules.get(module), "__dict__", None)
        value = namespace.get(first, _MISSING) if namespace is not None else _MISSING
        if value is not _MISSING:  # bound at run time: a builtin is not in the namespace
            self.live(value, f"{module}.{first}", rest, owner_module=module)

    def defines(self, module: str, name: str) -> bool:
        parsed = self.module(module)
        return parsed is not None and name in parsed.bindings

    def chain(self, module: str, chain: tuple[str, ...]) -> None:
        """Module ``module``, then the attributes ``chain`` of it."""
        if not self.followed(module):
            return
        if not chain:
            self.whole(module)
        else:
            self.name(module, chain, None)

    def live(
        self, value: Any, name: str, rest: tuple[str, ...], owner_module: str | None = None
    ) -> None:
        """A run-time value (a closure cell, a name the source does not bind)."""
        if isinstance(value, types.ModuleType):
            self.chain(value.__name__, rest)
            return
        target = _unwrap(value)
        if isinstance(target, (types.FunctionType, type)):
            module = getattr(target, "__module__", None)
            if isinstance(module, str) and self.followed(module):
                self.definition(target, module, target.__qualname__)
        elif _simple(value):
            self.result[name] = _value_digest(value)
        elif owner_module is not None and self.followed(owner_module):
            self.whole(owner_module)  # some object made at run time: its module stands


def _source_path(name: str) -> str | None:
    module = sys.modules.get(name)
    origin = getattr(module, "__file__", None) if module is not None else None
    if origin is None and module is None:
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError, AttributeError):
            return None
        origin = spec.origin if spec is not None else None
    if not isinstance(origin, str) or not origin.endswith(".py"):
        return None
    return os.path.abspath(origin)


def _live_source(target: Any) -> ast.AST | None:
    """The def of a function or class whose module file does not hold it (linecache)."""
    try:
        source = inspect.getsource(target)
    except (OSError, TypeError):
        return None
    try:
        tree = ast.parse(textwrap.dedent(source))
    except SyntaxError:
        return None
    nodes = [n for n in tree.body if isinstance(n, _DEFINITIONS)]
    return nodes[0] if nodes else None
