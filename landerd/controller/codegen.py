"""CasADi functions compiled to C with the system compiler, cached on disk by a hash of the code.

CasADi's virtual machine costs a few nanoseconds per instruction; the RTI's linearisation (about
8000 instructions) runs some 6x faster compiled. Compiling takes seconds, so the shared library
is kept under ``$LANDERD_CACHE`` (default ``$XDG_CACHE_HOME/landerd`` or ``~/.cache/landerd``),
named by the SHA-256 of the generated C code, the CasADi version and the flags: a changed model
or configuration gives new code and a new library, an unchanged one is loaded in milliseconds.
A cached library is loaded only if it matches the stamp written beside it when it was built
(its own SHA-256 and the source hash) and both are ours and writable by nobody else; otherwise
it is built again (a cache directory others can write is not used).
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
            code = (Path(tmp) / f"{name}.c").read_bytes()
            key = hashlib.sha256(code + ca.__version__.encode() + " ".join(CFLAGS).encode())
            source_hash = key.hexdigest()
            cache = cache_dir()
            cache.mkdir(mode=0o700, parents=True, exist_ok=True)
            if not _private(cache):  # another user could swap the library: build our own
                cache = Path(tmp)
            target = cache / f"{name}-{source_hash[:20]}.so"
            if not _verified(target, source_hash):
                _build(cc, Path(tmp), name, target, source_hash)
            # dlopen'ed here, so a library built in tmp may go with it
            return ca.external(name, str(target)), True
    except (OSError, subprocess.SubprocessError, RuntimeError):
        return fn, False


def _stamp(library: Path) -> Path:
    """The file beside a library: its own SHA-256 and the hash of the source it came from."""
    return library.with_name(library.name + ".sha256")


def _private(path: Path) -> bool:
    """Ours and writable by nobody else (or nobody else could have put it there)."""
    st = path.stat()
    return st.st_uid == os.getuid() and not st.st_mode & 0o022


def _verified(library: Path, source_hash: str) -> bool:
    """The cached library is the one built from this source: its content matches the stamp
    written when it was built (a truncated, swapped or foreign file does not)."""
    stamp = _stamp(library)
    try:
        if not (_private(library) and _private(stamp)):
            return False
        digest = hashlib.sha256(library.read_bytes()).hexdigest()
        return stamp.read_text().split() == [digest, source_hash]
    except OSError:
        return False


def _build(cc: str, tmp: Path, name: str, target: Path, source_hash: str) -> None:
    partial = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    # compiled in tmp by its bare name: the same source gives the same bytes in any process
    subprocess.run(
        [cc, *CFLAGS, "-o", str(partial), f"{name}.c", "-lm"],
        check=True,
        capture_output=True,
        timeout=300,
        cwd=tmp,
    )
    digest = hashlib.sha256(partial.read_bytes()).hexdigest()
    stamp = _stamp(partial)
    stamp.write_text(f"{digest} {source_hash}\n")
    # each replace is atomic; a reader between the two sees a mismatch and builds again
    os.replace(partial, target)
    os.replace(stamp, _stamp(target))
