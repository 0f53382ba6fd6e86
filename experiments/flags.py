"""The command line's shared flags, each declared once.

A command takes exactly the flags it honours, by name (``add_flags``); its
own options stay with it. ``tests/test_readme.py`` derives the README's
flag table from the parsers.
"""

from pathlib import Path


def tls_file_flag(what: str) -> tuple[dict, str]:
    """A ``--tls-*`` flag: a file of the client's TLS set-up."""
    return (
        {"type": Path, "metavar": "FILE"},
        f"with --scheduler tls://...: {what} (default: Dask's configuration,"
        " distributed.comm.tls)",
    )


#: A sweep or study of more cases is refused unless --max-cases says more.
DEFAULT_MAX_CASES = 10_000

#: Every shared flag: name -> (argparse keyword arguments, its help).
FLAGS = {
    "scenario": (
        {"type": Path, "metavar": "FILE"},
        "scenario YAML file (default: the Sec. V beam of"
        " examples/scenarios/sec_v_beam.yaml)",
    ),
    "duration": (
        {"type": float, "metavar": "S"},
        "simulated seconds per case (default: the scenario's, 5 s)",
    ),
    "log-period": (
        {"type": float, "metavar": "S"},
        "logger sampling period (default: the scenario's, 0.01 s)",
    ),
    "control-period": (
        {"type": float, "metavar": "S"},
        "the controllers' period, a whole number of plant steps (default: the"
        " scenario's; not set there: the plant's step, 0.001 s)",
    ),
    "out": ({"type": Path, "metavar": "DIR"}, "output folder"),
    "no-html": ({"action": "store_true"}, "write no Meshcat replay (.html)"),
    "no-plots": ({"action": "store_true"}, "write no plots (.png)"),
    "beta": (
        {"type": float, "nargs": "+", "metavar": "B"},
        "load shares, one per arm, summing to 1: the strategy's beta (default:"
        " the scenario's; not set there: zero-offset weights)",
    ),
    "lam": (
        {"type": float, "nargs": "+", "metavar": "L"},
        "compensation weights, one per arm, summing to 1; needs --beta"
        " (default: lambda = beta)",
    ),
    "trials": ({"type": int, "metavar": "K"}, "error draws per case"),
    "seed": ({"type": int, "metavar": "S"}, "seed of the draws"),
    "workers": (
        {"type": int, "metavar": "N"},
        "local worker processes (default: one per core; 1: in this process,"
        " without Dask)",
    ),
    "scheduler": (
        {"metavar": "ADDRESS"},
        "an existing Dask scheduler, e.g. tcp://HOST:8786 (default: a local cluster)",
    ),
    "resume": ({"action": "store_true"}, "run only the cases with no result"),
    "max-cases": (
        {"type": int, "metavar": "N", "default": DEFAULT_MAX_CASES},
        "refuse to run more cases than this",
    ),
    "tls-ca-file": tls_file_flag(
        "the certificate authority that signed the scheduler's"
    ),
    "tls-cert": tls_file_flag("this client's certificate"),
    "tls-key": tls_file_flag("this client's private key"),
    "lcm-url": (
        {"required": True, "metavar": "URL"},
        "the LCM bus: tcpq://HOST:PORT (LCM's TCP hub), udpm://GROUP:PORT (a lab"
        " network) or memq:// (required: no default)",
    ),
}

#: The flags of the commands that simulate cases.
CASE_FLAGS = (
    "scenario", "duration", "log-period", "control-period", "out", "no-html",
    "no-plots",
)  # fmt: skip
#: The flags of the commands that run on the sweep engine.
ENGINE_FLAGS = (
    "out",
    "workers",
    "scheduler",
    "resume",
    "max-cases",
    "no-plots",
    "tls-ca-file",
    "tls-cert",
    "tls-key",
)


def add_flags(parser, *names: str, help: dict | None = None, **defaults) -> None:
    """Adds each shared flag of ``names`` to ``parser``; ``help`` replaces a
    flag's help text (name -> text), ``defaults`` sets defaults by
    destination (``out=Path(...)``)."""
    for name in names:
        options, text = FLAGS[name]
        destination = name.replace("-", "_")
        extra = {"default": defaults[destination]} if destination in defaults else {}
        parser.add_argument(
            f"--{name}", **options, **extra, help=(help or {}).get(name, text)
        )
