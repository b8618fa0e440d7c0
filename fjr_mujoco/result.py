"""Simulation result: time, named signals with units, metadata; metrics; save/load (.npz).

Signals are arrays with time along the first axis: (N,) for scalars, (N, n) per joint. Files are written
atomically (temporary file, then rename) and bit-reproducibly (fixed zip timestamps, sorted keys).
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from fjr_mujoco.atomic import atomic_path
from fjr_mujoco.atomic import write_text as _atomic_write_text
from fjr_mujoco.errors import ConfigError

#: Units of the standard signals; controller signals not listed here are reported as "-" (mixed units).
UNITS = {
    "time": "s", "q1": "rad", "dq1": "rad/s", "q2": "rad", "dq2": "rad/s", "qd": "rad", "dqd": "rad/s",
    "ddqd": "rad/s^2", "u": "N m", "u_applied": "N m", "theta_hat": "-", "z1": "rad", "z2": "rad/s", "z3": "rad",
    "z4": "rad/s",
    "x3_star": "rad", "x4_star": "rad/s", "x3_bar": "rad", "x4_bar": "rad/s", "rho1": "rad", "rho2": "rad/s",
    "omega1": "-", "omega2": "-",
}

_ZIP_DATE = (1980, 1, 1, 0, 0, 0)

#: Metadata that differs between identical runs (wall-clock time); kept in memory, never written to files, so
#: the same command gives bit-identical result files.
VOLATILE_META = ("wall_time_s",)


STATUS_KEYS = ("divergence", "interrupted", "dt", "joint_names")
"""Keys that older files (and older code) kept in ``meta``; now typed fields of :class:`Result`."""


@dataclass(frozen=True)
class Divergence:
    """Where and why a run was stopped as diverged.

    time [s]; signal: the signal that crossed a limit ("q1", "dq2", "u", "theta_hat", "qacc", ...); reason: what
    was seen (e.g. "|u| = 2.4e+09 > 1e+08", "non-finite"); joint: joint name or None (scalar signals); value: the
    offending value or None; likely_cause: a heuristic reading of the last samples (simulate.diagnose_divergence).
    Item access (``d["time"]``) is kept for code written against the former dict."""

    time: float
    signal: str
    reason: str
    joint: str | None = None
    value: float | None = None
    likely_cause: str | None = None

    @classmethod
    def from_dict(cls, d: dict) -> Divergence:
        return cls(time=float(d["time"]), signal=str(d["signal"]), reason=str(d.get("reason", "")),
                   joint=d.get("joint"), value=None if d.get("value") is None else _float(d["value"]),
                   likely_cause=d.get("likely_cause"))

    def as_dict(self) -> dict:
        return asdict(self)

    def __getitem__(self, key: str):
        if key not in self.__dataclass_fields__:
            raise KeyError(key)
        return getattr(self, key)

    def get(self, key: str, default=None):
        return getattr(self, key, default)


def _float(v) -> float:
    return float(v)  # also parses the strings "nan", "inf", "-inf" that _jsonable writes for non-finite values


@dataclass
class Result:
    """A (possibly partial) simulation run.

    time (N,) [s]; signals: name -> (N,) or (N, n) arrays; meta: provenance (model, controller, reference,
    versions, ...). The run's status is typed: divergence (None when it did not diverge), interrupted (Ctrl-C:
    a partial run), dt [s] (physics step; None if unknown), joint_names. A Result built the old way, with these
    in ``meta`` (older files, older callers), gets them from there."""

    time: np.ndarray
    signals: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)
    divergence: Divergence | None = None
    interrupted: bool = False
    dt: float | None = None
    joint_names: tuple[str, ...] = ()

    def __post_init__(self):
        m = self.meta
        if self.divergence is None and m.get("divergence"):
            dv = m["divergence"]
            self.divergence = dv if isinstance(dv, Divergence) else Divergence.from_dict(dv)
        elif isinstance(self.divergence, dict):
            self.divergence = Divergence.from_dict(self.divergence)
        self.interrupted = bool(self.interrupted or m.get("interrupted", False))
        if self.dt is None and m.get("dt") is not None:
            self.dt = float(m["dt"])
        if not self.joint_names and m.get("joint_names"):
            self.joint_names = tuple(m["joint_names"])
        self.joint_names = tuple(self.joint_names)

    @classmethod
    def from_run(cls, time: np.ndarray, signals: dict[str, np.ndarray], *, dt: float, joint_names,
                 divergence: Divergence | dict | None = None, interrupted: bool = False,
                 meta: dict | None = None) -> Result:
        """The constructor for simulation loops: status typed, meta for provenance only."""
        dv = Divergence.from_dict(divergence) if isinstance(divergence, dict) else divergence
        return cls(time=time, signals=signals, meta=dict(meta or {}), divergence=dv, interrupted=interrupted,
                   dt=float(dt), joint_names=tuple(joint_names))

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no signal '{name}'; signals: {', '.join(sorted(self.signals))}") from None

    @property
    def diverged(self) -> bool:
        return self.divergence is not None

    def units(self, name: str) -> str:
        return UNITS.get(name, "-")

    def status(self) -> dict:
        """The typed status as a JSON-able dict (what metrics.json and the saved file carry)."""
        return {"divergence": self.divergence.as_dict() if self.divergence else None,
                "interrupted": self.interrupted, "dt": self.dt, "joint_names": list(self.joint_names)}

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write to ``path`` (.npz) atomically and deterministically; returns the path.

        Entries: one ``<signal>.npy`` per signal (and ``time.npy``), ``__meta__.json`` (provenance; the typed
        status under the key ``"status"``) and ``__units__.json`` (signal -> unit)."""
        path = Path(path)
        arrays = {"time": self.time, **self.signals}
        stable = {k: v for k, v in self.meta.items() if k not in VOLATILE_META and k not in STATUS_KEYS}
        stable["status"] = self.status()
        units = {k: self.units(k) for k in sorted(arrays)}
        with atomic_path(path) as tmp, open(tmp, "wb") as fh, zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED) as zf:
            for key in sorted(arrays):
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.ascontiguousarray(arrays[key]), allow_pickle=False)
                zf.writestr(zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_DATE), buf.getvalue(),
                            compress_type=zipfile.ZIP_DEFLATED)
            zf.writestr(zipfile.ZipInfo("__meta__.json", date_time=_ZIP_DATE),
                        json.dumps(_jsonable(stable), sort_keys=True).encode())
            zf.writestr(zipfile.ZipInfo("__units__.json", date_time=_ZIP_DATE),
                        json.dumps(units, sort_keys=True).encode())
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Result:
        """Read a file written by :meth:`save`, including files from before the typed status (status keys in
        ``__meta__.json`` itself, no ``__units__.json``)."""
        path = Path(path)
        try:
            with zipfile.ZipFile(path) as zf:
                meta = json.loads(zf.read("__meta__.json"))
                arrays = {n.removesuffix(".npy"): np.lib.format.read_array(io.BytesIO(zf.read(n)))
                          for n in zf.namelist() if n.endswith(".npy")}
            time = arrays.pop("time")
            status = meta.pop("status", None)
            if status is None:  # an older file: the status lives in meta
                status = {k: meta.pop(k) for k in STATUS_KEYS if k in meta}
            return cls(time=time, signals=arrays, meta=meta,
                       divergence=Divergence.from_dict(status["divergence"]) if status.get("divergence") else None,
                       interrupted=bool(status.get("interrupted", False)),
                       dt=None if status.get("dt") is None else float(status["dt"]),
                       joint_names=tuple(status.get("joint_names") or ()))
        except (OSError, zipfile.BadZipFile, KeyError, ValueError, TypeError) as exc:
            raise ConfigError(f"{path}: not a readable fjr result file ({exc})") from None


