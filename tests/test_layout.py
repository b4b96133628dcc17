"""The package layout the README's "How it is built" promises: no import cycle, no private name
imported from another module, commands flat in cosim/ and the jobs in its sub-packages, no package-level
cycle, arrows between layers pointing down, no module over 500 lines, no function over 100 lines, at most
10 modules flat in any package.
Each rule is also run once on a copy of the project with a violation injected, so it can fail."""
import ast
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("auv_model", "fmu_common", "fmu_plant", "fmu_controller", "cosim")


def _module(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _file_imports(path: Path, root: Path = ROOT) -> tuple[str, list[tuple[str, list[str]]]]:
    """(module, [(imported project module, [names imported from it])]) of one file under ``root``."""
    module, found = _module(path, root), []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.module, [a.name for a in node.names]))
        elif isinstance(node, ast.ImportFrom) and node.level:
            base = module.rsplit(".", node.level - (path.name == "__init__.py"))[0]
            found.append((f"{base}.{node.module}" if node.module else base, [a.name for a in node.names]))
        elif isinstance(node, ast.Import):
            found += [(a.name, []) for a in node.names]
    return module, [(m, n) for m, n in found if m.split(".")[0] in PACKAGES]


def _imports(root: Path = ROOT) -> dict[str, list[tuple[str, list[str]]]]:
    """{module: [(imported module, [names imported from it])]} for every project module under ``root``."""
    return dict(_file_imports(path, root) for package in PACKAGES for path in (root / package).rglob("*.py"))


GRAPH = _imports()


def _private_imports(graph) -> list[tuple[str, str, str]]:
    return [(m, target, name) for m, deps in graph.items() for target, names in deps for name in names
            if name.startswith("_") and not name.startswith("__") and target != m]


def test_no_project_module_imports_a_private_name_of_another():
    assert _private_imports(GRAPH) == []


def _targets(graph, module):
    """The project modules ``module`` imports ("from cosim.studies import metrics" imports the module
    cosim.studies.analysis.metrics)."""
    out = set()
    for target, names in graph.get(module, ()):
        subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in graph]
        out.update(subs or [target])
    return {t for t in out if t in graph and t != module}


def _module_cycle(graph) -> list[str]:
    """One import cycle between modules (as a path), or []."""
    state: dict[str, int] = {}
    cycle: list[str] = []

    def visit(module, path):
        state[module] = 1
        for t in sorted(_targets(graph, module)):
            if state.get(t) == 1:
                cycle.extend(path[path.index(t):] + [module, t] if t in path else [module, t])
                return True
            if t not in state and visit(t, path + [module]):
                return True
        state[module] = 2
        return False

    for module in sorted(graph):
        if module not in state and visit(module, []):
            break
    return cycle


def test_the_project_has_no_import_cycle():
    assert _module_cycle(GRAPH) == []


def _into_cosim(graph) -> list[tuple[str, str]]:
    return [(m, t) for m, deps in graph.items() if not m.startswith("cosim") for t, _ in deps if t.startswith("cosim")]


def test_the_fmu_packages_know_nothing_of_cosim():
    assert _into_cosim(GRAPH) == []


FMU_SCRIPTS = ("fmu_controller.bftc_slave", "fmu_controller.ftmpc_slave", "fmu_controller.guidance_slave")
FMU_LAYER = ("fmu_controller.fmus", "fmu_controller.supervisor") + FMU_SCRIPTS
LAYERS = [
    # the packages: auv_model <- fmu_common <- fmu_plant, fmu_controller <- cosim
    ("auv_model", ("fmu_common", "fmu_plant", "fmu_controller", "cosim")),
    ("fmu_common", ("fmu_plant", "fmu_controller", "cosim")),
    ("fmu_plant", ("fmu_controller", "cosim")),
    ("fmu_controller", ("fmu_plant", "cosim")),
    # fmu_controller: the FMU classes (fmus/, their scripts) and the supervisor use the laws, the MPC and the
    # estimators, never the reverse
    ("fmu_controller.mpc", FMU_LAYER),
    ("fmu_controller.estimation", FMU_LAYER),
    ("fmu_controller.bftc", FMU_LAYER),
    ("fmu_controller.guidance", FMU_LAYER),
    ("fmu_controller.settings", FMU_LAYER),
    ("fmu_controller.signals", FMU_LAYER),
    ("fmu_controller.supervisor", ("fmu_controller.fmus",) + FMU_SCRIPTS),
    # cosim: hosting, config <- engine <- studies, interop, cli; the commands flat in cosim/ on top
    ("cosim.hosting", ("cosim.engine", "cosim.studies", "cosim.interop", "cosim.cli")),
    ("cosim.config", ("cosim.engine", "cosim.studies", "cosim.interop", "cosim.cli")),
    ("cosim.engine", ("cosim.studies", "cosim.interop", "cosim.cli")),
]


