"""The component registry, keyed by (kind, class name), filled by pluggy hooks.

``build_plugin_manager`` loads the built-in plugins and then the ``hearshape`` entry points;
``Registry.from_plugin_manager`` asks every registration hook for its classes. Nothing happens at
import time: ``default_registry()`` builds the process-wide registry on first use, and tests build
fresh ones.
"""

from __future__ import annotations

import collections.abc
import difflib
import functools
import importlib
import inspect
import logging
import os
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import pluggy

from hearshape import hookspecs
from hearshape.errors import DuplicateComponentError, HearshapeError, InvalidOptionError, UnknownComponentError

__all__ = ["KINDS", "Registry", "build_plugin_manager", "default_registry", "ENTRY_POINT_GROUP"]

log = logging.getLogger(__name__)

ENTRY_POINT_GROUP = "hearshape"
AUTOLOAD_ENV = "HEARSHAPE_DISABLE_PLUGIN_AUTOLOAD"


@dataclass(frozen=True)
class Kind:
    name: str
    hook: str
    base_path: str  # "module:Class", imported when the kind is first used (torch only loads for networks)

    @property
    def base(self) -> type:
        module, _, cls = self.base_path.partition(":")
        return getattr(importlib.import_module(module), cls)


KINDS: dict[str, Kind] = {
    k.name: k
    for k in [
        Kind("discretization", "hearshape_register_discretizations", "hearshape.discretization:Discretization"),
        Kind("encoder", "hearshape_register_encoders", "hearshape.nn:Encoder"),
        Kind("decoder", "hearshape_register_decoders", "hearshape.nn:Decoder"),
        Kind("mapper", "hearshape_register_mappers", "hearshape.nn:Mapper"),
        Kind("dataset", "hearshape_register_datasets", "hearshape.data:ShapeDataModule"),
        Kind("task", "hearshape_register_tasks", "hearshape.task:Task"),
    ]
}

BUILTIN_PLUGINS = (
    "hearshape.plugins.discretizations",
    "hearshape.plugins.encoders",
    "hearshape.plugins.decoders",
    "hearshape.plugins.mappers",
    "hearshape.plugins.datasets",
    "hearshape.plugins.tasks",
)


def build_plugin_manager(autoload: bool = True) -> pluggy.PluginManager:
    """A plugin manager with hearshape's hookspecs, the built-in plugins and, unless disabled, the
    plugins of the ``hearshape`` entry-point group.

    Autoloading is skipped when ``autoload`` is false or the environment variable
    ``HEARSHAPE_DISABLE_PLUGIN_AUTOLOAD`` is set. A hook implementation with a misspelled name fails.
    """
    pm = pluggy.PluginManager(hookspecs.PROJECT)
    pm.add_hookspecs(hookspecs)
    for module in BUILTIN_PLUGINS:
        pm.register(importlib.import_module(module), name=module)
    if autoload and not os.environ.get(AUTOLOAD_ENV):
        _load_entry_points(pm)
    try:
        pm.check_pending()
    except pluggy.PluginValidationError as exc:  # a hook implementation of a name hearshape has no hook for
        raise HearshapeError(f"plugin {pm.get_name(exc.plugin) or exc.plugin!r}: {exc}; {_WAY_OUT}") from None
    return pm


#: the sizes a network kind's classes are built with, positionally, before their options
NETWORK_SIZES = {"encoder": ("n_vertices", "latent_dim"), "decoder": ("n_vertices", "latent_dim"),
                 "mapper": ("in_features", "out_features")}


def _a(kind: str) -> str:
    return f"{'an' if kind[0] in 'aeiou' else 'a'} {kind}"


