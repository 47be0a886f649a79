"""What the subcommands share: argument spellings, grasp-file names, partial-file reports,
and the translation of library messages into the CLI's spelling.

Spellings every subcommand uses:

- ``GRASPS`` (positional or ``--grasps``): a grasp file or a bundled set's name
  (``default``, ``train``, ``heldout``), resolved by :func:`semgrasp_env.paths.grasp_file`.
- ``--no-progress``: no progress bar (``--quiet``, the older spelling, is a hidden alias).
- ``--pictures N``: :data:`DEFAULT_PICTURES` grasps per hand rendered in a report.
"""

from __future__ import annotations

import argparse
import functools
import re
import sys
import textwrap
from collections.abc import Callable, Sequence

from semgrasp_env.errors import SemGraspError

__all__ = [
    "DEFAULT_PICTURES",
    "EXIT_PARTIAL",
    "GRASPS_HELP",
    "CLIError",
    "HelpFormatter",
    "add_no_progress",
    "cli_spelling",
    "exit_codes_epilog",
    "handler",
    "load_valid_grasps",
    "report_rejected",
]

#: Grasps per hand rendered in a scoring report (``score`` and ``demo``).
DEFAULT_PICTURES = 4

#: Exit code of a command that processed the valid entries of a file and rejected others.
EXIT_PARTIAL = 1

GRASPS_HELP = (
    "grasp file (.npz, .json or .jsonl) or the name of a bundled set: default, train, heldout"
)


def add_no_progress(parser: argparse.ArgumentParser) -> None:
    """Add ``--no-progress`` (and the hidden alias ``--quiet``) as ``args.no_progress``."""
    parser.add_argument(
        "--no-progress", dest="no_progress", action="store_true", help="no progress bar"
    )
    parser.add_argument("--quiet", dest="no_progress", action="store_true", help=argparse.SUPPRESS)


def load_valid_grasps(name_or_path: str, *, what: str = "GRASPS"):
    """Load the valid entries of a grasp file (or bundled set) and the rejected ones.

    Returns:
        A :class:`semgrasp_env.grasp_io.GraspLoad` (``.grasps``, ``.rejected``).

    Raises:
        GraspFileError: The file cannot be read, or none of its entries is valid (the
            message lists the first reasons).
    """
    from semgrasp_env.errors import GraspFileError
    from semgrasp_env.grasp_io import load_grasps_partial
    from semgrasp_env.paths import grasp_file

    path = grasp_file(name_or_path)
    loaded = load_grasps_partial(path)
    if not loaded.grasps:
        if not loaded.rejected:
            raise GraspFileError(f"{what} {name_or_path}: the file holds no grasps")
        reasons = "; ".join(r.reason for r in loaded.rejected[:3])
        more = f" (and {len(loaded.rejected) - 3} more)" if len(loaded.rejected) > 3 else ""
        raise GraspFileError(
            f"{what} {name_or_path}: none of its {len(loaded.rejected)} entries is valid: "
            f"{reasons}{more}"
        )
    return loaded


def report_rejected(rejected: Sequence, total: int, *, file=None, shown: int = 10) -> None:
    """Print the rejected entries of a file (entry, id, reason), at most ``shown`` of them."""
    if not rejected:
        return
    file = file or sys.stderr
    print(f"rejected {len(rejected)} of {total} entries (not processed):", file=file)
    for r in rejected[:shown]:
        if r.entry is None or r.entry < 0:  # known by id only
            where = f"grasp {r.id}"
        else:
            where = f"entry {r.entry}" + (f" ({r.id})" if r.id is not None else "")
        print(f"  {where}: {cli_spelling(r.reason)}", file=file)
    if len(rejected) > shown:
        print(f"  ... and {len(rejected) - shown} more", file=file)


# Library messages name Python keywords; the CLI names its flags. Each rule: a pattern, the
# flag the rule needs, the replacement where the command has that flag, and the replacement
# elsewhere (None: keep the message).
_SCALE = r"(?P<value>[0-9][0-9.eE+-]*)"
_RULES: tuple[tuple[str, str | None, str, str | None], ...] = (
    (
        r"pass overwrite=True \(CLI: --force\) to replace it",
        "--force",
        "use --force to replace it",
        None,
    ),
    (r"pass overwrite=True", "--force", "use --force", None),
    (
        rf"\buse (?P<eg>e\.g\. )?scale={_SCALE}",
        "--scale",
        r"use \g<eg>--scale \g<value>",
        r"register the mesh with `semgrasp-env objects add MESH --name NAME --scale \g<value>` "
        "and name it instead",
    ),
    (
        r"pass another --out folder, or delete that one to start over",
        "--force",
        "pass another --out folder, or --force to empty that one and start over",
        None,
    ),
    (r"; load_grasps_partial\(\) loads the valid ones", None, "", ""),
)


def cli_spelling(message: str, flags: Sequence[str] = ()) -> str:
    """Rewrite a library message in the CLI's spelling for a command with ``flags``.

    >>> cli_spelling("pass overwrite=True (CLI: --force) to replace it", ["--force"])
    'use --force to replace it'
    >>> cli_spelling("if the file is in millimetres use scale=0.001", ["--scale"])
    'if the file is in millimetres use --scale 0.001'
    >>> cli_spelling("RetargetConfig.max_iterations must be >= 1", ["--max-iterations"])
    '--max-iterations must be >= 1'
    """
    for pattern, flag, here, elsewhere in _RULES:
        replacement = here if flag is None or flag in flags else elsewhere
        if replacement is not None:
            message = re.sub(pattern, replacement, message)
    # A keyword with an underscore that is also one of the command's flags: its flag
    # (``RetargetConfig.max_iterations`` -> ``--max-iterations``).
    for flag in flags:
        keyword = flag.removeprefix("--").replace("-", "_")
        if flag.startswith("--") and "_" in keyword:
            message = re.sub(rf"(?<![\w-])(?:[A-Z]\w*\.)?{keyword}\b", flag, message)
    return message


class HelpFormatter(argparse.HelpFormatter):
    """argparse's formatter, but lines of a description or epilog that start with a space
    are kept as written (the exit-code tables); the other lines are wrapped as usual."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        return "\n".join(
            indent + line
            if not line or line.startswith(" ")
            else super(HelpFormatter, self)._fill_text(line, width, indent)
            for line in text.split("\n")
        )


def exit_codes_epilog(codes: dict[int, str], width: int = 78) -> str:
    """An epilog listing exit codes, one per item, wrapped with a hanging indent."""
    lines = ["exit codes:"]
    for code, meaning in codes.items():
        lines += textwrap.wrap(
            meaning, width, initial_indent=f"  {code:<4} ", subsequent_indent=" " * 7
        )
    return "\n".join(lines)


class CLIError(SemGraspError):
    """A library error whose message was rewritten in the CLI's spelling."""


def handler(run: Callable[[argparse.Namespace], int], parser: argparse.ArgumentParser):
    """Wrap a subcommand's ``run`` so its errors speak the CLI's spelling (``--scale``,
    ``--force``) instead of Python's, for the flags that ``parser`` has.

    Use as ``parser.set_defaults(run=handler(run, parser))``; the top-level ``main``
    prints the message and exits 2 as for any :class:`SemGraspError`.
    """

    @functools.wraps(run)
    def wrapped(args: argparse.Namespace) -> int:
        try:
            return run(args)
        except SemGraspError as exc:
            flags = [f for action in parser._actions for f in action.option_strings]
            message = cli_spelling(str(exc), flags)
            if message == str(exc):
                raise
            raise CLIError(message) from exc

    return wrapped