def _jsonable(obj):
    if isinstance(obj, Divergence):
        return _jsonable(obj.as_dict())
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return str(obj)
    return obj


def metrics(result: Result, *, t_transient: float = 5.0) -> dict:
    """Tracking metrics of a result (pure function).

    max_abs_error: max over joints and over t >= t_transient of |q1 - qd| [rad]; rms_error: RMS over the same
    window and all joints [rad]; peak_torque: max |u| over the whole run [N m] (every physics step, from
    meta['peak_abs_u'], when the record is thinned by record_every); rms_torque [N m] (commanded, over the record);
    rms_torque_applied [N m]: RMS of the applied torque ``u_applied`` over the record (its finite rows: a diverged
    run's stop row applies nothing; NaN for results recorded before ``u_applied`` existed);
    peak_torque_applied: max |u_applied| [N m], the torque MuJoCo applied (clamped to the motors' rating; every
    physics step, meta['peak_abs_u_applied']); saturation_fraction: the fraction of control periods in which
    MuJoCo clamped at least one motor (saturation_fraction_per_joint: per motor); torque_limit: the rating [N m]
    per motor (None: no limit); theta_hat_final; diverged; interrupted (Ctrl-C: a partial run). Window metrics
    are NaN (reported as null in JSON) when the run ends before t_transient.
    """
    t = result.time
    e = np.atleast_2d((result["q1"] - result["qd"]).T).T
    u = np.atleast_2d(result["u"].T).T
    win = t >= t_transient
    has_win = bool(np.any(win))
    out = {
        "t_transient": float(t_transient),
        "t_end": float(t[-1]) if t.size else 0.0,
        "max_abs_error": float(np.max(np.abs(e[win]))) if has_win else float("nan"),
        "rms_error": float(np.sqrt(np.mean(e[win] ** 2))) if has_win else float("nan"),
        "max_abs_error_per_joint": np.max(np.abs(e[win]), axis=0).tolist() if has_win else None,
        "peak_torque": _peak_torque(result, u),
        "rms_torque": float(np.sqrt(np.mean(u**2))) if u.size else float("nan"),
        "rms_torque_applied": _rms_applied(result),
        **_saturation(result),
        "theta_hat_final": float(result["theta_hat"][-1]) if "theta_hat" in result.signals and t.size else None,
        "theta_hat_max": float(np.max(result["theta_hat"])) if "theta_hat" in result.signals and t.size else None,
        "diverged": result.diverged,
        "interrupted": result.interrupted,
    }
    if result.diverged:
        out["divergence"] = result.divergence.as_dict()
    return out


