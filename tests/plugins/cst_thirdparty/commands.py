"""A third-party ``cst-bayes`` subcommand (``cst_bayes.commands``): ``cst-bayes describe``.

It speaks the built-in commands' vocabulary through :mod:`cst_bayes.cli.options`
(``add_command`` gives it an ``Examples:`` epilog, ``add_config`` the ``--config`` option).

It prints a banner on import, as a C extension would (pybullet does): ``cst-bayes`` keeps it off
stdout, so the JSON this command prints stays clean.
"""

import json
import os

os.write(1, b"banner from a C extension\n")


def _describe(args):
    from cst_bayes import CSTConfig, plugins
    from cst_bayes.errors import ConfigError

    config = CSTConfig.from_toml(args.config)
    if args.group not in plugins.GROUPS:
        raise ConfigError(f"--group must be one of {list(plugins.GROUPS)}, got {args.group!r}")
    print(json.dumps({"abstractions": [a["name"] for a in config.abstractions],
                      "installed": plugins.names(args.group)}))


def register(subparsers):
    from cst_bayes.cli.options import add_command, add_config

    p = add_command(
        subparsers, "describe", help="list a config's abstractions and a plugin group",
        description="Print, as JSON, the names of a config's abstractions and the plugins "
                    "installed in one entry-point group.",
        examples=[("the abstractions of the Pinball config and the installed resamplers",
                   "cst-bayes describe --config notebooks/data/pinball.toml "
                   "--group cst_bayes.resamplers")])
    add_config(p)
    p.add_argument("--group", default="cst_bayes.abstractions",
                   help="an entry-point group (default cst_bayes.abstractions)")
    p.set_defaults(func=_describe)
