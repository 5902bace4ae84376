"""The one registry of control laws: a law's name is resolved here, once, into a :class:`LawSpec`.

Every place that takes a law (``run --law``, a sweep's ``law=`` override, ``robustness --laws``,
``envs.load(law=...)``, :func:`umsnn_mj.simulate`) takes the same spelling:

* a built-in name: ``adaptive-nn`` (the paper's law), ``pd``, ``computed-torque``;
* the name of a law that an installed package registers in the ``umsnn_mj.laws`` entry-point
  group (``[project.entry-points."umsnn_mj.laws"] my-law = "my_pkg.laws:MyLaw"``);
* ``path/to/file.py:Class``: a class in a Python file (the path relative to the working
  directory, or absolute; stored absolute in the run's config);
* ``package.module:Class``: a class in an importable module;
* from Python, the class itself (a :class:`~umsnn_mj.control.base.Controller` subclass).

The law's parameters live in one config section: the paper's law in ``controller``, the
built-in baselines in ``baseline`` (the historical sections, kept), every other law in
``law_params``; ``--set law.<field>=value`` reaches whichever section the run's law uses.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.util
import os
import sys
from dataclasses import dataclass
from functools import cache

from umsnn_mj.errors import ConfigError

ENTRY_POINT_GROUP = "umsnn_mj.laws"
BUILTINS = {  # name -> "module:Class"
    "adaptive-nn": "umsnn_mj.control.laws:AdaptiveNN",
    "pd": "umsnn_mj.control.laws:PD",
    "computed-torque": "umsnn_mj.control.laws:ComputedTorque",
}
_CLASSES: dict[str, type] = {}  # spec -> class, for classes handed in from Python


@dataclass(frozen=True)
class LawSpec:
    """A resolved law: ``spec`` (the canonical spelling stored in configs), the class, where its
    parameters live in a RunConfig (``section``) and whether it ships with the package."""

    spec: str
    cls: type
    section: str  # "controller", "baseline" or "law_params"
    builtin: bool

    @property
    def name(self) -> str:
        return self.spec if self.builtin or ":" not in self.spec else self.cls.label()

    def params(self, cfg):
        """The law's parameter object in run ``cfg``."""
        from umsnn_mj.control.base import build_params

        if self.section == "law_params":
            return build_params(self.cls, cfg.law_params)
        return getattr(cfg, self.section)

    def make(self, cfg):
        """A new, not yet reset, instance of the law with its parameters from ``cfg``."""
        return self.cls(self.params(cfg))


def allowed_text() -> str:
    names = list(BUILTINS) + sorted(_entry_points())
    return f"{', '.join(names)}, path/to/file.py:Class or package.module:Class"


def resolve_law(law) -> LawSpec:
    """The LawSpec of a name, spec string or Controller subclass; ConfigError otherwise."""
    from umsnn_mj.control.base import Controller

    if isinstance(law, LawSpec):
        return law
    if isinstance(law, type):
        if not issubclass(law, Controller):
            raise ConfigError(f"law {law.__name__}: not a subclass of umsnn_mj.Controller")
        spec = f"{law.__module__}:{law.__qualname__}"
        if spec in BUILTINS.values():
            return resolve_law(next(k for k, v in BUILTINS.items() if v == spec))
        _CLASSES[spec] = law
        return _spec(spec, law)
    if isinstance(law, Controller):
        raise ConfigError(
            f"law {type(law).__name__}(...): pass the class, not an instance "
            f"(its parameters go in set={{'law.<name>': value}})"
        )
    if not isinstance(law, str) or not law.strip():
        raise ConfigError(f"law = {law!r}: allowed {allowed_text()}")
    return _resolve_str(law.strip())


@cache
def _entry_points() -> dict[str, str]:
    from importlib.metadata import entry_points

    return {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}


def _spec(spec: str, cls: type, *, builtin: bool = False) -> LawSpec:
    from umsnn_mj.control.base import Controller, check_diagnostics_keys

    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise ConfigError(f"law {spec!r}: {getattr(cls, '__name__', cls)!s} is not a subclass of umsnn_mj.Controller")
    if cls.Params is not None and not dataclasses.is_dataclass(cls.Params):
        raise ConfigError(f"law {spec!r}: {cls.__name__}.Params must be a dataclass")
    check_diagnostics_keys(cls)
    section = getattr(cls, "config_section", "law_params") if builtin else "law_params"
    return LawSpec(spec=spec, cls=cls, section=section, builtin=builtin)


def _resolve_str(law: str) -> LawSpec:
    if law in BUILTINS:
        return _spec(law, _import_attr(BUILTINS[law], law), builtin=True)
    if law in _CLASSES:
        return _spec(law, _CLASSES[law])
    eps = _entry_points()
    if law in eps:
        return _spec(law, _import_attr(eps[law], law))
    if ":" not in law:
        raise ConfigError(f"unknown law {law!r}: allowed {allowed_text()}")
    where, _, attr = law.rpartition(":")
    if where.endswith(".py") or os.sep in where or "/" in where:
        path = os.path.abspath(where)
        cls = _load_file_attr(path, attr, law)
        return _spec(f"{path}:{attr}", cls)
    return _spec(law, _import_attr(law, law))


def _import_attr(target: str, law: str):
    mod, _, attr = target.partition(":")
    try:
        module = importlib.import_module(mod)
    except ImportError as exc:
        raise ConfigError(f"law {law!r}: cannot import {mod}: {exc}") from None
    except Exception as exc:  # an error inside the user's module
        raise ConfigError(f"law {law!r}: importing {mod} failed: {type(exc).__name__}: {exc}") from None
    return _attr(module, attr, law)


def _attr(module, attr: str, law: str):
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            from umsnn_mj.control.base import Controller

            found = sorted(
                k
                for k, v in vars(module).items()
                if isinstance(v, type) and issubclass(v, Controller) and v is not Controller
            )
            raise ConfigError(
                f"law {law!r}: no {attr} in {getattr(module, '__file__', module)}; "
                f"Controller subclasses there: {', '.join(found) or '(none)'}"
            )
        obj = getattr(obj, part)
    return obj


def _load_file_attr(path: str, attr: str, law: str):
    if not os.path.isfile(path):
        raise ConfigError(f"law {law!r}: no such file {path}")
    return _attr(_load_file(path, os.path.getmtime(path)), attr, law)


@cache
def _load_file(path: str, mtime: float):
    """Import a law's file once per (path, modification time), under a name of its own."""
    name = "umsnn_mj_user_law_" + hashlib.sha1(path.encode()).hexdigest()[:12]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ConfigError(f"law file {path}: not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses and pickling look classes up by module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        sys.modules.pop(name, None)
        raise ConfigError(f"law file {path}: {type(exc).__name__}: {exc}") from None
    return module


def laws_cli() -> int:
    """``umsnn-mj laws``: the built-in and installed laws, and how to name a law of one's own."""
    print("built-in:")
    for name, target in BUILTINS.items():
        cls = _import_attr(target, name)
        print(f"  {name:<18} {(cls.__doc__ or '').strip().splitlines()[0]}")
    eps = _entry_points()
    print(f"installed (entry-point group {ENTRY_POINT_GROUP}):" + ("" if eps else " none"))
    for name, target in sorted(eps.items()):
        print(f"  {name:<18} {target}")
    print(
        "your own: --law path/to/file.py:Class or --law package.module:Class "
        "(a umsnn_mj.Controller subclass; see examples/laws/)"
    )
    return 0
