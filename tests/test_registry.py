"""The plugin system: fresh managers, the registry's keys, its errors."""

import sys
import types

import pluggy
import pytest

import hearshape
from hearshape import DuplicateComponentError, HearshapeError, UnknownComponentError, hookimpl
from hearshape.plugins.discretizations.cubic_fem import CubicFEM
from hearshape.plugins.discretizations.linear_fem import LinearFEM
from hearshape.registry import Registry, build_plugin_manager, check_hints


def plugin(name, classes):
    mod = types.ModuleType(name)

    @hookimpl
    def hearshape_register_discretizations():
        return classes

    mod.hearshape_register_discretizations = hearshape_register_discretizations
    return mod


class Other(hearshape.Discretization):
    """A test discretization."""

    def assemble(self, shape):
        raise NotImplementedError


def test_builtins_come_through_the_hook():
    pm = build_plugin_manager(autoload=False)
    assert "hearshape.plugins.discretizations" in [name for name, _ in pm.list_name_plugin()]
    assert "hearshape.plugins.encoders" in [name for name, _ in pm.list_name_plugin()]
    reg = Registry.from_plugin_manager(pm)
    assert reg.names("discretization") == ["ContourLaplacian", "CubicFEM", "LinearFEM", "PlanarDomain", "PointCloudLaplacian"]
    assert reg.get("discretization", "CubicFEM") is CubicFEM


def test_a_registered_plugin_adds_components():
    pm = build_plugin_manager(autoload=False)
    pm.register(plugin("mine", [Other]))
    reg = Registry.from_plugin_manager(pm)
    assert reg.get("discretization", "Other") is Other
    assert ("discretization", "Other", __name__, "A test discretization.") in reg.rows("discretization")


def test_duplicate_names_raise_naming_both_modules():
    # made here, not at the module's top level: a second Discretization named LinearFEM that outlived
    # the test would make jsonargparse's class_path: LinearFEM ambiguous for every later test
    clash = type("LinearFEM", (Other,), {"__doc__": "A discretization that takes a built-in's name.", "__module__": __name__})
    pm = build_plugin_manager(autoload=False)
    pm.register(plugin("clash", [clash]))
    try:
        with pytest.raises(DuplicateComponentError, match=r"linear_fem\.LinearFEM and .*test_registry.*LinearFEM"):
            Registry.from_plugin_manager(pm).names("discretization")
    finally:  # jsonargparse skips <locals> classes: so it never finds this one among LinearFEMs while it lives on
        clash.__qualname__ = "test_duplicate_names_raise_naming_both_modules.<locals>.LinearFEM"


def test_registering_a_non_component_fails_naming_the_plugin():
    pm = build_plugin_manager(autoload=False)
    pm.register(plugin("broken", [dict]))
    with pytest.raises(HearshapeError, match="plugin broken registered <class 'dict'> as a discretization"):
        Registry.from_plugin_manager(pm).get("discretization", "LinearFEM")


