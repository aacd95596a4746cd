"""The hand-written stub python/uvs/_core.pyi must name exactly what the extension exports."""

import ast
from pathlib import Path

import uvs._core as core

STUB = Path(__file__).resolve().parents[1] / "python" / "uvs" / "_core.pyi"


def stub_names():
    tree = ast.parse(STUB.read_text())
    names = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return names - {"ArrayLike", "F64Array", "OpticalAxis"}


def test_stub_matches_extension():
    exported = {n for n in dir(core) if not n.startswith("_")} | {"__version__"}
    assert stub_names() == exported


def _stub_signatures():
    """{name: [parameter names]} of every function and method of the stub (self dropped)."""
    tree = ast.parse(STUB.read_text())
    out = {}

    def params(fn):
        a = fn.args
        names = [p.arg for p in a.posonlyargs + a.args + a.kwonlyargs]
        return [n for n in names if n not in ("self", "cls")]

    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            out[node.name] = params(node)
        elif isinstance(node, ast.ClassDef):
            for item in node.body:
                if isinstance(item, ast.FunctionDef):
                    decorators = {getattr(d, "id", None) for d in item.decorator_list}
                    if "property" in decorators:
                        continue
                    out[f"{node.name}.{item.name}"] = params(item)
    return out


def _native_params(obj):
    """Parameter names from PyO3's ``__text_signature__`` (e.g. ``"($self, t, q, frame=None)"``)."""
    sig = getattr(obj, "__text_signature__", None)
    if not sig:
        return None
    inner = sig.strip()[1:-1]
    names = []
    for part in inner.split(","):
        name = part.split("=")[0].split(":")[0].strip().lstrip("*")
        if name and name not in ("/", "$self", "$cls", "$type"):
            names.append(name)
    return names


def test_stub_signatures_match_the_extension():
    """Every function and method the extension exports takes the parameters the stub names, in
    the stub's order (PyO3 records them in __text_signature__)."""
    checked = 0
    mismatches = []
    for name, stub_params in _stub_signatures().items():
        owner, _, attr = name.partition(".")
        obj = getattr(core, owner)
        if attr:
            if attr == "__init__":
                native = _native_params(obj)
            else:
                native = _native_params(getattr(obj, attr))
        else:
            native = _native_params(obj)
        if native is None:
            continue
        checked += 1
        if native != stub_params:
            mismatches.append(f"{name}: extension {native}, stub {stub_params}")
    assert not mismatches, "\n".join(mismatches)
    assert checked > 60, f"only {checked} signatures could be compared"


def test_stub_has_no_untyped_results():
    assert "-> object" not in STUB.read_text()
