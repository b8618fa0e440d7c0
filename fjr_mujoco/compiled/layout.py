"""Where the callback finds things: mjData's field offsets (found in a probe and verified on every MjData before
its first step) and a model copy with room for the two userdata words [magic, address of the sim buffer]."""

from __future__ import annotations

import ctypes
import os
import tempfile
from dataclasses import dataclass

import mujoco
import numpy as np

from fjr_mujoco.errors import SimulationError
from fjr_mujoco.robot import USERDATA_WORDS

#: Words of mjData.userdata the fast path uses: [magic, address of the sim buffer] (models loaded by
#: fjr_mujoco.robot have them; :func:`with_userdata` makes a copy of any other model that has them).
MAGIC = 0x46_4A_52_66_61_73_74_31  # "FJRfast1"


class LayoutError(SimulationError):
    """The mjData field offsets the compiled callback would use do not match this MjData."""



@dataclass(frozen=True)
class DataLayout:
    """Byte offsets inside ``mjData`` of the fields the callback uses."""

    time: int
    badqacc_number: int
    warning: int
    ctrl: int
    qfrc_applied: int
    userdata: int
    sensordata: int
    actuator_force: int

    POINTERS = ("ctrl", "qfrc_applied", "userdata", "sensordata", "actuator_force")
    """``actuator_force``: read by the callback on a delayed motor (the torque MuJoCo applied in the previous step).
    ``warning``: of ``warning[0]`` (mjWarningStat {int lastinfo; int number}[NWARNING]), from
    ``badqacc_number`` and MuJoCo's declaration; verified with a sentinel in every counter."""


_PROBE_XML = """<mujoco><size nuserdata="3"/><worldbody><body><joint name="a"/><geom size=".1" mass="1"/>
<body pos="0 0 .2"><joint name="b"/><geom size=".1" mass="1"/></body></body></worldbody>
<actuator><motor joint="a"/><general joint="b" dyntype="filter"/></actuator>
<sensor><jointpos joint="a"/><jointvel joint="b"/></sensor>
</mujoco>"""
_TIME_SENTINEL = 1234.56789012345
_COUNT_SENTINEL = 0x2345_6789


def badqacc(d: mujoco.MjData):
    return d.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)]


def _warning_base(badqacc_number: int) -> int:
    """Offset of ``warning[0]`` from that of ``warning[BADQACC].number``, by MuJoCo's declaration of mjWarningStat
    (two ints, ``number`` the second); LayoutError if the declaration is not that."""
    from mujoco.introspect import structs
    decl = [(f.name, getattr(f.type, "name", None)) for f in structs.STRUCTS["mjWarningStat"].fields]
    if decl != [("lastinfo", "int"), ("number", "int")]:
        raise LayoutError(f"mjWarningStat is declared as {decl}, expected (int lastinfo, int number)")
    return badqacc_number - 4 - 8 * int(mujoco.mjtWarning.mjWARN_BADQACC)


def warning_numbers(layout: DataLayout, d: mujoco.MjData) -> np.ndarray:
    """(NWARNING,) MuJoCo's warning counters of d, read through the verified layout (one copy, no per-warning
    Python objects)."""
    nw = len(d.warning)
    raw = (ctypes.c_int32 * (2 * nw)).from_address(d._address + layout.warning)
    return np.frombuffer(raw, dtype=np.int32)[1::2].astype(np.int64)


def counts_by_name(numbers: np.ndarray) -> dict[str, int]:
    """Warning counters (NWARNING,) as simulate's ``warning_counts`` gives them: name -> count, those > 0."""
    return {mujoco.mjtWarning(i).name: int(c) for i, c in enumerate(numbers) if c > 0}


