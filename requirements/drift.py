"""Print how the installed packages differ from the lock (``requirements/lock.txt``).

``make test-latest`` runs it before the suite, so a failure there comes with the list of
packages that moved. Exit status 0 either way: drift is information, the suite decides.

Usage: python requirements/drift.py [LOCK]
"""

from __future__ import annotations

import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from packaging.utils import canonicalize_name


def read_lock(path: Path) -> dict[str, str]:
    """Package name (canonical) -> exact version, from a ``name==version`` file."""
    pins = {}
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if "==" in line:
            name, ver = line.split("==", 1)
            pins[canonicalize_name(name)] = ver.strip()
    return pins


def drift(pins: dict[str, str]) -> list[tuple[str, str, str]]:
    """(name, locked, installed) for every locked package installed at another version."""
    out = []
    for name, locked in sorted(pins.items()):
        try:
            installed = version(name).split("+", 1)[0]
        except PackageNotFoundError:
            installed = "not installed"
        if installed != locked:
            out.append((name, locked, installed))
    return out


def main(argv: list[str]) -> int:
    lock = Path(argv[0] if argv else Path(__file__).with_name("lock.txt"))
    moved = drift(read_lock(lock))
    if not moved:
        print(f"every package matches {lock}")
        return 0
    print(f"{len(moved)} package(s) differ from {lock}:")
    for name, locked, installed in moved:
        print(f"  {name:28s} locked {locked:14s} installed {installed}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
