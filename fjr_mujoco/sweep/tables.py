"""A study's records as a table and a summary (pure functions of the per-sample records).

Both are also available as one-pass accumulators (:func:`table_rows`, :class:`Summary`), so a sweep of any size is
summarised with memory that does not grow with the number of samples (besides a few floats per sample for the
percentiles); :func:`records_table` and :func:`summarize` are the same computations over a list.
"""

from __future__ import annotations

import csv
import heapq
import io
import math
from collections.abc import Iterable, Iterator

import numpy as np

METRIC_COLUMNS = ("max_abs_error", "rms_error", "max_abs_error_total", "peak_torque", "rms_torque",
                  "theta_hat_final", "theta_hat_max", "t_end")
PERCENTILE_KEYS = ("max_abs_error", "max_abs_error_total", "peak_torque")
N_WORST = 5


def _fmt(v) -> str:
    if v is None:
        return "nan"
    if isinstance(v, bool):
        return str(int(v))
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else "nan"
    return str(v)


def table_joints(records: Iterable[dict]) -> list[str]:
    """The joint names of the per-joint columns: those of the first record with metrics ([] if none has)."""
    return next((r["metrics"]["joint_names"] for r in records if r["metrics"]), [])


def table_rows(records: Iterable[dict], names: list[str], joints: list[str]) -> Iterator[str]:
    """The CSV lines of :func:`records_table`, header first, one record at a time."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")

    def line(row) -> str:
        buf.seek(0)
        buf.truncate()
        w.writerow(row)
        return buf.getvalue()

    yield line(["index", "status", *names, *METRIC_COLUMNS, *(f"max_abs_error_{j}" for j in joints), "diverged",
                "divergence_time"])
    for r in records:
        met = r["metrics"] or {}
        per = met.get("max_abs_error_per_joint") or [None] * len(joints)
        dv = met.get("divergence") or {}
        yield line([r["index"], r["status"], *(_fmt(r["values"][n]) for n in names),
                    *(_fmt(met.get(c)) for c in METRIC_COLUMNS), *(_fmt(x) for x in per),
                    _fmt(r["diverged"]), _fmt(dv.get("time"))])


def records_table(records: list[dict], names: list[str]) -> str:
    """CSV text: index, status, the sampled values, the metrics, per-joint max|z1|, diverged (no wall time)."""
    return "".join(table_rows(records, names, table_joints(records)))


def _worst_key(r: dict) -> tuple:
    if r["status"] == "invalid":
        s = (2, 0.0)
    elif r["status"] == "diverged":
        s = (0, r["metrics"]["t_end"])
    else:
        s = (1, -r["metrics"]["max_abs_error_total"])
    return (s, r["index"])


class Summary:
    """:func:`summarize` one record at a time (:meth:`add`, then :meth:`result`); keeps the counts, the
    percentile inputs (one float per ok sample and key), the k worst records and the first invalid messages."""

    def __init__(self, k_worst: int = N_WORST):
        self.n = self.ok = self.diverged = self.invalid = 0
        self.values: dict[str, list[float]] = {k: [] for k in PERCENTILE_KEYS}
        self.k = k_worst
        self._heap: list = []  # (negated key, record): the k smallest keys
        self.invalid_examples: list[str] = []

    def add(self, r: dict) -> None:
        self.n += 1
        st = r["status"]
        if st == "ok":
            self.ok += 1
            for key, vals in self.values.items():
                v = r["metrics"].get(key)
                if v is not None:
                    vals.append(v)
        elif st == "diverged":
            self.diverged += 1
        elif st == "invalid":
            self.invalid += 1
            if len(self.invalid_examples) < 3:
                self.invalid_examples.append(r["error"])
        if st != "invalid" and self.k > 0:
            item = (_Neg(_worst_key(r)), r["index"], r)
            if len(self._heap) < self.k:
                heapq.heappush(self._heap, item)
            elif _worst_key(r) < self._heap[0][0].key:
                heapq.heapreplace(self._heap, item)

    def worst(self) -> list[dict]:
        """The k worst records seen, worst first (as :func:`worst`)."""
        return [it[2] for it in sorted(self._heap, key=lambda it: it[0].key)]

    def result(self) -> dict:
        def pct(key):
            x = np.array(self.values[key], dtype=float)
            x = x[np.isfinite(x)]
            if not x.size:
                return None
            return {f"p{p}": float(np.percentile(x, p)) for p in (5, 50, 95)} | {"max": float(x.max())}

        n = self.n
        return {
            "samples": n, "ok": self.ok, "diverged": self.diverged, "invalid": self.invalid,
            "success_rate": self.ok / n if n else float("nan"),
            "max_abs_error": pct("max_abs_error"), "max_abs_error_total": pct("max_abs_error_total"),
            "peak_torque": pct("peak_torque"), "worst": [r["index"] for r in self.worst()],
            "invalid_examples": list(self.invalid_examples),
        }


class _Neg:
    """Reverses the order of a key, so heapq's min-heap keeps the k smallest keys with the largest on top."""

    __slots__ = ("key",)

    def __init__(self, key):
        self.key = key

    def __lt__(self, other: _Neg) -> bool:
        return other.key < self.key


def summarize(records: list[dict]) -> dict:
    s = Summary()
    for r in records:
        s.add(r)
    return s.result()


def worst(records: list[dict], k: int) -> list[dict]:
    """The k worst samples: diverged first (earliest divergence first), then by max|z1| over the whole run."""
    return sorted((r for r in records if r["status"] != "invalid"), key=_worst_key)[:k]
