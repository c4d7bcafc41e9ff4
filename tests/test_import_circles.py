"""The import-circle check (scripts/import_circles.py) finds a circle it is shown, in Rust and in
Python, leaves a Rust module and its children alone, and finds none in this tree."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "scripts" / "import_circles.py"
spec = importlib.util.spec_from_file_location("import_circles", SCRIPT)
import_circles = importlib.util.module_from_spec(spec)
spec.loader.exec_module(import_circles)


def names(circles):
    return [sorted(p.name for p in circle) for circle in circles]


def test_a_rust_circle_is_found_and_a_module_with_its_children_is_not(tmp_path):
    (tmp_path / "est").mkdir()
    (tmp_path / "a.rs").write_text("use crate::b::Thing;\nfn f() { crate::c::g(); }\n")
    (tmp_path / "b.rs").write_text("use crate::a::{Other, more};\n")
    (tmp_path / "c.rs").write_text("pub fn g() {}\n")
    (tmp_path / "est" / "mod.rs").write_text("pub mod child;\nuse child::X;\nuse crate::c::g;\n")
    (tmp_path / "est" / "child.rs").write_text("use super::Params;\n")
    assert names(import_circles.circles(import_circles.rust_edges(tmp_path))) == [["a.rs", "b.rs"]]


def test_a_python_circle_is_found_at_any_depth(tmp_path):
    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    (package / "__init__.py").write_text("from pkg.one import f\n")
    (package / "one.py").write_text("def f():\n    from .sub import two\n")
    (package / "sub" / "__init__.py").write_text("")
    (package / "sub" / "two.py").write_text("from pkg import one\n")
    (package / "three.py").write_text("import pkg.one\n")
    found = names(import_circles.circles(import_circles.python_edges(package)))
    assert found == [["one.py", "two.py"]]


def test_this_tree_has_no_import_circle():
    rust = names(import_circles.circles(import_circles.rust_edges()))
    python = names(import_circles.circles(import_circles.python_edges()))
    assert rust == [], rust
    assert python == [], python