def test_a_plugins_mistakes_in_what_it_registers_are_one_line_each():
    import torch

    from hearshape.nn import Encoder

    class NoAssemble(hearshape.Discretization):
        """Forgets assemble."""

    NoAssemble.__qualname__ = "NoAssemble"

    class Inside(Other):
        """Defined in a function: no import path."""

    class NoSizes(Encoder):
        """Built as NoSizes(n_vertices, latent_dim) by the model: this one cannot be."""

        def __init__(self, hidden=64):
            torch.nn.Module.__init__(self)

        def forward(self, x):
            return x

    NoSizes.__qualname__ = "NoSizes"  # at a module's top level, as a plugin would define it
    cases = {
        "a string": ("Other", "plugin 'p': its hook hearshape_register_discretizations returned 'Other'; expected a list of classes"),
        "abstract": ([NoAssemble], "registered the abstract class NoAssemble as a discretization: it does not define assemble"),
        "local": ([Inside], "a class defined inside a function: configs and checkpoints name a class by its import path"),
    }
    for what, (answer, said) in cases.items():
        pm = build_plugin_manager(autoload=False)
        pm.register(plugin("p", answer), name="p")
        with pytest.raises(HearshapeError) as err:
            Registry.from_plugin_manager(pm).names("discretization")
        assert said in str(err.value) and "HEARSHAPE_DISABLE_PLUGIN_AUTOLOAD=1" in str(err.value), (what, str(err.value))
    one = build_plugin_manager(autoload=False)
    one.register(plugin("p", Other), name="p")  # one class, not in a list: taken as a list of one
    assert Registry.from_plugin_manager(one).get("discretization", "Other") is Other
    with pytest.raises(HearshapeError, match=r"NoSizes as an encoder, but it cannot be called as NoSizes\(n_vertices, latent_dim\)"):
        Registry(build_plugin_manager(autoload=False)).add("encoder", NoSizes, plugin="p")

    class Required(Encoder):
        """Its own option is required: given by name after the two sizes, it builds."""

        def __init__(self, n_vertices, latent_dim, hidden):
            super().__init__(n_vertices, latent_dim)

        def forward(self, x):
            return x

    Required.__qualname__ = "Required"
    reg = Registry(build_plugin_manager(autoload=False))
    reg.add("encoder", Required, plugin="p")
    assert reg.get("encoder", "Required") is Required
    for cls in (NoAssemble, NoSizes, Required):  # back to <locals>, which jsonargparse's class lookup skips
        cls.__qualname__ = f"test_a_plugins_mistakes_in_what_it_registers_are_one_line_each.<locals>.{cls.__name__}"


def test_a_plugins_task_and_dataset_mistakes_are_one_line_that_names_them(caplog, tmp_path):
    """A plugin's task that raises, or returns no Result, and a dataset whose build raises, returns no
    Collection or a malformed one, ended in tracebacks; an untyped option took any string; a class
    without a docstring was listed with the base class's, its options titled by its repr in --help; n_vertices as a method failed in
    jsonargparse. Each is one line that names the class and its module, or a warning once."""
    import numpy as np

    from hearshape.data import Collection, ShapeDataModule
    from hearshape.task import Result, Task
    from hearshape.testing import icosphere

    class Loose(Task):
        command = "loose"
        needs_model = "none"

        def __init__(self, x=1, mode="dict"):
            self.x, self.mode = x, mode

        def __call__(self, model, shape):
            return {"dict": {"v": 1}, "none": None, "raise": 1 / (self.x - 1) if self.mode == "raise" else 0,
                    "fine": Result("Loose", info={"x": self.x})}[self.mode]

        @classmethod
        def add_inputs(cls, parser):
            pass

        @classmethod
        def inputs(cls, cfg, model):
            return ()

    # the command line parses it as that kind too (jsonargparse had read "Union[int, Untyped]" and passed any string)
    parser = Loose.parser()
    assert parser.parse_args(["--x", "3", "--out", "o.npz"]).x == 3
    with pytest.raises(Exception, match=r"\"x\":\s+Expected a <class 'int'>. Got value: abc"):
        parser.parse_args(["--x", "abc", "--out", "o.npz"])
    assert "Untyped" not in parser.format_help()
    assert "\nloose options:\n" in parser.format_help() and "<class" not in parser.format_help()  # not titled by repr
    Loose.__module__ = "my_plugin"
    mesh = icosphere(1)
    with pytest.raises(HearshapeError, match=r"^Loose \(my_plugin\): __call__ should return a hearshape.task.Result .*got a dict$"):
        Loose()(None, mesh)
    with pytest.raises(HearshapeError, match=r"got None \(no return\?\)$"):
        Loose(mode="none")(None, mesh)
    with pytest.raises(HearshapeError, match=r"^Loose \(my_plugin\) raised ZeroDivisionError in __call__: division by zero$") as err:
        Loose(mode="raise")(None, mesh)
    assert isinstance(err.value.__cause__, ZeroDivisionError)  # chained: the plugin's traceback stays in Python
    assert Loose(x=2.0, mode="fine")(None, mesh).info == {"x": 2.0}
    with pytest.raises(HearshapeError, match=r"^Loose: x should be an integer, as its default 1 is \(the option has no type hint\), got 'abc'$"):
        Loose(x="abc")
    reg = Registry(build_plugin_manager(autoload=False))
    with caplog.at_level("WARNING"):
        reg.add("task", Loose, plugin="my_plugin")
        reg.add("task", Loose, plugin="my_plugin")
    said = [r.getMessage() for r in caplog.records if "no type hint" in r.getMessage()]
    assert said == ["hearshape: warning: plugin my_plugin: Loose's options x, mode have no type hint: hearshape checks each as "
                    "the kind of its default, which a default of None tells nothing; "
                    "annotate them (for example x: int = 1)"], said
    assert ("task", "Loose", "my_plugin", "(no docstring)") in reg.rows("task")  # not Task's own first line

    class Blobs(ShapeDataModule):
        """Blobs that go wrong as asked."""

        def __init__(self, mode: str = "fine", **kwargs):
            self.mode = mode
            super().__init__(**kwargs)

        @property
        def n_vertices(self) -> int:
            return 42

        def build(self):
            s = icosphere(1)
            train = np.stack([s.verts * (1 + 0.1 * i) for i in range(6)])
            if self.mode == "raise":
                raise ValueError("cannot read my folder")
            return {"tuple": (train, train, s.faces), "list": Collection(faces=s.faces, train=list(train), test=train[:2]),
                    "faces": Collection(faces=s.faces + 100, train=train, test=train[:2]),
                    "flat": Collection(faces=s.faces, train=train.reshape(6, -1), test=train[:2]),
                    "fine": Collection(faces=s.faces, train=train, test=train[:2])}[self.mode]

    Blobs.__module__ = "my_plugin"
    said = {"raise": r"^Blobs \(my_plugin\) raised ValueError in build: cannot read my folder$",
            "tuple": r"^Blobs \(my_plugin\): build should return a hearshape.data.Collection .*got a tuple$",
            "list": r"^Blobs: the collection's train should be a NumPy array, got a list$",
            "faces": r"^Blobs: the template's face indices should lie in \[0, 41\] for its 42 vertices, got indices from 100 to 141$",
            "flat": r"^Blobs: train shapes should be \(n, V, 3\): n shapes of V vertices, got \(6, 126\)$"}
    for mode, message in said.items():
        with pytest.raises(HearshapeError, match=message):
            Blobs(mode=mode, k=4, discretization="LinearFEM", remesh=False, test_remeshers=[]).collection
    assert Blobs(k=4, remesh=False, test_remeshers=[]).collection.train.shape == (6, 42, 3)

    class Method(Blobs):
        """n_vertices as a method: the config links it as a number."""

        def n_vertices(self):
            return 42

    Method.__qualname__ = "Method"
    with pytest.raises(HearshapeError, match="whose n_vertices is a function: ShapeDataModule.n_vertices is a property"):
        reg.add("dataset", Method, plugin="my_plugin")


