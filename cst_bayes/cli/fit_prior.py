"""``cst-bayes fit-prior``: fit hyperparameters to demonstrations by empirical Bayes.

Usage::

    cst-bayes fit-prior DEMO [DEMO ...] --config CFG.toml [--out FITTED.toml|-]
                        [--params sigma2_v,beta_v] [--quiet]

The options named by ``--params`` (default: those the config sets to ``"auto"``, else the
noise prior ``sigma2_v, beta_v``) are fitted by maximising the exact marginal likelihood of all
the demonstrations together (:func:`cst_bayes.fit_hyperparameters`). The config with the fitted
values goes to ``--out`` (default: stdout), headed by comment lines that record the fit; the
summary goes to stdout after a file is written, to stderr when the config went to stdout.
"""

from __future__ import annotations

import argparse
import sys

from cst_bayes.cli.options import STDOUT, add_command, add_config, add_quiet

__all__ = ["register", "header"]

EXAMPLES = [
    ("fit the noise prior of the Nile series, the fitted config on stdout",
     "cst-bayes fit-prior notebooks/data/nile.csv --config notebooks/data/nile.toml"),
    ("fit the noise prior and the expected segment length into a file",
     "cst-bayes fit-prior notebooks/data/nile.csv --config notebooks/data/nile.toml "
     "--params sigma2_v,beta_v,expected_length --out fitted.toml"),
]


def header(fit, files: list[str]) -> str:
    """Comment lines recording a fit: the files, the evidence, each value and its spread."""
    lines = [f"# fitted by cst-bayes fit-prior on {', '.join(files)}",
             f"# log marginal likelihood {fit.log_evidence:.4f}"
             + ("" if fit.start_log_evidence is None else
                f" (the config's own values: {fit.start_log_evidence:.4f})")]
    for n in fit.names:
        note = " (at a bound of the search)" if n in fit.at_bound else ""
        lines.append(f"# {n} = {fit.values[n]:.6g}, log-scale sd {fit.log_sd[n]:.3g}{note}")
    return "\n".join(lines) + "\n"


def _fit_prior(args: argparse.Namespace) -> int:
    from cst_bayes.config import CSTConfig
    from cst_bayes.hyperparameters import fit_hyperparameters
    from cst_bayes.output import atomic_write, check_output_path

    out = None if args.out == STDOUT else check_output_path(args.out, (".toml",))
    config = CSTConfig.from_toml(args.config)
    params = None if args.params is None else tuple(
        p.strip() for p in args.params.split(",") if p.strip())
    demos = [config.load_demonstration(path) for path in args.demos]
    library = config.build_library()
    for d in demos:
        library.validate(d)
    fit = fit_hyperparameters(demos, config, params=params)
    text = header(fit, args.demos) + fit.config.to_toml()
    if out is None:
        sys.stdout.write(text)
        sys.stdout.flush()
    else:
        atomic_write(out, text)
    if not args.quiet:
        stream = sys.stderr if out is None else sys.stdout
        for n in fit.names:
            bound = "  (at a bound: the evidence still rises there)" if n in fit.at_bound else ""
            print(f"{n:>16} = {fit.values[n]:.6g}   log-scale sd {fit.log_sd[n]:.3g}{bound}",
                  file=stream)
        gain = ("" if fit.start_log_evidence is None else
                f"; {fit.log_evidence - fit.start_log_evidence:+.2f} over the config's values")
        print(f"log marginal likelihood {fit.log_evidence:.4f}{gain} "
              f"({fit.evaluations} evaluations)", file=stream)
        if out is not None:
            print(f"wrote {out}", file=stream)
    return 0


def register(subparsers) -> None:
    """Add the ``fit-prior`` subcommand (the ``cst_bayes.commands`` entry ``fit-prior``)."""
    p = add_command(
        subparsers, "fit-prior", help="fit the noise prior (and other settings) to demonstrations",
        description="""Fit hyperparameters by empirical Bayes: the values that maximise the exact
        marginal likelihood of the demonstrations (summed over every segmentation) under the
        config's abstractions and model. The config with the fitted values is written as TOML to
        --out (default: stdout), headed by comments that record the fit. Bad input: status 2, one
        line on stderr, nothing written.""",
        examples=EXAMPLES)
    p.add_argument("demos", metavar="DEMO", nargs="+",
                   help="demonstrations (CSV or Parquet); they share the fitted values")
    add_config(p)
    p.add_argument("--params", metavar="NAMES",
                   help="comma-separated options to fit: sigma2_v, beta_v, delta, "
                        "expected_length (default: the config's \"auto\" options, else "
                        "sigma2_v,beta_v)")
    p.add_argument("--out", default=STDOUT, metavar="FITTED.toml",
                   help="write the fitted config to this file; '-' prints it on stdout "
                        "(the default)")
    add_quiet(p)
    p.set_defaults(func=_fit_prior)
