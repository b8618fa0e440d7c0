"""A study's sample records on disk: one JSON-lines file per task, resumable, streamed back in index order.

Layout inside the sweep's output folder::

    records/000000000-000000015.jsonl    # samples 0..15, one JSON record per line, in index order

A file holds one task's records (a contiguous range of indices, ``first-last`` inclusive, 9 digits each) and is
written atomically (:mod:`fjr_mujoco.atomic`) when the task returns, so a file that exists is complete: a killed
sweep loses at most the tasks in flight. :func:`scan` lists what is done; a file that fails its check (not
JSON-lines, fewer or other indices than its name says, no final newline) is DAMAGED: it is renamed to
``<name>.damaged`` (kept, never deleted) with a one-line note on stderr, and its samples count as not done, so the
resumed sweep runs them again (the same seed gives the same records). Records are stored as
:func:`fjr_mujoco.result.write_json` would store them (NaN as null, sorted keys), one line each.

Folders written before this format (``samples/NNNNNN.json``, one file per sample) are migrated on the first
resume: their records are regrouped into ``records/`` files (contiguous runs of indices), each file checked after
it is written, and only then the per-sample files are removed (:func:`migrate_legacy`).
"""

from __future__ import annotations

import json
import os
import re
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from fjr_mujoco.atomic import write_text
from fjr_mujoco.errors import OutputError

RECORDS_DIR = "records"
LEGACY_DIR = "samples"  # one samples/NNNNNN.json per sample (fjr sweep before the batched format)
_NAME = re.compile(r"^(\d{9})-(\d{9})\.jsonl$")
#: samples per file when regrouping a legacy folder
MIGRATE_CHUNK = 1024


def task_name(first: int, last: int) -> str:
    """File name of the records of samples first..last (inclusive)."""
    return f"{first:09d}-{last:09d}.jsonl"


def record_line(rec: dict) -> str:
    """One record as one JSON line (NaN as null, sorted keys: what write_json stores, on one line)."""
    from fjr_mujoco.result import _jsonable, _nan_to_none
    return json.dumps(_nan_to_none(_jsonable(rec)), sort_keys=True, separators=(",", ":")) + "\n"


def write_task(rdir: Path, recs: list[dict]) -> Path:
    """Write one task's records (contiguous indices, in order) atomically as one file; returns its path."""
    idx = [int(r["index"]) for r in recs]
    if not idx or idx != list(range(idx[0], idx[0] + len(idx))):
        raise ValueError(f"write_task: a task's records must have contiguous indices in order, got {idx[:5]}...")
    return write_text(rdir / task_name(idx[0], idx[-1]), "".join(record_line(r) for r in recs))


def chunks(todo: Iterable[int], size: int) -> list[list[int]]:
    """``todo`` (increasing indices) cut into tasks of at most ``size`` contiguous indices (a gap starts a new
    task), so that every task's file covers one range."""
    out: list[list[int]] = []
    for i in todo:
        if out and out[-1][-1] == i - 1 and len(out[-1]) < size:
            out[-1].append(i)
        else:
            out.append([i])
    return out


def _read(path: Path, first: int, last: int) -> list[dict]:
    """The records of one file, checked; raises ValueError saying what is wrong."""
    text = path.read_text(encoding="utf-8")
    if not text.endswith("\n"):
        raise ValueError("it does not end with a newline (cut short)")
    lines = text.splitlines()
    if len(lines) != last - first + 1:
        raise ValueError(f"it holds {len(lines)} lines, its name says {last - first + 1} samples")
    recs = []
    for k, line in enumerate(lines):
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ValueError(f"line {k + 1} is not JSON ({exc.msg})") from None
        if not isinstance(rec, dict) or rec.get("index") != first + k:
            raise ValueError(f"line {k + 1} is not the record of sample {first + k}")
        recs.append(rec)
    return recs


@dataclass
class Stored:
    """What a sweep folder holds: files (first, last, path) sorted by index, and the set of done indices."""

    files: list[tuple[int, int, Path]]
    done: set[int]


