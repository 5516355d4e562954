"""The folders are the architecture: imports run one way (core, then study and mount beside each other, then the
modules of the package's root that serve both, then front), no module imports one that imports it back, the docs'
source layout lists every module, and numba's cache stamp covers every source the compiled code is made of."""
import ast
import importlib
import inspect
from pathlib import Path

import numba

import adrc_mj
from adrc_mj.core import jit

ROOT = Path(adrc_mj.__file__).parent  # the package as imported: the source tree, or site-packages after pip install .
REPO = Path(__file__).resolve().parent.parent  # the clone: its docs, its pyproject, its source tree
# each module's layer, by its dotted name's prefix (the longest prefix wins)
LAYERS = {"adrc_mj.core": 0, "adrc_mj.study": 1, "adrc_mj.mount": 1, "adrc_mj.scenarios": 2, "adrc_mj.simulation": 2,
          "adrc_mj.tuning": 2, "adrc_mj.frequency": 2, "adrc_mj.tables": 2, "adrc_mj.compare": 2, "adrc_mj.front": 3,
          "adrc_mj.envs": 3,
          "adrc_mj": 4}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(ROOT.rglob("*.py")) if "__pycache__" not in p.parts}


def layer(name: str) -> tuple[int, str]:
    prefix = max((p for p in LAYERS if name == p or name.startswith(p + ".")), key=len)
    return LAYERS[prefix], prefix


def imports(name: str) -> set[str]:
    """The package's modules that ``name`` imports, at any depth of its code (a function's imports count)."""
    tree = ast.parse(MODULES[name].read_text())
    package = name if MODULES[name].name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            for alias in node.names:
                for candidate in (f"{base}.{alias.name}", base):
                    if candidate in MODULES:
                        found.add(candidate)
                        break
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name in MODULES}
    found.discard(name)
    return {m for m in found if m != "adrc_mj" or name == "adrc_mj"}


GRAPH = {name: imports(name) for name in MODULES}


def test_imports_run_downward_and_study_and_mount_stay_apart():
    upward = [(a, b) for a, deps in GRAPH.items() for b in deps if layer(b)[0] > layer(a)[0]]
    assert upward == []
    across = [(a, b) for a, deps in GRAPH.items() for b in deps
              if {layer(a)[1], layer(b)[1]} == {"adrc_mj.study", "adrc_mj.mount"}]
    assert across == []


def test_no_module_imports_one_that_imports_it_back():
    cycles, state = [], {}

    def visit(node, stack):
        state[node] = "open"
        for dep in sorted(GRAPH[node]):
            if state.get(dep) == "open":
                cycles.append(stack[stack.index(dep):] + [dep])
            elif dep not in state:
                visit(dep, stack + [dep])
        state[node] = "done"
    for name in sorted(GRAPH):
        if name not in state:
            visit(name, [name])
    assert cycles == []


def test_the_command_line_is_imported_by_nothing():
    assert [a for a, deps in GRAPH.items() if "adrc_mj.front.cli" in deps and a != "adrc_mj.__main__"] == []


def test_docs_source_layout_lists_every_module():
    """docs/api.md's tree (a folder's files indented under it) lists every module of the package, and no other."""
    text = (REPO / "docs" / "api.md").read_text()
    tree = text.split("## Source layout", 1)[1].split("```", 2)[1]
    listed, folders = set(), []
    for line in tree.splitlines():
        name = line.strip().split(" ")[0]
        depth = (len(line) - len(line.lstrip())) // 2
        folders = folders[:depth]
        if name.endswith("/"):
            folders.append(name)
        elif name.endswith(".py") and folders and folders[0] == "adrc_mj/":
            listed.add("".join(folders[1:]) + name)
    files = {str(p.relative_to(ROOT)) for p in MODULES.values()
             if p.name != "__init__.py" or p.parent == ROOT} - {"envs/__init__.py"}
    files = {f for f in files if not f.startswith("envs/")}  # the top-level envs/ has its own line
    assert sorted(files - listed) == [] and sorted(listed - files) == []


def _top_level_names() -> dict[str, set[str]]:
    """name -> the package's source files (relative) that assign it at their top level."""
    defined: dict[str, set[str]] = {}
    for name, path in MODULES.items():
        rel = str(path.relative_to(ROOT))
        for node in ast.parse(path.read_text()).body:
            targets = []
            if isinstance(node, ast.Assign):
                targets = [t for target in node.targets for t in ast.walk(target) if isinstance(t, ast.Name)]
            elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                targets = [node]
            for t in targets:
                defined.setdefault(getattr(t, "id", getattr(t, "name", None)), set()).add(rel)
    return defined


def test_the_cache_stamp_covers_every_source_the_compiled_code_reads():
    defined = _top_level_names()
    needed = set()
    for name in MODULES:
        if name == "adrc_mj.__main__":  # it runs the command line
            continue
        module = importlib.import_module(name)
        for obj in vars(module).values():
            if not isinstance(obj, numba.core.registry.CPUDispatcher):
                continue
            func = obj.py_func
            source = Path(inspect.getfile(func))
            if not source.absolute().is_relative_to(ROOT):
                continue
            needed.add(str(source.absolute().relative_to(ROOT)))
            for ref in func.__code__.co_names:  # globals, and attributes read off modules (layout.S_K)
                needed |= defined.get(ref, set())
    assert sorted(needed - set(jit.COMPILED)) == []


def test_the_wheel_installs_every_package():
    """A non-editable install (CI's, a user's ``pip install .``) ships only the packages pyproject lists: a folder
    left out imports from a clone and fails from the wheel."""
    import tomllib
    listed = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    source = REPO / "adrc_mj"  # the clone's tree, not the installed package (which lacks what the list lacks)
    folders = {".".join(p.parent.relative_to(REPO).parts) for p in source.rglob("__init__.py")
               if "__pycache__" not in p.parts}
    assert folders | {"adrc_mj.models", "adrc_mj.envs"} == listed