def _as_list(components, plugin: str, hook: str) -> list:
    """A hook's answer as a list of classes: a list or tuple as it is, one class as a list of one,
    None (a hook that registers nothing) as none; anything else is the plugin's mistake, in one line."""
    if components is None:
        return []
    if inspect.isclass(components):
        return [components]
    if isinstance(components, (list, tuple)):
        return list(components)
    raise HearshapeError(f"plugin {plugin!r}: its hook {hook} returned {components!r}; expected a list of classes; "
                         f"{_WAY_OUT}")


#: how to run while an installed plugin is broken
_WAY_OUT = f"fix or uninstall it, or set {AUTOLOAD_ENV}=1 to run without the installed plugins"


def _load_entry_points(pm: pluggy.PluginManager) -> None:
    """``pm.load_setuptools_entrypoints`` one entry point at a time, so that a plugin that fails to
    import or to register is named in one line instead of a traceback through every command."""
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if pm.get_plugin(ep.name) is not None or pm.is_blocked(ep.name):
            continue
        try:
            plugin = ep.load()
        except Exception as exc:
            raise HearshapeError(f"plugin {ep.name!r} ({ep.value}, entry-point group {ENTRY_POINT_GROUP!r}) failed to import: "
                                 f"{type(exc).__name__}: {exc}; {_WAY_OUT}") from None
        try:
            pm.register(plugin, name=ep.name)
        except (ValueError, pluggy.PluginValidationError) as exc:
            raise HearshapeError(f"plugin {ep.name!r} ({ep.value}) could not register: {exc}; {_WAY_OUT}") from None
        _check_marked(plugin, ep.name)


def _check_marked(plugin, name: str) -> None:
    """A function named like a hook (``hearshape_...``) but not decorated with ``@hearshape.hookimpl``
    registers nothing, silently; that is a plugin's mistake, said in one line like a misspelled hook."""
    marker = f"{hookspecs.PROJECT}_impl"  # the attribute pluggy's HookimplMarker sets on what it decorates
    home = getattr(plugin, "__name__", None) if inspect.ismodule(plugin) else type(plugin).__module__
    for attr in sorted(a for a in dir(plugin) if a.startswith(f"{hookspecs.PROJECT}_")):  # the name first: no lazy imports
        value = getattr(plugin, attr, None)
        # the plugin's own functions only: one it imports (hearshape.remesh.hearshape_decimate) is no hook of it
        if (inspect.isfunction(value) or inspect.ismethod(value)) and getattr(value, "__module__", None) == home \
                and getattr(value, marker, None) is None:
            raise HearshapeError(f"plugin {name!r}: {attr} is named as a hook but not marked as one; decorate it with "
                                 f"@hearshape.hookimpl (without it, it registers nothing); {_WAY_OUT}")


