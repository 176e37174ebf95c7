"""The hand-written stub must list every public name and method of the native module."""
import ast
import inspect
import pathlib

import ganpso_rs._core as core

STUB = pathlib.Path(__file__).resolve().parents[2] / "python" / "ganpso_rs" / "_core.pyi"


def stub_names():
    tree = ast.parse(STUB.read_text())
    top, members = set(), {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            top.add(node.name)
        if isinstance(node, ast.ClassDef):
            members[node.name] = {n.name for n in node.body if isinstance(n, ast.FunctionDef)}
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            top.add(node.target.id)
    return top, members


def test_stub_covers_native_module():
    top, members = stub_names()
    public = {n for n in dir(core) if not n.startswith("_")} | {"__version__"}
    assert public - top == set(), f"missing from _core.pyi: {public - top}"
    for name, obj in inspect.getmembers(core, inspect.isclass):
        if name.startswith("_"):
            continue
        native = {m for m in dir(obj) if not m.startswith("_")}
        assert native - members[name] == set(), f"{name}: missing {native - members[name]}"
        assert members[name] - native - {"__init__", "__len__", "__getattr__"} == set(), f"{name}: stale {members[name] - native}"
