"""The ``semgrasp-env`` command line.

Each subcommand lives in its own module of this package and exposes
``register(subparsers)``, which adds its parser and sets ``run(args) -> int`` as the
handler. Heavy imports (mujoco, torch) stay inside the handlers so ``--help`` is fast.

Exit codes:
    0: success.
    1: the command ran but some entries were rejected (the rest processed) or its check
       failed (e.g. a demo whose grasp did not hold).
    2: bad usage or bad input (a message names what is wrong and the fix).
    130: interrupted (Ctrl-C); work already written is kept.
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence

from semgrasp_env import __version__
from semgrasp_env.cli import (
    annotate,
    dataset,
    demo,
    distil,
    imports,
    objects,
    retarget,
    score,
    synthesize,
    train,
)
from semgrasp_env.errors import SemGraspError

__all__ = ["EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_OK", "main"]

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130

# One module per subcommand; add new ones here.
_SUBCOMMANDS = (
    demo,
    objects,
    imports,
    retarget,
    score,
    synthesize,
    annotate,
    dataset,
    train,
    distil,
)


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="semgrasp-env",
        description=(
            "Does a generated human grasp hold? Put MANO grasps into MuJoCo physics "
            "(a MANO-like or Shadow hand), lift the object 10 cm and score the result."
        ),
        epilog=(
            "Exit codes: 0 ok, 1 some entries rejected (the rest processed) or a check "
            "failed, 2 bad usage or input, 130 interrupted."
        ),
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in _SUBCOMMANDS:
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI and return its exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    previous_hook = sys.unraisablehook
    sys.unraisablehook = _interrupt_again(previous_hook)
    try:
        return int(args.run(args))
    except SemGraspError as exc:
        print(f"semgrasp-env {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # a file the command reads or writes: one line, not a traceback
        print(f"semgrasp-env {args.command}: error: {_os_error(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        # The command has cleaned up; a second Ctrl-C while the interpreter shuts down
        # would otherwise end it by SIGINT (exit -2) instead of 130.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        print(f"semgrasp-env {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        sys.unraisablehook = previous_hook


def _interrupt_again(previous):
    """An unraisable hook for a command's run: a Ctrl-C that lands where Python cannot
    raise it (a weakref callback of the import system, a ``__del__``) is not printed as
    "Exception ignored ... KeyboardInterrupt" and lost, but delivered again, to be raised
    where the command handles it; anything else goes to ``previous``."""
    import _thread
    import threading

    def deliver() -> None:
        # Raised in the main thread at its next bytecode, which must not be this hook's
        # (an exception there is unraisable too): hence from another thread, a moment
        # later. Nothing happens if SIGINT is ignored by then (the command ended).
        threading.Event().wait(_REDELIVER_S)
        _thread.interrupt_main(signal.SIGINT)

    def hook(unraisable) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            threading.Thread(target=deliver, name="semgrasp-ctrl-c", daemon=True).start()
            return
        previous(unraisable)

    return hook


#: How long after an unraisable Ctrl-C it is delivered again (s).
_REDELIVER_S = 0.05


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _os_error(exc: OSError) -> str:
    """``path: meaning (ERRNO)``, e.g. ``out/summary.json: No space left on device (ENOSPC)``."""
    import errno
    import os

    meaning = exc.strerror or (os.strerror(exc.errno) if exc.errno else str(exc))
    name = errno.errorcode.get(exc.errno or -1)
    text = f"{meaning} ({name})" if name else meaning or type(exc).__name__
    return f"{exc.filename}: {text}" if exc.filename is not None else text


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