@pytest.mark.parametrize("layer, below", LAYERS)
def test_arrows_point_down(layer, below):
    assert _wrong_arrows(GRAPH, layer, below) == []


def _wrong_arrows(graph, layer: str, below: tuple[str, ...]) -> list[tuple[str, str]]:
    """Imports from a module of ``layer`` into any of ``below`` (package prefixes, dotted)."""
    def inside(module, package):
        return module == package or module.startswith(package + ".")
    return [(m, t) for m, deps in graph.items() if inside(m, layer)
            for t, _ in deps if any(inside(t, b) for b in below)]


def _not_commands(root: Path = ROOT) -> list[str]:
    """The modules flat in cosim/ that are not a command (no ``main``)."""
    return [p.stem for p in sorted((root / "cosim").glob("*.py")) if p.stem != "__init__"
            and "def main" not in p.read_text() and "import main" not in p.read_text()]


def test_every_module_flat_in_cosim_is_a_command():
    assert _not_commands() == []


# ---------------------------------------------------------------- packages, sizes
MAX_LINES = 500
MAX_FLAT = 10


def _children(package: str, module: str):
    """The child of ``package`` (a module or a sub-package, dotted) that ``module`` lies in; None outside
    it or for the package's own __init__. Package "" is the project: its children are the packages."""
    prefix = package + "." if package else ""
    if not module.startswith(prefix) or module == package:
        return None
    return prefix + module[len(prefix):].split(".")[0]


def _packages(root: Path = ROOT) -> list[str]:
    return [""] + sorted(_module(p.parent / "__init__.py", root) for package in PACKAGES
                         for p in (root / package).rglob("__init__.py"))


def _package_cycles(graph, package: str) -> list[str]:
    """Import cycles among the children of ``package`` (its modules and its sub-packages, each
    sub-package counted with everything under it): one line per arrow a -> b that lies on a cycle,
    with the first import that makes it."""
    edges: dict[str, dict[str, tuple[str, str]]] = {}
    for module in graph:
        a = _children(package, module)
        if a is None:
            continue
        for target in sorted(_targets(graph, module)):
            b = _children(package, target)
            if b is not None and b != a:
                edges.setdefault(a, {}).setdefault(b, (module, target))

    def reaches(start, goal):
        seen, todo = {start}, [start]
        while todo:
            for nxt in edges.get(todo.pop(), {}):
                if nxt == goal:
                    return True
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return False

    return [f"{a} -> {b} ({m} imports {t})" for a in sorted(edges) for b, (m, t) in sorted(edges[a].items())
            if reaches(b, a)]


KNOWN_PACKAGE_CYCLES: dict[str, str] = {}
"""package -> why a cycle there is known (none now: the cli <-> studies cycle was removed with issue 16)"""


@pytest.mark.parametrize("package", [pytest.param(p or "<project>", marks=pytest.mark.xfail(
    strict=True, reason=KNOWN_PACKAGE_CYCLES[p])) if p in KNOWN_PACKAGE_CYCLES else p or "<project>"
    for p in _packages()])
def test_no_package_level_cycle(package):
    assert _package_cycles(GRAPH, "" if package == "<project>" else package) == []


def _long_modules(root: Path = ROOT) -> list[tuple[str, int]]:
    """(path, lines) of every project module over MAX_LINES lines."""
    sizes = [(str(p.relative_to(root)), len(p.read_text().splitlines()))
             for package in PACKAGES for p in sorted((root / package).rglob("*.py"))]
    return [(path, n) for path, n in sizes if n > MAX_LINES]


def test_no_module_over_500_lines():
    assert _long_modules() == []


def _flat_modules(package: str, root: Path = ROOT) -> list[str]:
    """The modules directly in ``package``'s folder, its __init__ and __main__ (the package's faces) not counted
    (cosim/: the ten commands)."""
    return sorted(p.stem for p in (root / package.replace(".", "/")).glob("*.py") if p.stem not in ("__init__", "__main__"))


@pytest.mark.parametrize("package", [p for p in _packages() if p])
def test_at_most_ten_modules_flat_in_a_package(package):
    flat = _flat_modules(package)
    assert len(flat) <= MAX_FLAT, flat


MAX_FUNCTION_LINES = 100


