"""Docs that cannot drift: hooks, components and presets must be documented, presets must parse."""

import inspect
from pathlib import Path

import pytest

import hearshape
from hearshape import hookspecs
from hearshape.cli import SUBCOMMANDS
from hearshape.registry import load_presets

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def hook_names():
    return [n for n, f in inspect.getmembers(hookspecs, inspect.isfunction) if n.startswith("hearshape_")]


def test_every_hook_is_documented():
    text = (DOCS / "hooks.md").read_text()
    assert hook_names(), "no hookspecs found"
    for name in hook_names():
        assert f"`{name}`" in text, f"docs/hooks.md does not document {name}"
        assert inspect.getdoc(getattr(hookspecs, name)), f"{name} has no docstring"


def test_every_registered_component_is_documented():
    registry_doc = (DOCS / "registry.md").read_text()
    reg = hearshape.default_registry()
    for kind in reg.kinds():
        for name in reg.names(kind):
            cls = reg.get(kind, name)
            if not cls.__module__.startswith("hearshape."):
                continue  # a third-party plugin installed here documents itself
            assert f"`{name}`" in registry_doc, f"docs/registry.md does not list the {kind} {name}"
            assert inspect.getdoc(cls), f"{name} has no docstring"
    disc_doc = (DOCS / "discretizations.md").read_text()
    for name in reg.names("discretization"):
        if reg.get("discretization", name).__module__.startswith("hearshape."):
            assert f"`{name}`" in disc_doc


PRESETS = load_presets()


@pytest.mark.parametrize("name", sorted(n for n, p in PRESETS.items() if p["command"] in SUBCOMMANDS))
def test_every_spectrum_preset_parses_and_instantiates_with_the_cli_parser(name):
    preset = PRESETS[name]
    assert preset["command"] in SUBCOMMANDS
    parser = SUBCOMMANDS[preset["command"]][0]()
    cfg = parser.parse_object({**preset["config"], "paths": ["shape.ply"]})
    init = parser.instantiate(cfg)
    disc = init.discretization
    assert isinstance(disc, hearshape.Discretization)
    want = preset["config"]["discretization"]
    assert disc.name == want["class_path"]
    for key, value in (want.get("init_args") or {}).items():
        assert disc.options[key] == value
    assert f"`{name}`" in (DOCS / "registry.md").read_text(), f"docs/registry.md does not list preset {name}"


def test_readme_names_the_two_setup_commands():
    text = (ROOT / "README.md").read_text()
    assert "make demo" in text and "make test" in text