def test_a_plugins_untyped_dataset_option_is_parsed_as_its_defaults_kind(monkeypatch, caplog):
    """`hearshape fit --data Sized --data.init_args.size abc` took "abc" for an option `size=3` without a
    type hint (jsonargparse reads no hint as any value) and the dataset failed later, or trained on it.
    Registered, the option parses as an int on the command line and in config files, as in Python."""
    from jsonargparse import ArgumentParser

    from hearshape.data import ShapeDataModule

    module = types.ModuleType("my_sized_plugin")

    class Sized(ShapeDataModule):
        """Sized blobs."""

        def __init__(self, size=3, label="a", **kwargs):
            self.size, self.label = size, label
            super().__init__(**kwargs)

        @property
        def n_vertices(self) -> int:
            return 42

        def build(self):
            raise NotImplementedError

    Sized.__module__, Sized.__qualname__ = module.__name__, "Sized"
    module.Sized = Sized
    monkeypatch.setitem(sys.modules, module.__name__, module)
    with caplog.at_level("WARNING"):
        Registry(build_plugin_manager(autoload=False)).add("dataset", Sized, plugin="my_sized_plugin")
    assert any("size, label have no type hint" in r.getMessage() for r in caplog.records)
    parser = ArgumentParser(exit_on_error=False)
    parser.add_subclass_arguments(ShapeDataModule, "data")
    given = ["--data", "my_sized_plugin.Sized", "--data.k", "4"]
    cfg = parser.parse_args([*given, "--data.size", "5", "--data.label", "b"])
    assert cfg.data.init_args.size == 5 and cfg.data.init_args.label == "b"
    with pytest.raises(Exception, match=r"\"size\":\s+Expected a <class 'int'>. Got value: abc"):
        parser.parse_args([*given, "--data.size", "abc"])
    with pytest.raises(HearshapeError, match=r"^Sized: size should be an integer, as its default 3 is \(the option has no type hint\), got 'abc'$"):
        check_hints("Sized", Sized.__init__, {"size": "abc"})  # Python's check still reads the option as untyped