def _long_functions(root: Path = ROOT) -> list[tuple[str, str, int]]:
    """(path, function, lines) of every function or method of the project over MAX_FUNCTION_LINES lines."""
    out = []
    for package in PACKAGES:
        for p in sorted((root / package).rglob("*.py")):
            for node in ast.walk(ast.parse(p.read_text())):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    n = node.end_lineno - node.lineno + 1
                    if n > MAX_FUNCTION_LINES:
                        out.append((str(p.relative_to(root)), node.name, n))
    return out


def test_no_function_over_100_lines():
    assert _long_functions() == []


# ---------------------------------------------------------------- each rule can fail
def _copy(tmp_path: Path) -> Path:
    """The project's packages (their .py files only) copied under tmp_path."""
    for package in PACKAGES:
        for p in (ROOT / package).rglob("*.py"):
            if "__pycache__" not in p.parts:
                dst = tmp_path / p.relative_to(ROOT)
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(p, dst)
    return tmp_path


def test_the_copy_obeys_every_rule_that_the_project_obeys(tmp_path):
    """The file rules below run on a copy of the project; on the copy as it is they find what they find
    on the project, and the copy's import graph is the project's."""
    root = _copy(tmp_path)
    assert _imports(root) == GRAPH
    assert _long_modules(root) == _long_modules() and _not_commands(root) == _not_commands()
    assert _long_functions(root) == _long_functions()
    assert all(_flat_modules(p, root) == _flat_modules(p) for p in _packages() if p)


def _graph_with(tmp_path: Path, files: dict[str, str]):
    """The project's import graph with the injected modules added (only they are parsed)."""
    graph = dict(GRAPH)
    for rel, text in files.items():
        path = tmp_path / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        module, deps = _file_imports(path, tmp_path)
        graph[module] = deps
    return graph


@pytest.mark.parametrize("files, rule", [
    ({"fmu_common/inj.py": "from auv_model.model import _ops\n"}, _private_imports),
    ({"auv_model/inj_a.py": "import auv_model.inj_b\n", "auv_model/inj_b.py": "from auv_model import inj_a\n"},
     _module_cycle),
    ({"fmu_plant/inj.py": "import cosim.master\n"}, _into_cosim),
    ({"fmu_controller/mpc/inj.py": "from fmu_controller.fmus import controller\n"},
     lambda g: _wrong_arrows(g, "fmu_controller.mpc", FMU_LAYER)),
    ({"fmu_controller/estimation/inj.py": "from fmu_controller.ftmpc_slave import FTMPC\n"},
     lambda g: _wrong_arrows(g, "fmu_controller.estimation", FMU_LAYER)),
    ({"cosim/config/inj.py": "from cosim.studies import metrics\n"},
     lambda g: _wrong_arrows(g, "cosim.config", dict(LAYERS)["cosim.config"])),
    ({"fmu_common/inj.py": "import auv_model\n", "auv_model/inj.py": "import fmu_common.slave\n"},
     lambda g: _package_cycles(g, "")),
    ({"fmu_controller/estimation/inj.py": "from fmu_controller.mpc import tube\n"},
     lambda g: _package_cycles(g, "fmu_controller")),
], ids=["private", "module-cycle", "fmu-into-cosim", "mpc-into-fmus", "estimation-into-scripts",
        "config-into-studies", "project-package-cycle", "sub-package-cycle"])
def test_each_import_rule_fails_on_an_injected_violation(tmp_path, files, rule):
    assert not rule(GRAPH)
    assert rule(_graph_with(tmp_path, files))


@pytest.mark.parametrize("files, rule", [
    ({"fmu_common/inj.py": "x = 1\n" * (MAX_LINES + 1)}, _long_modules),
    ({f"fmu_controller/inj{i}.py": "" for i in range(3)},
     lambda root: len(_flat_modules("fmu_controller", root)) > MAX_FLAT),
    ({f"cosim/studies/analysis/inj{i}.py": "" for i in range(MAX_FLAT)},
     lambda root: any(len(_flat_modules(p, root)) > MAX_FLAT for p in _packages(root) if p)),
    ({"fmu_common/inj.py": "def f():\n" + "    x = 1\n" * MAX_FUNCTION_LINES}, _long_functions),
    ({"cosim/inj.py": "x = 1\n"}, _not_commands),
], ids=["long-module", "flat-modules", "flat-modules-in-a-sub-package", "long-function", "non-command"])
def test_each_file_rule_fails_on_an_injected_violation(tmp_path, files, rule):
    root = _copy(tmp_path)
    assert not rule(root)
    for rel, text in files.items():
        (root / rel).write_text(text)
    assert rule(root)
