"""Write constraints.txt: every package that `pip install -e '.[all]'` installed in this environment, pinned.

The pins are what this environment holds, so run it only in an environment whose checks and suite passed
(tools/refresh_pins.sh does exactly that). Each line says which packages need it (`# via`), the way pip-compile
writes a lock, so tests/test_pins.py can tell, from the two files alone, whether pyproject.toml and the lock agree.

Usage: python tools/pins.py [--out constraints.txt] [--sync-pyproject]   write the lock (and the exact tool pins)
       python tools/pins.py --check                                         say where pyproject and the lock disagree
"""

from __future__ import annotations

import argparse
import re
import sys
import tomllib
from collections import defaultdict
from importlib import metadata
from pathlib import Path

from packaging.markers import default_environment
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import InvalidVersion, Version

PROJECT = "dsecmod"
ROOT = Path(__file__).resolve().parents[1]
HEADER = """\
# The versions CI checked: pass with -c to every install (the README's two commands and .ci/run do).
# Made by tools/pins.py in an environment that passed the checks and the suite; tools/refresh_pins.sh moves them
# forward (CONTRIBUTING.md). Each line names what needs it; 'dsecmod' means pyproject.toml asks for it directly.
"""


def _requirements(dist: metadata.Distribution, extras: set[str]) -> list[Requirement]:
    """The requirements of `dist` that apply here with `extras` chosen (markers evaluated)."""
    chosen = []
    environment: dict[str, str] = dict(default_environment())
    for text in dist.requires or []:
        requirement = Requirement(text)
        if requirement.marker is None:
            chosen.append(requirement)
            continue
        if any(requirement.marker.evaluate({**environment, "extra": e}) for e in extras or {""}):
            chosen.append(requirement)
    return chosen


def dependency_closure() -> dict[str, set[str]]:
    """Installed package name -> the names of the packages that require it, walking from dsecmod[all]."""
    needed_by: dict[str, set[str]] = defaultdict(set)
    queue: list[tuple[str, frozenset[str]]] = [(PROJECT, frozenset({"all"}))]
    seen: set[tuple[str, frozenset[str]]] = set()
    while queue:
        name, extras = queue.pop()
        if (name, extras) in seen:
            continue
        seen.add((name, extras))
        dist = metadata.distribution(name)
        for requirement in _requirements(dist, set(extras)):
            child = canonicalize_name(requirement.name)
            if child != PROJECT:
                needed_by[child].add(canonicalize_name(name))
            queue.append((child, frozenset(requirement.extras)))
    return needed_by


def pin_lines() -> list[str]:
    """`name==version` lines (local version labels such as +cpu dropped: `==2.13.0` matches 2.13.0+cpu)."""
    lines = []
    for name, parents in sorted(dependency_closure().items()):
        version = Version(metadata.version(name)).public
        lines.append(f"{name}=={version}")
        lines.append("    # via " + ", ".join(sorted(parents)))
    return lines


def direct_requirements(pyproject: Path) -> list[Requirement]:
    """pyproject.toml's dependencies and every extra's, without the extras that name dsecmod itself."""
    project = tomllib.loads(pyproject.read_text())["project"]
    texts = list(project.get("dependencies", []))
    for extra in project.get("optional-dependencies", {}).values():
        texts += extra
    return [r for r in map(Requirement, texts) if canonicalize_name(r.name) != PROJECT]


def read_lock(lock: Path) -> dict[str, tuple[str, set[str]]]:
    """The lock's pins: name -> (version, the names on its `# via` line)."""
    pins: dict[str, tuple[str, set[str]]] = {}
    name = None
    for number, line in enumerate(lock.read_text().splitlines(), 1):
        if match := re.fullmatch(r"([A-Za-z0-9._-]+)==(\S+)", line.strip()):
            name = canonicalize_name(match[1])
            pins[name] = (match[2], set())
        elif (via := re.fullmatch(r"\s*# via (.+)", line)) and name is not None:
            pins[name][1].update(canonicalize_name(v.strip()) for v in via[1].split(","))
        elif line.strip() and not line.lstrip().startswith("#"):
            raise ValueError(f"{lock}:{number}: not a `name==version` pin: {line!r}")
    return pins


def lock_disagreements(pyproject: Path, lock: Path) -> list[str]:
    """Every way pyproject.toml and the lock disagree: a dependency without a pin or outside its range, a pin that
    says dsecmod asks for it when pyproject does not, a pin needed by nothing in the lock, an exact tool pin that
    differs. Empty when they agree."""
    pins, problems = read_lock(lock), []
    direct = {canonicalize_name(r.name): r for r in direct_requirements(pyproject)}
    for name, requirement in sorted(direct.items()):
        if name not in pins:
            problems.append(f"{name}: in pyproject.toml ({requirement}), not in {lock.name}")
            continue
        version = pins[name][0]
        try:
            allowed = requirement.specifier.contains(Version(version), prereleases=True)
        except InvalidVersion:
            allowed = False
        if not allowed:
            problems.append(f"{name}: {lock.name} pins {version}, pyproject.toml asks for {requirement}")
    for name, (version, parents) in sorted(pins.items()):
        if PROJECT in parents and name not in direct:
            problems.append(f"{name}=={version}: {lock.name} says pyproject.toml asks for it; it does not")
        if not parents or not parents <= set(pins) | {PROJECT}:
            missing = ", ".join(sorted(parents - set(pins) - {PROJECT})) or "nothing"
            problems.append(f"{name}=={version}: in {lock.name}, needed by {missing} (not in the lock)")
    return problems


def sync_exact_pins(pyproject: Path) -> None:
    """Rewrite pyproject.toml's exact pins (`name==version`) to the versions installed here."""
    text = pyproject.read_text()
    for requirement in direct_requirements(pyproject):
        spec = str(requirement.specifier)
        if spec.startswith("==") and "," not in spec:
            installed = Version(metadata.version(requirement.name)).public
            text = text.replace(f'"{requirement.name}{spec}"', f'"{requirement.name}=={installed}"')
    pyproject.write_text(text)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=ROOT / "constraints.txt", help="the lock to write")
    parser.add_argument("--sync-pyproject", action="store_true", help="also set pyproject's exact pins to these")
    parser.add_argument("--check", action="store_true", help="only say where pyproject.toml and the lock disagree")
    args = parser.parse_args()
    if args.check:
        problems = lock_disagreements(ROOT / "pyproject.toml", args.out)
        print("\n".join(problems) or f"pyproject.toml and {args.out.name} agree")
        return 1 if problems else 0
    if sys.version_info[:2] != (3, 11):
        print("tools/pins.py: the pins are for Python 3.11; run it in a 3.11 environment", file=sys.stderr)
        return 1
    if args.sync_pyproject:
        sync_exact_pins(ROOT / "pyproject.toml")
    args.out.write_text(HEADER + "\n".join(pin_lines()) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