def scan(out: Path, *, check: bool = True, note=None) -> Stored:
    """The complete task files under ``out/records`` (``check``: each is read and checked; a damaged one is renamed
    to ``<name>.damaged`` and ``note(message)`` called, default: print to stderr). Two files that share a sample
    are refused (OutputError naming both): the folder was edited by hand."""
    note = note or (lambda msg: print(msg, file=sys.stderr))
    rdir = out / RECORDS_DIR
    files = []
    for p in sorted(rdir.glob("*.jsonl")) if rdir.is_dir() else []:
        m = _NAME.match(p.name)
        if not m:
            continue
        first, last = int(m.group(1)), int(m.group(2))
        if check:
            try:
                if last < first:
                    raise ValueError("its name's range is empty")
                _read(p, first, last)
            except (ValueError, UnicodeDecodeError) as exc:
                bad = p.with_name(p.name + ".damaged")
                os.replace(p, bad)
                note(f"fjr sweep: {p} is damaged ({exc}); moved to {bad.name}, its {last - first + 1} samples "
                     f"run again")
                continue
        files.append((first, last, p))
    done: set[int] = set()
    prev = None
    for first, last, p in files:  # sorted by first index (zero-padded names)
        if prev is not None and first <= prev[1]:
            raise OutputError(f"{out}: {prev[2].name} and {p.name} both hold samples {first}..{min(last, prev[1])}; "
                              f"remove one of them (a sweep writes each sample once)")
        done.update(range(first, last + 1))
        prev = (first, last, p)
    return Stored(files, done)


def iter_records(out: Path, samples: int, stored: Stored | None = None) -> Iterator[dict]:
    """The records of samples 0..samples-1 in index order, one file in memory at a time. Raises OutputError
    naming the first missing sample or a file damaged since it was scanned."""
    stored = stored if stored is not None else scan(out, check=False)
    want = 0
    for first, last, p in stored.files:
        if first >= samples:
            break
        if first != want:
            break
        try:
            recs = _read(p, first, last)
        except (ValueError, UnicodeDecodeError, FileNotFoundError) as exc:
            raise OutputError(f"{p}: cannot be read ({exc}); run the same fjr sweep command again to rerun "
                              f"its samples") from None
        for rec in recs:
            if rec["index"] < samples:
                yield rec
        want = last + 1
    if want < samples:
        raise OutputError(f"{out}: holds no record of sample {want}; run the same fjr sweep command again "
                          f"to finish it")


def load_records(out: Path) -> list[dict]:
    """Every stored record of a sweep folder in index order (gaps allowed: the records that are there), those of
    an older sweep's per-sample files included; changes nothing on disk (a damaged file raises OutputError)."""
    out = Path(out)
    recs = {}
    for first, last, p in scan(out, check=False).files:
        try:
            recs.update((r["index"], r) for r in _read(p, first, last))
        except (ValueError, UnicodeDecodeError) as exc:
            raise OutputError(f"{p}: cannot be read ({exc}); run the sweep again to rerun its samples") from None
    ldir = out / LEGACY_DIR
    for p in ldir.glob("[0-9]*.json") if ldir.is_dir() else []:
        if p.stem.isdigit() and int(p.stem) not in recs:
            recs[int(p.stem)] = json.loads(p.read_text(encoding="utf-8"))
    return [recs[i] for i in sorted(recs)]


def migrate_legacy(out: Path, *, note=None) -> int:
    """Regroup a legacy ``out/samples/NNNNNN.json`` folder into ``out/records`` files (see the module
    docstring); returns the number of records moved. A per-sample file that is not a record of its index is
    refused (OutputError naming it). Idempotent: a sample already in a records file has its legacy file removed
    (an earlier migration stopped between writing and removing)."""
    note = note or (lambda msg: print(msg, file=sys.stderr))
    ldir = out / LEGACY_DIR
    if not ldir.is_dir():
        return 0
    legacy = {}
    for p in ldir.glob("[0-9]*.json"):
        if p.stem.isdigit():
            legacy[int(p.stem)] = p
    if not legacy:
        return 0
    have = scan(out, check=True, note=note).done
    for i in sorted(set(legacy) & have):
        legacy.pop(i).unlink()
    recs = {}
    for i, p in sorted(legacy.items()):
        try:
            rec = json.loads(p.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise OutputError(f"{p}: a per-sample record of an older fjr sweep is not JSON ({exc}); delete it to "
                              f"run sample {i} again") from None
        if not isinstance(rec, dict) or rec.get("index") != i:
            raise OutputError(f"{p}: is not the record of sample {i}; delete it to run that sample again")
        recs[i] = rec
    rdir = out / RECORDS_DIR
    for task in chunks(sorted(recs), MIGRATE_CHUNK):
        path = write_task(rdir, [recs[i] for i in task])
        _read(path, task[0], task[-1])  # written and readable before the originals go
        for i in task:
            legacy[i].unlink()
    try:
        ldir.rmdir()
    except OSError:  # other files in it: left alone
        pass
    note(f"fjr sweep: {out}: moved {len(recs)} per-sample records from {LEGACY_DIR}/ (an older fjr sweep's "
         f"format) into {RECORDS_DIR}/")
    return len(recs)