def _rms_applied(result: Result) -> float:
    if "u_applied" not in result.signals or not result.time.size:
        return float("nan")
    ua = np.atleast_2d(result["u_applied"].T).T
    rows = ua[np.all(np.isfinite(ua), axis=1)]
    return float(np.sqrt(np.mean(rows**2))) if rows.size else float("nan")


def _saturation(result: Result) -> dict:
    """Applied-torque metrics from the loop's counters in meta (NaN for results made before they existed)."""
    meta = result.meta
    periods = int(meta.get("control_periods") or 0)
    peak = meta.get("peak_abs_u_applied")
    sat = meta.get("saturated_periods")
    nan = float("nan")
    return {
        "peak_torque_applied": max(float(p) for p in peak) if peak else nan,
        "saturation_fraction": meta.get("saturated_periods_any", 0) / periods if periods else nan,
        "saturation_fraction_per_joint": [int(s) / periods for s in sat] if periods and sat else None,
        "torque_limit": meta.get("torque_limit"),
    }


def _peak_torque(result: Result, u: np.ndarray) -> float:
    """max |u| [N m]: over every physics step when the simulation tracked it in meta['peak_abs_u'] (the record may
    be thinned by record_every), and over the record (which holds the row a diverged run stopped at)."""
    peaks = [float(np.max(np.abs(u)))] if u.size else []
    peaks += [float(p) for p in result.meta.get("peak_abs_u", [])]
    return max(peaks) if peaks else float("nan")


def jsonable(obj):
    """``obj`` (dicts, lists, tuples, numbers, strings) as JSON-able data: tuples as lists, keys as strings, a
    non-finite float as its text ("inf", "nan"), so that a spec's flat dict hashes the same way everywhere."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


def write_json(path: str | os.PathLike[str], obj) -> Path:
    """Atomic, deterministic JSON writer (NaN written as null)."""
    return write_text(path, json.dumps(_nan_to_none(_jsonable(obj)), indent=2, sort_keys=True) + "\n")


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` to ``path`` atomically (fjr_mujoco.atomic; removed on failure)."""
    return _atomic_write_text(path, text)


def _nan_to_none(obj):
    if isinstance(obj, dict):
        return {k: _nan_to_none(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_nan_to_none(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    if obj in ("nan", "inf", "-inf"):
        return None
    return obj
