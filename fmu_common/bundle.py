"""How a Python FMU loads the code it bundles without touching the host's own modules.

The FMU's binary (``fmu_common/native/fmi2_python.c``) executes this file from the FMU's own
``resources/`` (it is run, not imported: the host's ``fmu_common`` is never looked at) and calls
:func:`load` at each ``fmi2Instantiate``. :func:`load` imports the FMU's bundled packages and slave
script under a private root package, ``_auvfmu_<digest>``, named by a digest of the bundled Python
sources:

* the host's ``auv_model``, ``fmu_common``, ``fmu_plant``, ``fmu_controller``, ``pythonfmu`` and the
  slave scripts are neither imported, replaced nor shadowed, and ``sys.path`` is left as it was: a
  host imports its installed packages before or after loading any of our FMUs;
* each FMU runs the code it was built with: FMUs built from the same sources share one copy (the
  FMUs of one build, or one FMU extracted twice), another build gets its own;
* every folder an FMU of that digest was loaded from is on the private packages' ``__path__``
  (the newest first), so a module first needed after an earlier copy's folder was deleted (a host
  frees an FMU and deletes its extracted folder) is found in a live one.

A bundled module's absolute imports of a bundled name go to the private copy through an
``__import__`` of its own (the module's ``__builtins__``), which covers imports inside functions
too; relative imports and everything not bundled (numpy, casadi) import as usual. The modules'
``__builtins__`` are set by a meta path finder that answers only for ``_auvfmu_*`` names.
"""
import builtins
import hashlib
import importlib
import importlib.machinery
import os
import sys
import types

PREFIX = "_auvfmu_"
_DIGESTS: dict = {}          # (folder, mtime and size of modelDescription.xml) -> digest


def load(resources: str) -> types.ModuleType:
    """The private ``fmu_common.fmi2`` of the FMU whose resources folder this is (imported on first use)."""
    folder = os.path.abspath(resources)
    name = PREFIX + _digest(folder)
    root = sys.modules.get(name)
    if root is None:
        root = sys.modules.setdefault(name, _new_root(name, folder))   # setdefault: one root if two threads race
    _add_folder(name, folder)
    _install_finder()
    return importlib.import_module(name + ".fmu_common.fmi2")


def bundled_names(folder: str) -> frozenset:
    """The top-level names an FMU's resources folder provides: its packages and its slave script(s)."""
    names = set()
    for entry in os.listdir(folder):
        path = os.path.join(folder, entry)
        if entry.endswith(".py"):
            names.add(entry[:-3])
        elif os.path.isfile(os.path.join(path, "__init__.py")):
            names.add(entry)
    return frozenset(names)


def _digest(folder: str) -> str:
    """16 hex digits of SHA-256 over the bundled Python sources (relative path and bytes of each)."""
    try:
        st = os.stat(os.path.join(os.path.dirname(folder), "modelDescription.xml"))
        key = (folder, st.st_mtime_ns, st.st_size)
    except OSError:
        key = None
    if key is not None and key in _DIGESTS:
        return _DIGESTS[key]
    sha = hashlib.sha256()
    for top, dirs, files in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for file in sorted(f for f in files if f.endswith(".py")):
            path = os.path.join(top, file)
            sha.update(os.path.relpath(path, folder).replace(os.sep, "/").encode() + b"\0")
            with open(path, "rb") as f:
                sha.update(f.read() + b"\0")
    digest = sha.hexdigest()[:16]
    if key is not None:
        _DIGESTS[key] = digest
    return digest


def _new_root(name: str, folder: str) -> types.ModuleType:
    root = types.ModuleType(name, f"The code bundled by the FMUs with digest {name[len(PREFIX):]}.")
    root.__path__ = [folder]
    root.__package__ = name
    root.__spec__ = importlib.machinery.ModuleSpec(name, None, is_package=True)
    root.__spec__.submodule_search_locations = root.__path__
    own = dict(vars(builtins))
    own["__import__"] = _importer(name, bundled_names(folder))
    root.__fmu_builtins__ = own
    return root


def _importer(root: str, names: frozenset, real=builtins.__import__):
    """An ``__import__`` that maps an absolute import of a bundled name into the private root package."""
    def __import__(name, globals=None, locals=None, fromlist=(), level=0):
        if level == 0 and name.partition(".")[0] in names:
            module = real(f"{root}.{name}", globals, locals, fromlist, 0)
            return module if fromlist else sys.modules[f"{root}.{name.partition('.')[0]}"]
        return real(name, globals, locals, fromlist, level)
    return __import__


def _add_folder(name: str, folder: str) -> None:
    """Put ``folder``'s copy first on the ``__path__`` of the root and of every private package imported."""
    for module_name, module in list(sys.modules.items()):
        if module_name != name and not module_name.startswith(name + "."):
            continue
        path = getattr(module, "__path__", None)
        if not isinstance(path, list):
            continue
        here = os.path.join(folder, *module_name.split(".")[1:])
        if here not in path and (module_name == name or os.path.isfile(os.path.join(here, "__init__.py"))):
            path.insert(0, here)


class _Loader:
    """A source loader that gives the module the private ``__builtins__`` before running it."""

    def __init__(self, inner, own_builtins: dict):
        self._inner = inner
        self._builtins = own_builtins

    def create_module(self, spec):
        return self._inner.create_module(spec)

    def exec_module(self, module):
        module.__builtins__ = self._builtins
        self._inner.exec_module(module)

    def __getattr__(self, attribute):        # get_source (tracebacks), is_package, get_resource_reader, ...
        return getattr(self._inner, attribute)


class _BundleFinder:
    """Finds ``_auvfmu_<digest>.<...>`` modules on the private packages' paths (and nothing else)."""

    is_auvfmu_bundle_finder = True

    @staticmethod
    def find_spec(fullname, path, target=None):
        if not fullname.startswith(PREFIX) or "." not in fullname:
            return None
        own = getattr(sys.modules.get(fullname.partition(".")[0]), "__fmu_builtins__", None)
        if own is None:
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        if spec is not None and isinstance(spec.loader, importlib.machinery.SourceFileLoader):
            spec.loader = _Loader(spec.loader, own)
        return spec

    @staticmethod
    def invalidate_caches():
        pass


def _install_finder() -> None:
    if not any(getattr(f, "is_auvfmu_bundle_finder", False) for f in sys.meta_path):
        sys.meta_path.insert(0, _BundleFinder())
