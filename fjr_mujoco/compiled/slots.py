"""Named layouts of the flat float64 vectors that cross from a kernel builder into its compiled law: the law's
parameters ``p``, its states ``st`` and its signals ``sig``.

A :class:`Layout` is an ordered list of fields, each a size: a fixed number of words, :data:`N` (one word a joint)
or ``"<k>n"`` (k words a joint, a (k, n) block row-major). A field's first word is then ``base + per_n * n``: both
sides read that one description, so a builder and its law never agree on a number by hand (like MuJoCo's ``mjModel``
fields, where ``p[17]`` would be a bug waiting). The builder packs named values with :meth:`Layout.pack`, which
refuses a missing, unknown or misshapen field (every word is then filled exactly once); the law reads a fixed field
by a module-level integer (:meth:`Layout.slot`: numba freezes a module global int into a constant, so ``p[P_C1]``
compiles as ``p[0]``) and a field that moves with n by a module-level ``(base, per_n)`` pair (:meth:`Layout.at`)
through :func:`at`, which numba inlines (integer arithmetic only: the law's floating-point operations, hence its
results, are unchanged).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numba import njit

from fjr_mujoco.errors import ConfigError

#: the size of a field with one word a joint ("3n": three)
N = "n"


def _per_n(size) -> int | None:
    """k of a size "<k>n" (N: 1), None for an int."""
    if isinstance(size, str) and size.endswith("n") and (size[:-1] == "" or size[:-1].isdigit()):
        return int(size[:-1] or 1)
    return None


@njit(cache=True, inline="always")
def at(slot, n):
    """The first word of a field that moves with n: ``slot`` = (base, per_n) of :meth:`Layout.at`."""
    return slot[0] + slot[1] * n


@njit(cache=True, inline="always")
def joints(a, slot, n):
    """The n words of a per-joint field of ``a`` (a view): ``slot`` = (base, per_n) of :meth:`Layout.at`."""
    o = slot[0] + slot[1] * n
    return a[o:o + n]


@dataclass(frozen=True)
class Layout:
    """An ordered list of ``(name, size)`` fields, size an int or :data:`N`; ``name`` names the vector in errors."""

    name: str
    fields: tuple[tuple[str, int | str], ...]

    def __post_init__(self):
        names = [f for f, _ in self.fields]
        if len(set(names)) != len(names):
            raise ValueError(f"{self.name}: a field name appears twice in {names}")
        for f, size in self.fields:
            if _per_n(size) is None and not (isinstance(size, int) and size >= 0):
                raise ValueError(f"{self.name}: field {f!r} has size {size!r}; give an int >= 0, N or '<k>n'")
        out, base, per_n = {}, 0, 0  # name -> (base, per_n, size, size_per_n), computed once (kernels are packed
        for f, size in self.fields:  # per sample in a sweep)
            k, kn = (0, _per_n(size)) if _per_n(size) is not None else (size, 0)
            out[f] = (base, per_n, k, kn)
            base, per_n = base + k, per_n + kn
        object.__setattr__(self, "_offsets", out)
        object.__setattr__(self, "_end", (base, per_n))
        object.__setattr__(self, "_names", tuple(names))

    @property
    def names(self) -> tuple[str, ...]:
        return self._names

    def at(self, name: str) -> tuple[int, int]:
        """(base, per_n) of the field's first word, ``base + per_n * n``: for the law's :func:`at`."""
        base, per_n, _, _ = self._field(name)
        return base, per_n

    def slot(self, name: str) -> int:
        """The field's first word, for a field whose place does not depend on n (ValueError otherwise)."""
        base, per_n, _, _ = self._field(name)
        if per_n:
            raise ValueError(f"{self.name}: field {name!r} moves with n; use Layout.at and the law's at()")
        return base

    def _field(self, name: str) -> tuple[int, int, int, int]:
        try:
            return self._offsets[name]
        except KeyError:
            raise ValueError(f"{self.name}: no field {name!r} (fields: {', '.join(self.names)})") from None

    def end(self) -> tuple[int, int]:
        """(base, per_n) of the word after the last field: where a law's optional words may follow."""
        return self._end

    def size(self, n: int) -> int:
        base, per_n = self.end()
        return base + per_n * n

    def joints(self, size: int) -> int:
        """The n for which the vector has ``size`` words (ValueError if none)."""
        base, per_n = self.end()
        n = (size - base) // per_n if per_n else 0
        if n < 0 or base + per_n * n != size:
            raise ValueError(f"{self.name}: no n gives {size} words ({base} + {per_n} n)")
        return n

    def span(self, name: str, n: int) -> slice:
        """The field's words for n joints."""
        base, per_n, k, kn = self._field(name)
        start = base + per_n * n
        return slice(start, start + k + kn * n)

    def pack(self, n: int, values: Mapping[str, object]) -> np.ndarray:
        """The vector for n joints from ``values`` (name -> number or array of the field's size): ConfigError for a
        field missing or unknown or of the wrong size, so every word is written exactly once."""
        missing = [f for f in self.names if f not in values]
        extra = [f for f in values if f not in self.names]
        if missing or extra:
            raise ConfigError(f"{self.name}: fields missing {missing}, unknown {extra}")
        out = np.empty(self.size(n))
        filled = np.zeros(out.size, dtype=int)
        for f in self.names:
            s = self.span(f, n)
            v = np.ravel(np.asarray(values[f], dtype=float))
            if v.size != s.stop - s.start:
                raise ConfigError(f"{self.name}: field {f!r} needs {s.stop - s.start} values for n = {n}, got "
                                  f"{v.size}")
            out[s] = v
            filled[s] += 1
        if not np.all(filled == 1):  # the fields tile the vector: a broken layout, not a caller's error
            raise AssertionError(f"{self.name}: words filled {filled.tolist()} times")
        return out

    def signals(self, n: int) -> tuple[tuple[str, tuple[int, ...]], ...]:
        """(name, shape) of every field, for ``Kernel.signals``: (n,) for a per-joint field, () for one word."""
        out = []
        for f, size in self.fields:
            if size not in (N, 1):
                raise ValueError(f"{self.name}: field {f!r} of size {size} is not a signal")
            out.append((f, (n,) if size == N else ()))
        return tuple(out)