def _pointer_offsets_from(anchor: str, anchor_offset: int) -> dict[str, int]:
    """Offsets of the pointer fields, from ``anchor``'s offset and MuJoCo's own declaration of mjData
    (``mujoco.introspect``): every field from the anchor to the last one used is a pointer (8 bytes)."""
    from mujoco.introspect import structs
    decl = structs.STRUCTS["mjData"].fields
    names = [f.name for f in decl]
    i0 = names.index(anchor)
    out = {}
    for name in DataLayout.POINTERS:
        i = names.index(name)
        between = decl[min(i0, i):max(i0, i) + 1]
        if any(type(f.type).__name__ != "PointerType" for f in between):
            raise LayoutError(f"mjData declaration: fields between {anchor} and {name} are not all pointers")
        out[name] = anchor_offset + 8 * (i - i0)
    return out


def find_layout() -> DataLayout:
    """Locate the fields in a probe MjData and verify them there.

    ``time`` and ``warning[BADQACC].number``: sentinel values written into them, found by a word-by-word scan of
    the struct from its start (each must occur once). The pointers: the scan also finds the word holding
    ``qvel``'s address (the first array that no zero-sized array can alias), and the others follow from MuJoCo's
    declaration order (a zero-sized array shares its neighbour's address, so scanning for each would be ambiguous).
    The scan stops at ``qvel``, which lies inside the struct.
    """
    m = mujoco.MjModel.from_xml_string(_PROBE_XML)
    d = mujoco.MjData(m)
    d.time = _TIME_SENTINEL
    badqacc(d).number = _COUNT_SENTINEL
    qvel = d.qvel.ctypes.data
    base, found, hits = d._address, {}, {"time": 0, "badqacc_number": 0}
    limit = 1 << 24
    off = 0
    while "qvel" not in found:
        if off >= limit:
            raise LayoutError(f"mjData: qvel not found in the first {limit} bytes")
        if ctypes.c_uint64.from_address(base + off).value == qvel:
            found["qvel"] = off
        if ctypes.c_double.from_address(base + off).value == _TIME_SENTINEL:
            hits["time"] += 1
            found.setdefault("time", off)
        for half in (0, 4):
            if ctypes.c_int32.from_address(base + off + half).value == _COUNT_SENTINEL:
                hits["badqacc_number"] += 1
                found.setdefault("badqacc_number", off + half)
        off += 8
    if any(v != 1 for v in hits.values()):
        raise LayoutError(f"mjData scan: time / warning counter found {hits} times before qvel (expected once)")
    layout = DataLayout(time=found["time"], badqacc_number=found["badqacc_number"],
                        warning=_warning_base(found["badqacc_number"]), **_pointer_offsets_from("qvel", found["qvel"]))
    verify_layout(layout, d)
    return layout


def _sentinels_ok(layout: DataLayout, d: mujoco.MjData) -> list[str]:
    bad = []
    base = d._address
    for name in DataLayout.POINTERS:
        arr = getattr(d, name)
        if arr.size and ctypes.c_uint64.from_address(base + getattr(layout, name)).value != arr.ctypes.data:
            bad.append(name)
    t0, c0 = d.time, badqacc(d).number
    counts = [w.number for w in d.warning]
    try:
        d.time = _TIME_SENTINEL
        badqacc(d).number = _COUNT_SENTINEL
        if ctypes.c_double.from_address(base + layout.time).value != _TIME_SENTINEL:
            bad.append("time")
        if ctypes.c_int32.from_address(base + layout.badqacc_number).value != _COUNT_SENTINEL:
            bad.append("badqacc_number")
        for j, w in enumerate(d.warning):  # a different sentinel in each counter, each found where it must be
            w.number = _COUNT_SENTINEL + j
        if any(ctypes.c_int32.from_address(base + layout.warning + 8 * j + 4).value != _COUNT_SENTINEL + j
               for j in range(len(counts))):
            bad.append("warning")
    finally:
        for w, c in zip(d.warning, counts, strict=True):
            w.number = c
        d.time, badqacc(d).number = t0, c0
    return bad


