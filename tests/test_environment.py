"""The environment cannot drift: requirements.lock satisfies pyproject.toml, pins every package
with hashes, and is what this environment runs."""

from __future__ import annotations

import re
import tomllib
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parent.parent


def locked() -> dict[str, tuple[str, int]]:
    """name -> (version, number of hashes) from requirements.lock."""
    text = (ROOT / "requirements.lock").read_text()
    out = {}
    for block in re.split(r"\n(?=\S)", text):
        m = re.match(r"([A-Za-z0-9_.\-\[\]]+)==(\S+)", block)
        if m:
            name = canonicalize_name(m.group(1).split("[")[0])
            out[name] = (m.group(2), block.count("--hash=sha256:"))
    return out


def declared() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = [Requirement(r) for r in project["dependencies"]]
    for extra in ("test", "gym", "sweep"):
        reqs += [Requirement(r) for r in project["optional-dependencies"][extra]]
    return reqs


def test_lock_satisfies_pyproject():
    lock = locked()
    for req in declared():
        name = canonicalize_name(req.name)
        assert name in lock, f"{req.name} is declared in pyproject.toml but not locked"
        assert req.specifier.contains(lock[name][0], prereleases=True), \
            f"{req.name}=={lock[name][0]} does not satisfy '{req}'"


def test_every_locked_package_has_hashes():
    lock = locked()
    assert len(lock) > 30
    assert all(n >= 1 for _, n in lock.values()), [k for k, (_, n) in lock.items() if n == 0]


def test_environment_runs_the_locked_versions():
    """What `make setup` installed is what the lock says (checked for the packages whose
    behaviour the results depend on)."""
    lock = locked()
    for name in ("numpy", "numba", "pandas", "scipy", "matplotlib", "mcap", "rerun-sdk",
                 "protobuf", "zstandard"):
        assert metadata.version(name) == lock[name][0], name
