"""The type stubs describe the extension module as it is: the same names,
classes with the same public members; every public object is documented."""

import ast
import inspect
from pathlib import Path

import diptych
from diptych import _diptych


def stub_tree():
    path = Path(_diptych.__file__).with_name("_diptych.pyi")
    return ast.parse(path.read_text())


def test_the_stubs_name_every_public_object_of_the_module():
    tree = stub_tree()
    stubbed = {n.name for n in tree.body if isinstance(n, (ast.ClassDef, ast.FunctionDef))}
    public = {n for n in dir(_diptych) if not n.startswith("_")}
    assert public - stubbed == set()
    assert stubbed - public == set()


def test_the_stubs_list_every_public_method_of_each_class():
    tree = stub_tree()
    for node in tree.body:
        if not isinstance(node, ast.ClassDef) or issubclass(getattr(_diptych, node.name), Exception):
            continue
        cls = getattr(_diptych, node.name)
        stubbed = {
            n.name if isinstance(n, ast.FunctionDef) else n.target.id
            for n in node.body
            if isinstance(n, (ast.FunctionDef, ast.AnnAssign))
        }
        public = {n for n in vars(cls) if not n.startswith("_")}
        assert public - stubbed == set(), node.name


def test_every_public_object_has_a_docstring():
    for name in dir(_diptych):
        obj = getattr(_diptych, name)
        if name.startswith("_") or not (inspect.isclass(obj) or callable(obj)):
            continue
        assert obj.__doc__, name
    assert diptych.X(3) == "x3" and diptych.L(2) == "l2"
