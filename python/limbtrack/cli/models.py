"""``limbtrack models``: the builtin models, and any model as TOML."""

from __future__ import annotations

import argparse

from limbtrack.cli.common import command


def add_parser(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``models``."""
    mod = command(
        commands,
        "models",
        help="list the builtin models or print one",
        description=("List the builtin models, or print a model as TOML, a starting point "
        "for a model of one's own."),
        epilog="examples:\n  limbtrack models\n  limbtrack models list\n"
        "  limbtrack models show arm5 > my_arm.toml",
    )
    mod.set_defaults(run=_models_list)
    mod_commands = mod.add_subparsers(dest="models_command", metavar="COMMAND")
    listing = command(mod_commands, "list", help="list the builtin models, as "
                      "'limbtrack models' alone does",
                      description="List the builtin models: their joints and sensors.")
    listing.set_defaults(run=_models_list)
    show = command(mod_commands, "show", help="print a model as TOML",
                   description="Print a model as TOML.")
    show.add_argument("model", metavar="NAME|FILE.toml", help="builtin name or TOML file")
    show.set_defaults(run=_models_show)


def _models_list(args: argparse.Namespace) -> int:
    from limbtrack.body.model import load_model, model_names

    for name in model_names():
        model = load_model(name)
        sensors = ", ".join(
            f"{s} ({'+'.join(model.channels(s))})" for s in model.sensor_names
        )
        print(f"{name}\t{model.n_joints} joints; sensors: {sensors}")
    return 0


def _models_show(args: argparse.Namespace) -> int:
    from limbtrack.body.model import load_model
    from limbtrack.io.streams import stdout_stream

    stdout_stream().write(load_model(args.model).to_toml())
    return 0