class Registry:
    """Component classes by kind and class name.

    Built from a plugin manager, each kind's hooks are called the first time that kind is used, so
    computing a spectrum never imports the networks' dependencies.
    """

    def __init__(self, pm: pluggy.PluginManager | None = None):
        self._pm = pm
        self._components: dict[str, dict[str, type]] = {}
        self._plugins: dict[type, str] = {}  # the plugin (entry point or built-in module) that registered each class

    @classmethod
    def from_plugin_manager(cls, pm: pluggy.PluginManager) -> Registry:
        return cls(pm)

    def _table(self, kind: str) -> dict[str, type]:
        k = self._kind(kind)
        if k.name not in self._components:
            self._components[k.name] = {}
            if self._pm is not None:
                # each implementation is called on its own, so an error can name the plugin at fault
                for impl in getattr(self._pm.hook, k.hook).get_hookimpls():
                    try:
                        components = impl.function()
                    except HearshapeError:
                        raise
                    except Exception as exc:  # an installed plugin's own bug: named, in one line (hearshape's: its traceback)
                        if impl.plugin_name in BUILTIN_PLUGINS:
                            raise
                        raise HearshapeError(f"plugin {impl.plugin_name!r} failed in its hook {k.hook}: "
                                             f"{type(exc).__name__}: {exc}; {_WAY_OUT}") from None
                    for component in _as_list(components, impl.plugin_name, k.hook):
                        self.add(k.name, component, plugin=impl.plugin_name)
        return self._components[k.name]

    def add(self, kind: str, cls: type, *, plugin: str | None = None) -> None:
        """Register ``cls`` under its class name; a second class of the same name raises."""
        base = self._kind(kind).base
        table = self._table(kind)
        way_out = "" if plugin in BUILTIN_PLUGINS else f"; {_WAY_OUT}"
        if not (inspect.isclass(cls) and issubclass(cls, base)):
            raise HearshapeError(
                f"plugin {plugin or '?'} registered {cls!r} as {_a(kind)}; expected a subclass of "
                f"{base.__module__}.{base.__qualname__}{way_out}"
            )
        if inspect.isabstract(cls):
            missing = ", ".join(sorted(getattr(cls, "__abstractmethods__", ())))
            raise HearshapeError(f"plugin {plugin or '?'} registered the abstract class {cls.__qualname__} as {_a(kind)}: "
                                 f"it does not define {missing}{way_out}")
        if "<locals>" in cls.__qualname__ and kind != "task":  # configs and checkpoints name a class by its import path
            raise HearshapeError(f"plugin {plugin or '?'} registered {cls.__qualname__} as {_a(kind)}, a class defined inside "
                                 f"a function: configs and checkpoints name a class by its import path (module.Class), "
                                 f"so define it at the top level of a module (the hook may import that module){way_out}")
        # what the base class has as a property (a dataset's n_vertices) a subclass must not make a method: the
        # config links it as a number, and a method failed there with jsonargparse's traceback
        for attr, value in vars(base).items():
            mine = inspect.getattr_static(cls, attr, None)
            if isinstance(value, property) and mine is not None and not isinstance(mine, property):
                raise HearshapeError(f"plugin {plugin or '?'} registered {cls.__qualname__} as {_a(kind)}, whose {attr} is a "
                                     f"{type(mine).__name__}: {base.__qualname__}.{attr} is a property, so mark it @property{way_out}")
        sizes = NETWORK_SIZES.get(kind)
        if sizes is not None:
            try:
                inspect.signature(cls).bind_partial(1, 1)  # its own options may be required: given by name
            except TypeError:
                raise HearshapeError(f"plugin {plugin or '?'} registered {cls.__qualname__} as {_a(kind)}, but it cannot be "
                                     f"called as {cls.__name__}({', '.join(sizes)}): the model builds every {kind} with "
                                     f"those two sizes first, then its options{way_out}") from None
        old = table.get(cls.__name__)
        if old is not None and old is not cls:
            raise DuplicateComponentError(
                f"two {kind}s are named {cls.__name__}: {old.__module__}.{old.__qualname__} and "
                f"{cls.__module__}.{cls.__qualname__}; rename one of them{way_out}"
            )
        if plugin not in BUILTIN_PLUGINS and cls not in _WARNED_UNTYPED:
            _WARNED_UNTYPED.add(cls)
            untyped = untyped_options(cls.__init__)
            if untyped:  # said once, to the plugin's author
                first = next(iter(untyped))
                many = len(untyped) > 1
                example = _annotated_example(first, untyped[first], inspect.signature(inspect.unwrap(cls.__init__)).parameters[first].default)
                log.warning("hearshape: warning: plugin %s: %s's option%s %s %s no type hint: hearshape checks %s as the kind "
                            "of its default, which a default of None tells nothing; annotate %s (for example %s)",
                            plugin or "?", cls.__name__, "s" * many, ", ".join(untyped), "have" if many else "has",
                            "each" if many else "it", "them" if many else "it", example)
            own = cls.__dict__.get("__init__")
            if untyped and inspect.isfunction(own):
                # the command line and config files (LightningCLI, jsonargparse) read the signature: an untyped
                # option there took any string (--data.n abc); the function itself is left as it was
                own.__signature__ = typed_signature(own)
        table[cls.__name__] = cls
        self._plugins[cls] = plugin or "?"

    def plugin_of(self, cls: type) -> str:
        """The plugin that registered ``cls``: a built-in module (``hearshape.plugins.*``) or an entry point's name."""
        return self._plugins.get(cls, "?")

    def _kind(self, kind: str) -> Kind:
        if kind not in KINDS:
            raise UnknownComponentError(f"unknown kind {kind!r}; kinds are: {', '.join(KINDS)}")
        return KINDS[kind]

    def names(self, kind: str) -> list[str]:
        """Registered names of one kind, sorted."""
        return sorted(self._table(kind))

    def kinds(self) -> list[str]:
        return list(KINDS)

    def get(self, kind: str, name: str) -> type:
        """The class registered as ``name``; an unknown name raises with the close matches."""
        table = self._table(kind)
        if not isinstance(name, str):
            shown = name.__name__ if isinstance(name, type) else type(name).__name__
            raise UnknownComponentError(f"a {kind}'s name should be a string (one of {', '.join(sorted(table))}), got {shown}"
                                        + ("; a class is built by calling it" if isinstance(name, type) else ""))
        if name in table:
            return table[name]
        folded = {n.lower(): n for n in table}
        close = difflib.get_close_matches(name.lower(), list(folded), n=3, cutoff=0.6)
        hint = f" Did you mean {' or '.join(repr(folded[c]) for c in close)}?" if close else ""
        known = ", ".join(sorted(table)) or "(none)"
        raise UnknownComponentError(
            f"unknown {kind} {name!r}.{hint} Registered {kind}s: {known}. Components of other packages "
            f"register through the entry-point group {ENTRY_POINT_GROUP!r} (see docs/plugins.md)"
        )

    def create(self, kind: str, name: str, /, **kwargs: Any) -> Any:
        """An instance of the component ``name`` with hyperparameters ``kwargs``."""
        cls = self.get(kind, name)
        try:
            inspect.signature(cls).bind(**kwargs)
        except TypeError as exc:
            params = [p for p in inspect.signature(cls).parameters if p not in ("args", "kwargs")]
            raise UnknownComponentError(
                f"{name} does not take {sorted(kwargs)}: {exc}; its options are {params}"
            ) from None
        check_hints(name, cls.__init__, kwargs)  # the type hints, as the command line and configs check them
        return cls(**kwargs)

    def rows(self, kind: str | None = None) -> list[tuple[str, str, str, str]]:
        """(kind, name, module, one-line summary) for every component, or those of one kind."""
        kinds = [self._kind(kind).name] if kind else list(KINDS)
        out = []
        for k in kinds:
            for name in self.names(k):
                cls = self._table(k)[name]
                doc = inspect.cleandoc(cls.__dict__.get("__doc__") or "")  # its own: a base class's is not its summary
                out.append((k, name, cls.__module__, doc.strip().splitlines()[0] if doc.strip() else "(no docstring)"))
        return out


