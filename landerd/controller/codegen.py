"""CasADi functions compiled to C with the system compiler, cached on disk by a hash of the code.

CasADi's virtual machine costs a few nanoseconds per instruction; the RTI's linearisation (about
8000 instructions) runs some 6x faster compiled. Compiling takes seconds, so the shared library
is kept under ``$LANDERD_CACHE`` (default ``$XDG_CACHE_HOME/landerd`` or ``~/.cache/landerd``),
named by the SHA-256 of the generated C code, the CasADi version and the flags: a changed model
or configuration gives new code and a new library, an unchanged one is loaded in milliseconds.
Without a working compiler the function stays on the virtual machine (same numbers, slower).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

CFLAGS = ("-O2", "-fPIC", "-shared")


def cache_dir() -> Path:
    env = os.environ.get("LANDERD_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "landerd"


def compiled(fn: ca.Function, compiler: str = "gcc") -> tuple[ca.Function, bool]:
    """(the compiled function, True), or (``fn``, False) when it cannot be compiled here."""
    cc = shutil.which(compiler)
    if cc is None:
        return fn, False
    name = fn.name()
    try:
        with tempfile.TemporaryDirectory(prefix="landerd-cg-") as tmp:
            gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
            gen.add(fn)
            gen.generate(tmp + os.sep)
            source = Path(tmp) / f"{name}.c"
            code = source.read_bytes()
            tag = hashlib.sha256(code + ca.__version__.encode() + " ".join(CFLAGS).encode())
            target_dir = cache_dir()
            target_dir.mkdir(parents=True, exist_ok=True)
            target = target_dir / f"{name}-{tag.hexdigest()[:20]}.so"
            if not target.exists():
                partial = target_dir / f".{target.name}.{os.getpid()}.tmp"
                subprocess.run(
                    [cc, *CFLAGS, "-o", str(partial), str(source), "-lm"],
                    check=True,
                    capture_output=True,
                    timeout=300,
                )
                os.replace(partial, target)  # atomic: a concurrent build sees all or nothing
        return ca.external(name, str(target)), True
    except (OSError, subprocess.SubprocessError, RuntimeError):
        return fn, False
