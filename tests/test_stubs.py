"""The hand-written stubs python/uvs/_core/__init__.pyi and python/uvs/_core/testing.pyi must
describe exactly what the extension exports: the same names, and for every function and method
the same parameters (names, order, kinds and defaults, from PyO3's ``__text_signature__``), the
same properties, and a type on every parameter and result."""

from __future__ import annotations

import ast
import importlib
import sys
from pathlib import Path

import pytest

import uvs._core as core

STUBS = Path(__file__).resolve().parents[1] / "python" / "uvs" / "_core"
MODULES = {"__init__.pyi": core, "testing.pyi": core.testing}


def _stub(name):
    return ast.parse((STUBS / name).read_text())


def _params(args: ast.arguments, drop_first: bool):
    """[(name, kind, default)] of a parameter list; defaults as literal values."""
    pos = [(a, "positional-only") for a in args.posonlyargs] + [
        (a, "positional-or-keyword") for a in args.args
    ]
    defaults = [None] * (len(pos) - len(args.defaults)) + list(args.defaults)
    out = [
        (a.arg, kind, "<required>" if d is None else ast.literal_eval(d))
        for (a, kind), d in zip(pos, defaults, strict=True)
    ]
    if args.vararg is not None:
        out.append((args.vararg.arg, "var-positional", "<required>"))
    for a, d in zip(args.kwonlyargs, args.kw_defaults, strict=True):
        out.append((a.arg, "keyword-only", "<required>" if d is None else ast.literal_eval(d)))
    if args.kwarg is not None:
        out.append((args.kwarg.arg, "var-keyword", "<required>"))
    return out[1:] if drop_first else out


def _native_params(obj, bound: bool):
    """The parameters of PyO3's ``__text_signature__`` (``"($self, t, q, frame=None)"``; a
    class's, its constructor's, has no ``$self``); ``bound``: a method (``$self`` first)."""
    sig = getattr(obj, "__text_signature__", None)
    assert sig, f"{obj!r} has no __text_signature__"
    fn = ast.parse(f"def f{sig.replace('$self', 'self')}: pass").body[0]
    first = fn.args.posonlyargs + fn.args.args
    assert (bool(first) and first[0].arg == "self") == bound, f"{obj!r}: {sig}"
    return _params(fn.args, drop_first=bound)


def _is_property(fn: ast.FunctionDef):
    return any(getattr(d, "id", None) == "property" for d in fn.decorator_list)


def _is_static(fn: ast.FunctionDef):
    return any(getattr(d, "id", None) == "staticmethod" for d in fn.decorator_list)


def _stub_module_names(tree):
    names = {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names[node.name] = node
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names[node.target.id] = node
        elif isinstance(node, ast.ImportFrom) and node.module == "uvs._core":
            # `from uvs._core import testing as testing`: the re-exported submodule
            names.update({a.asname: node for a in node.names if a.asname == a.name})
    return names


@pytest.mark.parametrize("stub", sorted(MODULES))
def test_stub_names_match_the_extension(stub):
    module = MODULES[stub]
    exported = {n for n in dir(module) if not n.startswith("_")}
    if module is core:
        exported.add("__version__")
    assert set(_stub_module_names(_stub(stub))) == exported


@pytest.mark.parametrize("stub", sorted(MODULES))
def test_stub_signatures_match_the_extension(stub):
    """Functions, classes and their members: the same kind (function, class, property, method,
    static method, constructor) and the same parameters as the extension."""
    module = MODULES[stub]
    mismatches = []
    checked = 0

    def compare(label, native_obj, fn, bound, drop_self):
        nonlocal checked
        checked += 1
        native = _native_params(native_obj, bound)
        ours = _params(fn.args, drop_self)
        if native != ours:
            mismatches.append(f"{label}:\n  extension {native}\n  stub      {ours}")

    for name, node in _stub_module_names(_stub(stub)).items():
        obj = getattr(module, name)
        if isinstance(node, ast.FunctionDef):
            assert callable(obj) and not isinstance(obj, type), name
            compare(name, obj, node, bound=False, drop_self=False)
        elif isinstance(node, ast.ClassDef):
            assert isinstance(obj, type), name
            if issubclass(obj, BaseException):
                assert [b.id for b in node.bases] == [obj.__base__.__name__], name
                continue
            members = {n: v for n, v in vars(obj).items() if not n.startswith("_")}
            stub_members = {}
            for item in node.body:
                if not isinstance(item, ast.FunctionDef):
                    continue
                if item.name == "__init__":
                    compare(f"{name}()", obj, item, bound=False, drop_self=True)
                    continue
                stub_members[item.name] = item
            has_init = any(
                isinstance(i, ast.FunctionDef) and i.name == "__init__" for i in node.body
            )
            native_init = getattr(obj, "__text_signature__", None) is not None
            if has_init != native_init:
                mismatches.append(f"{name}: constructor in stub {has_init}, native {native_init}")
            if set(stub_members) != set(members):
                mismatches.append(
                    f"{name}: members stub-only {sorted(set(stub_members) - set(members))}, "
                    f"extension-only {sorted(set(members) - set(stub_members))}"
                )
            for m, item in stub_members.items():
                if m not in members:
                    continue
                raw = members[m]
                if _is_property(item):
                    if type(raw).__name__ != "getset_descriptor":
                        mismatches.append(f"{name}.{m}: a property in the stub only")
                    continue
                if type(raw).__name__ == "getset_descriptor":
                    mismatches.append(f"{name}.{m}: a property in the extension only")
                    continue
                static = isinstance(raw, staticmethod) or type(raw).__name__ in (
                    "builtin_function_or_method",
                    "staticmethod",
                )
                if static != _is_static(item):
                    mismatches.append(f"{name}.{m}: staticmethod stub {_is_static(item)}")
                    continue
                compare(
                    f"{name}.{m}", getattr(obj, m), item, bound=not static, drop_self=not static
                )
        else:
            assert not callable(obj) or name == "testing", name
    assert not mismatches, "\n".join(mismatches)
    assert checked >= (80 if module is core else 3), checked


@pytest.mark.parametrize("stub", sorted(MODULES))
def test_stub_is_fully_typed(stub):
    """Every parameter (but self/cls) and every result has a type, and none is `object`, `Any`
    or a bare container."""
    untyped = []
    loose = {"object", "Any", "dict", "list", "tuple"}
    for node in ast.walk(_stub(stub)):
        if not isinstance(node, ast.FunctionDef):
            continue
        a = node.args
        for p in a.posonlyargs + a.args + a.kwonlyargs:
            if p.arg in ("self", "cls"):
                continue
            if p.annotation is None or ast.unparse(p.annotation) in loose:
                untyped.append(f"{node.name}({p.arg})")
        if node.returns is None or ast.unparse(node.returns) in loose:
            untyped.append(f"{node.name} -> ")
    assert not untyped, untyped


def test_the_testing_submodule_is_a_real_submodule():
    assert core.testing.__name__ == "uvs._core.testing"
    assert sys.modules["uvs._core.testing"] is core.testing
    assert importlib.import_module("uvs._core.testing") is core.testing
    from uvs._core import testing

    assert testing is core.testing
    # kernels for the tests only are not in the public namespace
    assert not hasattr(core, "sim_plant_rollout")
