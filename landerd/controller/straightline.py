"""Trace a branch-free float function into straight-line Python: the same operations in the
same order, so the compiled function returns the same floats to the last bit, without the
calls, lists and attribute look-ups of the original.

The simulator evaluates its model (``QuadModel.dynamics``; the nominal plant: the controller's
model) four times per RK4 substep at
400 Hz; traced, it costs about a third. Tracing runs the function once on :class:`_Sym`
values that write each arithmetic operation as a line of source; Python constants (vehicle
parameters) are folded exactly as the original folds them and written with ``repr``, which
round-trips a float exactly. A branch on a traced value cannot be traced: it raises.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any


class _Tape:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def emit(self, expr: str) -> _Sym:
        name = f"v{len(self.lines)}"
        self.lines.append(f"    {name} = {expr}")
        return _Sym(self, name)


def _name(value: Any) -> str:
    if isinstance(value, _Sym):
        return value.name
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"cannot trace an operation with {type(value).__name__}")
    return f"({float(value)!r})"


class _Sym:
    __slots__ = ("name", "tape")

    def __init__(self, tape: _Tape, name: str) -> None:
        self.tape, self.name = tape, name

    def _op(self, left: Any, op: str, right: Any) -> _Sym:
        return self.tape.emit(f"{_name(left)} {op} {_name(right)}")

    def __add__(self, o: Any) -> _Sym:
        return self._op(self, "+", o)

    def __radd__(self, o: Any) -> _Sym:
        return self._op(o, "+", self)

    def __sub__(self, o: Any) -> _Sym:
        return self._op(self, "-", o)

    def __rsub__(self, o: Any) -> _Sym:
        return self._op(o, "-", self)

    def __mul__(self, o: Any) -> _Sym:
        return self._op(self, "*", o)

    def __rmul__(self, o: Any) -> _Sym:
        return self._op(o, "*", self)

    def __truediv__(self, o: Any) -> _Sym:
        return self._op(self, "/", o)

    def __rtruediv__(self, o: Any) -> _Sym:
        return self._op(o, "/", self)

    def __pow__(self, o: Any) -> _Sym:
        return self._op(self, "**", o)

    def __neg__(self) -> _Sym:
        return self.tape.emit(f"-{self.name}")

    def __bool__(self) -> bool:
        raise TypeError("a branch on a traced value cannot be traced")


class TracingMath:
    """The ``xp`` namespace a traced function sees (the names ``_Floats`` offers)."""

    def __init__(self, tape: _Tape) -> None:
        self._tape = tape

    def _call(self, fn: str, v: Any) -> Any:
        return self._tape.emit(f"{fn}({_name(v)})") if isinstance(v, _Sym) else getattr(math, fn)(v)

    def sin(self, v: Any) -> Any:
        return self._call("sin", v)

    def cos(self, v: Any) -> Any:
        return self._call("cos", v)

    def sqrt(self, v: Any) -> Any:
        return self._call("sqrt", v)

    def tanh(self, v: Any) -> Any:
        return self._call("tanh", v)

    @staticmethod
    def vertcat(*parts: Any) -> list[Any]:
        out: list[Any] = []
        for part in parts:
            if isinstance(part, list):
                out.extend(part)
            else:
                out.append(part)
        return out


def trace(
    fn: Callable[..., list[Any]], sizes: tuple[int, ...], name: str = "traced"
) -> Callable[..., list[float]]:
    """``fn(*vectors, xp)`` as a function of lists of floats of the given ``sizes``."""
    tape = _Tape()
    args = [[_Sym(tape, f"a{i}_{j}") for j in range(n)] for i, n in enumerate(sizes)]
    out = fn(*args, TracingMath(tape))
    head = [f"def {name}({', '.join(f'a{i}' for i in range(len(sizes)))}):"]
    unpack = [
        f"    {', '.join(f'a{i}_{j}' for j in range(n))}, = a{i}" for i, n in enumerate(sizes)
    ]
    body = f"    return [{', '.join(_name(v) for v in out)}]"
    source = "\n".join([*head, *unpack, *tape.lines, body]) + "\n"
    namespace: dict[str, Any] = {
        "sin": math.sin,
        "cos": math.cos,
        "sqrt": math.sqrt,
        "tanh": math.tanh,
    }
    exec(compile(source, f"<traced {name}>", "exec"), namespace)
    traced = namespace[name]
    traced.source = source  # for the curious and the tests
    return traced