def check_hints(owner: str, function, given: dict) -> None:
    """Refuse an option of ``given`` (name -> value) that does not meet ``function``'s simple type
    hint (:func:`_fits`), in one line that names ``owner``, the option, what it takes and what came."""
    hints = _hints_of(function)
    for option, value in given.items():
        wanted = hints.get(option)
        if isinstance(wanted, _Inferred):
            if not _fits(value, wanted.hint):
                raise InvalidOptionError(f"{owner}: {option} should be {_spelled(wanted.hint)}, as its default {wanted.default!r} "
                                         f"is (the option has no type hint), got {value!r}")
        elif wanted is not None and not _fits(value, wanted):
            raise InvalidOptionError(f"{owner}: {option} should be {_spelled(wanted)}, got {value!r}")


_WARNED_UNTYPED: set[type] = set()  # the plugin classes whose untyped options were warned of: once a process


def untyped_options(function) -> dict[str, type | None]:
    """The named options of ``function`` (not ``*args``/``**kwargs``, not ``self``) without a type hint,
    each with the kind its default gives (bool, int, float or str), or None where the default says
    none (None, a list, no default): what the checks and the command line read instead. The
    function's own annotations decide, not a ``__signature__`` that :func:`typed_signature` gave it."""
    function = inspect.unwrap(function)
    try:
        params = list(inspect.signature(function).parameters.values())
        annotated = inspect.get_annotations(function) if inspect.isfunction(function) else None
    except (TypeError, ValueError):
        return {}
    return {p.name: type(p.default) if type(p.default) in (bool, int, float, str) else None
            for p in params[1:] if (p.name not in annotated if annotated is not None else p.annotation is inspect.Parameter.empty)
            and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)}


