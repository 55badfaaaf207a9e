"""The compiled-function cache loads only the library built from this source, by us.

Each load runs in its own process, as each daemon start does (a process keeps a library it
has loaded; the cache matters to the next one).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc (CI has it)")

_LOAD = """
import json, sys
import casadi as ca
from landerd.controller.codegen import compiled
x = ca.SX.sym("x")
f, ok = compiled(ca.Function("affine", [x], [float(sys.argv[1]) * x + 1.0]))
print(json.dumps([ok, float(f(2.0))]))
"""


def _load(cache: Path, scale: float) -> tuple[bool, float]:
    """Compile (or load from ``cache``) x -> scale x + 1 in a fresh process; (compiled, f(2))."""
    env = {**os.environ, "LANDERD_CACHE": str(cache)}
    out = subprocess.run(
        [sys.executable, "-c", _LOAD, str(scale)],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        check=True,
    )
    ok, value = json.loads(out.stdout)
    return ok, value


def _library(cache: Path) -> Path:
    (so,) = cache.glob("affine-*.so")
    return so


def _swap(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".new")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def test_a_swapped_or_torn_library_is_not_loaded(tmp_path: Path) -> None:
    # an impostor: the same function name, other code (what a swapped file would hold)
    assert _load(tmp_path / "other", 3.0) == (True, 7.0)
    impostor = _library(tmp_path / "other").read_bytes()
    cache = tmp_path / "cache"
    assert _load(cache, 2.0) == (True, 5.0)
    library = _library(cache)
    built = library.read_bytes()
    _swap(library, impostor)
    assert _load(cache, 2.0) == (True, 5.0)  # not the impostor's 7
    assert library.read_bytes() == built  # found out and built again
    _swap(library, built[: len(built) // 2])  # a torn file
    assert _load(cache, 2.0) == (True, 5.0) and library.read_bytes() == built


def test_a_cache_others_can_write_is_not_used(tmp_path: Path) -> None:
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o777)
    assert _load(shared, 2.0) == (True, 5.0)
    assert list(shared.iterdir()) == []  # built and loaded privately: nothing there to swap