def test_a_misspelled_hook_fails_loudly(monkeypatch):
    mod = types.ModuleType("typo")

    @hookimpl
    def hearshape_register_discretisations():
        return []

    mod.hearshape_register_discretisations = hearshape_register_discretisations
    pm = pluggy.PluginManager("hearshape")
    from hearshape import hookspecs

    pm.add_hookspecs(hookspecs)
    pm.register(mod)
    with pytest.raises(pluggy.PluginValidationError, match="unknown hook"):
        pm.check_pending()


def test_autoload_can_be_disabled(monkeypatch):
    calls = []
    monkeypatch.setattr("hearshape.registry._load_entry_points", lambda pm: calls.append("hearshape"))
    build_plugin_manager()
    assert calls == ["hearshape"]
    monkeypatch.setenv("HEARSHAPE_DISABLE_PLUGIN_AUTOLOAD", "1")
    build_plugin_manager()
    assert calls == ["hearshape"]


def test_unknown_names_list_close_matches_and_everything():
    reg = hearshape.default_registry()
    with pytest.raises(UnknownComponentError) as info:
        reg.get("discretization", "CubicFem")
    msg = str(info.value)
    assert "Did you mean 'CubicFEM'?" in msg
    assert "ContourLaplacian, CubicFEM, LinearFEM, PlanarDomain, PointCloudLaplacian" in msg
    assert "entry-point group 'hearshape'" in msg
    with pytest.raises(UnknownComponentError, match="unknown kind 'decoders'; kinds are: discretization, encoder"):
        reg.names("decoders")


def test_create_passes_hyperparameters_and_checks_their_names():
    reg = hearshape.default_registry()
    disc = reg.create("discretization", "LinearFEM", mass="lumped")
    assert isinstance(disc, LinearFEM) and disc.options == {"mass": "lumped", "nonmanifold": "error"}
    assert repr(disc) == "LinearFEM(mass='lumped', nonmanifold='error')"
    with pytest.raises(UnknownComponentError, match=r"LinearFEM does not take \['mas'\].*options are \['mass', 'nonmanifold'\]"):
        reg.create("discretization", "LinearFEM", mas="lumped")
    # the type hints, as the command line checks them: a plugin's own `if not weight > 0` then reads a number
    from hearshape.errors import InvalidOptionError

    with pytest.raises(InvalidOptionError, match="LinearFEM: mass should be one of 'consistent', 'lumped', got 3"):
        reg.create("discretization", "LinearFEM", mass=3)
    with pytest.raises(InvalidOptionError, match="PointCloudLaplacian: n_neighbors should be an integer, got 'abc'"):
        reg.create("discretization", "PointCloudLaplacian", n_neighbors="abc")
    assert reg.create("discretization", "PointCloudLaplacian", mollify_factor=1).mollify_factor == 1  # an int is a number
    with pytest.raises(UnknownComponentError, match="a discretization's name should be a string .*got LinearFEM; a class is built by calling it"):
        reg.create("discretization", LinearFEM)


