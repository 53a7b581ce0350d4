"""A package's names imported when first asked for (PEP 562), so that
importing the package itself stays light (rotorloss._start installs the
command line's signal handlers before numpy loads)."""
import importlib


def lazy_names(package, exports, namespace):
    """(__getattr__, __dir__) for ``package``: ``exports`` maps each name to the
    submodule that defines it (None: the name is the submodule itself); any
    other submodule is an attribute too, as an eager import would have left
    it; ``namespace`` is the package's globals(), which keep what was looked up."""
    def __getattr__(name):
        if name in exports:
            module = importlib.import_module(f".{exports[name] or name}", package)
            value = module if exports[name] is None else getattr(module, name)
            namespace[name] = value
            return value
        if not name.startswith("__"):
            try:
                return importlib.import_module(f".{name}", package)
            except ModuleNotFoundError as e:
                if e.name != f"{package}.{name}":
                    raise
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(set(namespace) | set(exports))

    return __getattr__, __dir__