def typed_signature(function) -> inspect.Signature:
    """``function``'s signature with each untyped option annotated as the kind of its default
    (:func:`untyped_options`): what jsonargparse parses the command line and config files by."""
    signature = inspect.signature(function)
    kinds = {n: k for n, k in untyped_options(function).items() if k is not None}
    return signature.replace(parameters=[p.replace(annotation=kinds[p.name]) if p.name in kinds else p
                                         for p in signature.parameters.values()])


def _annotated_example(name: str, kind: type | None, default) -> str:
    if default is inspect.Parameter.empty:
        return f"{name}: int"
    return f"{name}: {kind.__name__ if kind is not None else 'Optional[float]' if default is None else '...'} = {default!r}"


@functools.lru_cache(maxsize=256)
def _hints_of(function) -> dict:
    """A function's type hints, once (each spectrum of a name resolves its discretization's); a hint
    naming what cannot be imported here leaves them all unchecked, as before."""
    import typing

    try:
        hints = typing.get_type_hints(function)
    except Exception:
        return {}
    params = inspect.signature(function).parameters
    # *args and **kwargs are checked by the class (an annotation there types each item, not the tuple or dict)
    out = {n: h for n, h in hints.items() if n in params and params[n].kind not in (params[n].VAR_POSITIONAL, params[n].VAR_KEYWORD)}
    # an option without a hint whose default is a plain number, flag or string takes that kind (an integral
    # float for an int, as a hint of int takes), as a task's command line parses it
    for n, kind in untyped_options(function).items():
        if kind is not None and n not in out:
            out[n] = _Inferred(kind, params[n].default)
    return out


class _Inferred:
    """A type hint read from an unannotated option's default (:func:`_hints_of`)."""

    def __init__(self, hint, default):
        self.hint, self.default = hint, default


def _fits(value: Any, hint: Any) -> bool:
    """Whether ``value`` is of the simple type ``hint`` (int, float, bool, str, Literal, Optional and
    Union of them); any other hint is not checked here (the class checks it)."""
    import typing

    import numbers

    import numpy as np

    origin, args = typing.get_origin(hint), typing.get_args(hint)
    flag = isinstance(value, (bool, np.bool_))
    if origin is typing.Literal:  # the same value of the same kind: True is not the choice 1, an array no choice
        return any(flag == isinstance(a, bool) and isinstance(value, (str, numbers.Number)) and value == a for a in args)
    if origin is typing.Union or (origin is not None and getattr(origin, "__name__", "") == "UnionType"):
        return any(_fits(value, a) for a in args)
    if hint is type(None):
        return value is None
    if hint is bool:
        return flag
    if hint is int:  # an integral number of any type (1e4, 30.0), as the classes' own checks take it
        return isinstance(value, numbers.Real) and not flag and float(value).is_integer()
    if hint is float:
        return isinstance(value, numbers.Real) and not flag
    if hint is str:
        return isinstance(value, (str, os.PathLike))  # a path where a file's name is asked
    if origin in (list, tuple, collections.abc.Sequence) and args:  # a sequence of those: a tuple, range or array too
        if isinstance(value, (str, os.PathLike)):
            return all(_fits(value, a) for a in args[:1]) if origin is list else False  # one string for a list of them
        if not isinstance(value, (collections.abc.Sequence, np.ndarray)):
            return False
        items = args[:1] if origin is not tuple or args[-1] is Ellipsis else args
        return all(_fits(v, items[min(i, len(items) - 1)]) for i, v in enumerate(value))
    return True