def test_kinds_load_lazily_so_spectra_never_import_torch():
    import subprocess
    import sys

    code = (
        "import sys, hearshape\n"
        "from hearshape.testing import icosphere\n"
        "hearshape.spectrum(icosphere(1), 'LinearFEM', k=3)\n"
        "assert 'torch' not in sys.modules, 'torch was imported'\n"
        "assert hearshape.default_registry().names('encoder') == ['MLPEncoder', 'PointNetEncoder']\n"
        "assert 'torch' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_documented_submodules_are_attributes_after_a_plain_import():
    import subprocess
    import sys

    code = (
        "import sys, hearshape\n"
        "assert 'hearshape.remesh' not in sys.modules and 'torch' not in sys.modules  # nothing imported before use\n"
        "assert hearshape.remesh.remesh.__name__ == 'remesh' and hearshape.tasks.Match.__name__ == 'Match'\n"
        "ns = {}\n"
        "exec('from hearshape.tasks import *', ns)\n"
        "assert {'Match', 'Recover', 'SuperResolution'} <= set(ns), sorted(ns)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_default_registry_is_built_once():
    assert hearshape.default_registry() is hearshape.default_registry()


def test_every_parameter_help_carries_its_whole_docstring_description():
    """The help of every option the CLI builds from a docstring (a task's subcommand; a component's
    or data module's arguments under ``fit``, which jsonargparse reads) holds the whole description
    of its ``Parameters`` entry, first line included."""
    import inspect

    from jsonargparse import ArgumentParser

    from hearshape.autoencoder import SpectralAutoencoder
    from hearshape.data import ShapeDataModule
    from hearshape.task import Task, _docstring_parts

    registry = hearshape.default_registry()
    classes = {registry.get(kind, name) for kind in registry.kinds() for name in registry.names(kind)} | {ShapeDataModule, SpectralAutoencoder}
    checked = 0
    for cls in sorted(classes, key=lambda c: c.__qualname__):
        _, documented = _docstring_parts(cls)
        if not documented:
            continue
        if issubclass(cls, Task):
            parser = cls.parser()
        else:
            parser = ArgumentParser(exit_on_error=False)
            parser.add_class_arguments(cls, nested_key=None, fail_untyped=False, skip={"model"} if cls is ShapeDataModule else None)
        helps = {a.dest: " ".join((a.help or "").split()) for a in parser._actions}
        for name, text in documented.items():
            if name in helps and name in inspect.signature(cls.__init__).parameters:
                assert helps[name].startswith(" ".join(text.split())[:60]), f"{cls.__name__}.{name}: {helps[name]!r} for {text!r}"
                checked += 1
    assert checked > 80, checked


def test_every_option_a_user_sets_has_its_own_help():
    """Every parameter of a registered dataset, discretization and task, and of the training module,
    has its own ``Parameters`` entry: an entry that names several (``n_train, n_test : ...``) gave
    none of them a line in ``--help`` (jsonargparse reads the pair as one name). The networks' sizes,
    which the model binds, are not options."""
    import inspect

    from hearshape.autoencoder import SpectralAutoencoder
    from hearshape.data import ShapeDataModule
    from hearshape.task import _docstring_parts

    registry = hearshape.default_registry()
    bound = {"encoder", "decoder", "mapper"}  # (n_vertices, latent_dim) and (in_features, out_features): the model's to give
    classes = {registry.get(kind, name) for kind in registry.kinds() if kind not in bound for name in registry.names(kind)}
    missing = {}
    for cls in sorted(classes | {ShapeDataModule, SpectralAutoencoder}, key=lambda c: c.__qualname__):
        _, documented = _docstring_parts(cls)
        params = [p for p, v in inspect.signature(cls.__init__).parameters.items()
                  if p != "self" and v.kind not in (v.VAR_KEYWORD, v.VAR_POSITIONAL)]
        if params and not documented:
            missing[cls.__name__] = "no Parameters section"
        elif [p for p in params if p not in documented]:
            missing[cls.__name__] = [p for p in params if p not in documented]
    assert not missing, missing


def test_a_task_that_takes_a_taken_subcommand_name_names_both(monkeypatch):
    from hearshape import cli
    from hearshape.plugins.tasks.recover import Recover

    class Shift(Recover):
        """A plugin's task that asks for the name of a built-in one."""

    reg = Registry(build_plugin_manager(autoload=False))
    reg.add("task", Shift, plugin="mine")
    monkeypatch.setattr(cli, "default_registry", lambda: reg)
    with pytest.raises(HearshapeError) as err:
        cli.tasks()
    said = str(err.value)
    assert said.startswith(f"task {__name__}.test_a_task_that_takes_a_taken_subcommand_name_names_both.<locals>.Shift of plugin "
                           "'mine' takes the subcommand name 'recover', which hearshape's task "
                           "hearshape.plugins.tasks.recover.Recover has; give it another command; "), said
    assert "HEARSHAPE_DISABLE_PLUGIN_AUTOLOAD=1" in said, said
