"""``rig model scaled|full``: FRFs and predicted PSDs of the scale or the full-scale model.

The two targets live in ``rig/cmd_model_scaled.py`` and ``rig/cmd_model_full.py``; each
exposes ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``.
"""
from __future__ import annotations

import importlib

NAME = "model"
HELP = "Frequency responses and predicted PSDs of the scale model or the full-scale vehicle."
TARGETS = {"scaled": "rig.cmd_model_scaled", "full": "rig.cmd_model_full"}


def add_arguments(parser) -> None:
    sub = parser.add_subparsers(dest="target", metavar="TARGET", required=True)
    for target, module_name in TARGETS.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            continue
        p = sub.add_parser(target, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_target_run=module.run)


def run(args) -> int:
    return args._target_run(args)