def _spelled(hint: Any) -> str:
    import typing

    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin is typing.Union or (origin is not None and getattr(origin, "__name__", "") == "UnionType"):
        return " or ".join(_spelled(a) for a in args)
    if hint is type(None):
        return "None"
    if origin in (list, tuple) and args:
        return f"a list of {_spelled(args[0]).replace('an integer', 'integers').replace('a number', 'numbers').replace('a string', 'strings')}"
    return {bool: "True or False", int: "an integer", float: "a number", str: "a string"}.get(hint, str(hint))


REGISTRY_ENV = "HEARSHAPE_REGISTRY"


PACKAGED_REGISTRY = Path(__file__).resolve().parent / "_data" / "registry.yaml"  # a wheel's copy, see setup.py


def builtin_registry_file() -> Path:
    """hearshape's own registry.yaml: the copy shipped in the package, or a checkout's."""
    return PACKAGED_REGISTRY if PACKAGED_REGISTRY.exists() else Path(__file__).resolve().parents[1] / "registry.yaml"


def registry_file(*, writing: bool = False) -> Path:
    """The registry.yaml in use: ``$HEARSHAPE_REGISTRY``; else, installed from a wheel, the copy
    shipped in the package (``hearshape/_data``, with ``configs/`` beside it); else, in a source
    checkout or an editable install, the one at the project root.

    With ``writing`` (``hearshape register``) the packaged copy raises: nothing is written into
    site-packages.
    """
    if os.environ.get(REGISTRY_ENV):
        return Path(os.environ[REGISTRY_ENV])
    if not PACKAGED_REGISTRY.exists():
        return Path(__file__).resolve().parents[1] / "registry.yaml"
    if writing:
        raise HearshapeError(
            f"registering a model needs a registry file of your own, got the copy installed with the package "
            f"({PACKAGED_REGISTRY}); pass --registry FILE (registry_path= in Python) or set {REGISTRY_ENV}"
        )
    return PACKAGED_REGISTRY