def verify_layout(layout: DataLayout, d: mujoco.MjData) -> None:
    """Raise :class:`LayoutError` unless every offset of ``layout`` points at that field of ``d``."""
    if d.userdata.size < USERDATA_WORDS or d.sensordata.size == 0 or d.ctrl.size == 0:
        raise LayoutError(f"MjData has nuserdata = {d.userdata.size} (needs >= {USERDATA_WORDS}), "
                          f"{d.sensordata.size} sensor values and {d.ctrl.size} controls; see with_userdata()")
    bad = _sentinels_ok(layout, d)
    if bad:
        raise LayoutError(f"mjData layout check failed for {', '.join(bad)} (MuJoCo {mujoco.__version__}): the "
                          "compiled callback would read or write the wrong memory; nothing was stepped")


_LAYOUT: DataLayout | None = None


def data_layout() -> DataLayout:
    """The process's verified layout (found once)."""
    global _LAYOUT
    if _LAYOUT is None:
        _LAYOUT = find_layout()
    return _LAYOUT


def _mjb(m: mujoco.MjModel) -> np.ndarray:
    buf = np.zeros(mujoco.mj_sizeModel(m), np.uint8)
    mujoco.mj_saveModel(m, None, buf)
    return buf


_NUSERDATA_AT: int | None = None


def _nuserdata_offset() -> int:
    """Byte offset of the nuserdata size in an MJB image: where two models differing only in it differ."""
    global _NUSERDATA_AT
    if _NUSERDATA_AT is None:
        xml = '<mujoco><size nuserdata="{}"/><worldbody><body><joint/><geom size=".1"/></body></worldbody></mujoco>'
        a, b = (_mjb(mujoco.MjModel.from_xml_string(xml.format(k))) for k in (3, 517))
        diff = np.nonzero(a != b)[0]
        if a.size != b.size or diff.size == 0 or diff[-1] - diff[0] >= 8 \
                or a[diff[0]:diff[0] + 8].view(np.int64)[0] != 3:
            raise LayoutError(f"cannot locate nuserdata in MuJoCo {mujoco.__version__}'s model image")
        _NUSERDATA_AT = int(diff[0])
    return _NUSERDATA_AT


_COPIES: dict[int, tuple[mujoco.MjModel, np.ndarray, mujoco.MjModel]] = {}


def with_userdata(model: mujoco.MjModel, nuserdata: int = USERDATA_WORDS) -> mujoco.MjModel:
    """``model`` itself if it has ``nuserdata`` words of userdata, else an exact copy that has (only that size
    differs; checked on the copy's own model image). The shipped MJCF files are not touched. The last few copies
    are reused while the original's model image is unchanged."""
    if model.nuserdata >= nuserdata:
        return model
    at = _nuserdata_offset()
    img = _mjb(model)
    hit = _COPIES.get(id(model))
    if hit is not None and hit[0] is model and np.array_equal(hit[1], img) and hit[2].nuserdata == nuserdata:
        return hit[2]
    original = img.copy()
    if img[at:at + 8].view(np.int64)[0] != model.nuserdata:
        raise LayoutError("model image: nuserdata is not where the probe found it")
    img[at:at + 8] = np.array([nuserdata], np.int64).view(np.uint8)
    fd, path = tempfile.mkstemp(suffix=".mjb")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(img.tobytes())
        copy = mujoco.MjModel.from_binary_path(path)
    finally:
        os.unlink(path)
    back = _mjb(copy)
    back[at:at + 8] = np.array([model.nuserdata], np.int64).view(np.uint8)
    if copy.nuserdata != nuserdata or back.size != img.size or not np.array_equal(back, original):
        raise LayoutError("copy of the model with a larger nuserdata differs from the original")
    if len(_COPIES) >= 8:
        _COPIES.pop(next(iter(_COPIES)))
    _COPIES[id(model)] = (model, original, copy)
    return copy
