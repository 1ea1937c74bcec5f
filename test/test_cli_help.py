"""Every option of every `rlga` subcommand has help text, and the help shows its default."""

from __future__ import annotations

import argparse

from rlga_ros.cli import build_parser


def _parsers(p: argparse.ArgumentParser, path=("rlga",)):
    yield path, p
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sp in a.choices.items():
                yield from _parsers(sp, path + (name,))


def test_every_option_has_help_and_shows_its_default():
    missing, no_default = [], []
    for path, p in _parsers(build_parser()):
        if len(path) > 1 and not issubclass(p.formatter_class, argparse.ArgumentDefaultsHelpFormatter):
            no_default.append(" ".join(path))
        for a in p._actions:
            if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            if not (a.help or "").strip():
                missing.append(f"{' '.join(path)} {'/'.join(a.option_strings) or a.dest}")
    assert not missing, "options without help:\n" + "\n".join(missing)
    assert not no_default, "subcommands whose help does not show defaults: " + ", ".join(no_default)


def test_help_names_units():
    text = {" ".join(path): " ".join(p.format_help().split()) for path, p in _parsers(build_parser())}
    assert "(default: 120.0)" in text["rlga seeds"] and "robot minutes" in text["rlga seeds"]
    assert "[s]" in text["rlga launch"] and "(default: lockstep)" in text["rlga launch"]
    assert "robot minutes" in text["rlga learn"] and "[steps]" in text["rlga evaluate"]


def test_every_subcommand_dispatches_to_a_function_that_exists():
    """cli.py is parser + dispatch: each (sub-)subcommand's ``func`` names a module function that imports."""
    import importlib

    leaves = [
        (path, p)
        for path, p in _parsers(build_parser())
        if len(path) > 1 and not any(isinstance(a, argparse._SubParsersAction) for a in p._actions)
    ]
    assert len(leaves) > 15
    for path, p in leaves:
        func = p.get_default("func")
        assert func is not None, f"{' '.join(path)}: no set_defaults(func=...)"
        module = importlib.import_module(f".{func.module}", "rlga_ros")
        assert callable(getattr(module, func.function, None)), f"{' '.join(path)}: {func.module}:{func.function}"