def read_registry(file: str | os.PathLike) -> dict[str, dict[str, Any]]:
    """registry.yaml's tables, ``presets`` and ``models`` (each name -> a mapping; an absent or empty
    table is ``{}``), or one line that says what in the file is wrong: YAML that does not parse (with
    its line), a file that is not a mapping, a table or an entry that is not one, a model without its
    ``file``. A file that does not exist reads as empty."""
    import yaml

    file = Path(file)
    if not file.exists():
        return {"presets": {}, "models": {}}
    try:
        data = yaml.safe_load(file.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise HearshapeError(f"{file}: not valid YAML{where} ({getattr(exc, 'problem', None) or exc}); "
                             "a registry holds the mappings presets: and models:") from None
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise HearshapeError(f"{file}: expected a registry (a mapping with presets: and models:), got a {type(data).__name__}")
    tables = {}
    for table in ("presets", "models"):
        entries = data.get(table) or {}
        if not isinstance(entries, dict):
            raise HearshapeError(f"{file}: {table}: expected a mapping of names to entries, got a {type(entries).__name__}")
        for name, entry in entries.items():
            if not isinstance(entry, dict):
                raise HearshapeError(f"{file}: {table}.{name}: expected a mapping, got {entry!r}")
        tables[table] = {str(name): entry for name, entry in entries.items()}
    for name, entry in tables["models"].items():
        if not isinstance(entry.get("file"), str):
            raise HearshapeError(f"{file}: models.{name}: expected file: the checkpoint's path, got {entry.get('file')!r}")
    for name, preset in tables["presets"].items():
        missing = {"command", "config"} - set(preset)
        if missing:
            raise HearshapeError(f"{file}: preset {name!r} lacks {sorted(missing)}")
    return tables


def load_presets(path: str | os.PathLike | None = None) -> dict[str, dict[str, Any]]:
    """The ``presets`` table of registry.yaml: name -> {command, summary, config (a dict or a file)}.

    A registry of the user's own (``path``, ``$HEARSHAPE_REGISTRY``) adds its presets to hearshape's
    built-in ones, a name of its own replacing a built-in one: a registry made to hold one's models
    does not lose ``--preset synthetic``. :func:`preset_sources` says which file gave each."""
    return {name: preset for name, (preset, _) in preset_sources(path).items()}


def preset_sources(file: str | os.PathLike | None = None) -> dict[str, tuple[dict[str, Any], Path]]:
    """Every preset in use, name -> (its entry, the registry file that gives it): the built-in
    registry's, then those of ``file`` (the registry in use) over them."""
    file = Path(file) if file else registry_file()
    builtin = builtin_registry_file()
    if not file.exists() and not builtin.exists():
        raise HearshapeError(f"{file}: no registry file (set {REGISTRY_ENV} to a registry.yaml)")
    # a registry of one's own that is not written yet (register writes it) reads as empty
    layers = [builtin] if builtin.exists() and builtin.resolve() != file.resolve() else []
    out: dict[str, tuple[dict[str, Any], Path]] = {}
    for source in (*layers, file):
        out.update({name: (preset, source) for name, preset in read_registry(source)["presets"].items()})
    return out


#: commands that take another command's presets: the training ones take fit's
PRESET_COMMAND = {"validate": "fit", "test": "fit", "predict": "fit"}


def get_preset(name: str, command: str | None = None, path: str | os.PathLike | None = None) -> dict[str, Any] | Path:
    """One preset's ``config``: a dict, or the path of a config file (a string in registry.yaml,
    relative to the registry file). An unknown name raises with the close matches."""
    sources = preset_sources(path)
    presets = {name: preset for name, (preset, _) in sources.items()}
    wanted = PRESET_COMMAND.get(command, command)  # the command whose presets this one takes
    if command and presets and not any(p["command"] == wanted for p in presets.values()):  # a task: it has none
        having = sorted({p["command"] for p in presets.values()})
        raise HearshapeError(f"hearshape {command} takes no --preset: presets are for "
                             f"{' and '.join(f'hearshape {c}' for c in having)}; give {command}'s options, or --config FILE.yaml")
    if name not in presets:
        # the presets of this command, where it has any (fit's for fit and test, spectrum's for spectrum)
        own = [n for n, p in presets.items() if p["command"] == wanted]
        close = difflib.get_close_matches(name, own or list(presets), n=3)
        hint = f" Did you mean {' or '.join(map(repr, close))}?" if close else ""
        which = f"Presets of hearshape {wanted}" if own else "Presets"
        raise UnknownComponentError(f"unknown preset {name!r}.{hint} {which}: {', '.join(sorted(own or presets))}")
    preset = presets[name]
    if command and preset["command"] != wanted:
        raise HearshapeError(f"preset {name!r} is for 'hearshape {preset['command']}', not 'hearshape {command}'")
    config = preset["config"]
    if isinstance(config, str):
        file = sources[name][1]  # a file named relative to the registry that gives the preset
        config = (file.parent / config).resolve()
        if not config.exists():
            raise HearshapeError(f"{file}: preset {name!r} names {config}, which does not exist")
    return config


@cache
def default_registry() -> Registry:
    """The registry of this process: built-ins and installed plugins, built on first use."""
    return Registry.from_plugin_manager(build_plugin_manager())
