"""The compile cache (fjr_mujoco.compiled.codegen): keyed by every source that goes into a generated module,
verified when loaded, rebuilt when damaged, never fatal when unwritable; ``fjr cache info|clear``."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pytest

from fjr_mujoco.cli import main
from fjr_mujoco.compiled import codegen

TEXT = "VALUE = 41 + 1\n"


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv("FJR_CACHE_DIR", str(folder))
    monkeypatch.setattr(codegen, "_FALLBACK", None)
    yield folder
    for name in [m for m in sys.modules if m.startswith("fjr_test_")]:
        del sys.modules[name]


def load(prefix="fjr_test_mod"):
    for name in [m for m in sys.modules if m.startswith(prefix)]:  # as a new process would: not yet imported
        del sys.modules[name]
    return codegen.cached_module(TEXT, prefix, "laws")


def test_module_written_once_with_its_checksum(cache):
    mod = load()
    assert mod.VALUE == 42
    files = list((cache / "laws").glob("fjr_test_mod_*.py"))
    assert len(files) == 1 and files[0].read_text().startswith(codegen._HEADER)
    stamp = files[0].stat().st_mtime_ns
    assert load().VALUE == 42 and files[0].stat().st_mtime_ns == stamp  # loaded, not rewritten


@pytest.mark.parametrize("damage", ["truncate", "edit"])
def test_damaged_module_is_rebuilt_with_a_note(cache, capsys, damage):
    """A truncated file (as after a full disk: it used to end in a raw SyntaxError) or one edited by hand no
    longer matches its checksum: it is rewritten, with one line on stderr, and imports."""
    load()
    path = next((cache / "laws").glob("fjr_test_mod_*.py"))
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) - 6] if damage == "truncate" else raw.replace(b"41", b"40"))
    capsys.readouterr()
    assert load().VALUE == 42
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is damaged" in err[0] and "rebuilt" in err[0]
    assert path.read_bytes() == raw


def test_unwritable_cache_falls_back_to_a_temporary_folder(tmp_path, monkeypatch, capsys):
    """FJR_CACHE_DIR under a regular file cannot be created (this holds for root too, unlike a mode-0 folder):
    the module is compiled from a temporary folder, said once in one line naming the folder and the way out."""
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("FJR_CACHE_DIR", str(blocker / "cache"))
    monkeypatch.setattr(codegen, "_FALLBACK", None)
    try:
        assert load("fjr_test_ro").VALUE == 42
        assert load("fjr_test_ro2").VALUE == 42
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and str(blocker / "cache") in err[0] and "--backend python" in err[0]
        assert blocker.read_text() == "not a folder"
    finally:
        if codegen._FALLBACK is not None:
            shutil.rmtree(codegen._FALLBACK, ignore_errors=True)


def test_key_covers_every_source_of_the_compiled_wing(tmp_path, monkeypatch):
    """An edit to any file of fjr_mujoco/compiled (f64x2.py was in no key before: its code goes into the
    baselines' generated modules, which were then served stale) changes the digest every module name carries."""
    copy = tmp_path / "compiled"
    shutil.copytree(Path(codegen.__file__).parent, copy, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(codegen, "_PACKAGE", copy)
    codegen.source_digest.cache_clear()
    try:
        before = codegen.source_digest()
        codegen.source_digest.cache_clear()
        assert codegen.source_digest() == before  # deterministic
        (copy / "f64x2.py").write_text((copy / "f64x2.py").read_text() + "\n# an edit\n")
        codegen.source_digest.cache_clear()
        assert codegen.source_digest() != before
    finally:
        codegen.source_digest.cache_clear()


def test_cli_cache_info_and_clear(cache, capsys):
    load()
    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert str(cache) in out and "1 generated modules (0 damaged)" in out
    assert main(["cache", "clear"]) == 0
    assert "cleared the compile cache" in capsys.readouterr().out
    assert not (cache / "laws").exists()
    (cache / "mine.txt").parent.mkdir(parents=True, exist_ok=True)
    (cache / "mine.txt").write_text("kept")  # only the subfolders the package writes are removed
    assert main(["cache", "clear"]) == 0 and (cache / "mine.txt").read_text() == "kept"


CFUNC = "from numba import cfunc\n\n\n@cfunc('float64(float64)', cache=True)\ndef twice(x):\n    return 2.0 * x\n"


def test_a_cold_compile_says_what_and_how_long_then_is_silent(cache, caplog):
    """The first import of a generated module that numba has not compiled says what is compiled and how long it
    took (an INFO note of fjr_mujoco.compile, which `fjr` prints), keeps the time for the next estimate, and a
    warm load says nothing."""
    caplog.set_level("INFO", logger="fjr_mujoco.compile")
    for name in [m for m in sys.modules if m.startswith("fjr_test_cf")]:
        del sys.modules[name]
    mod = codegen.cached_module(CFUNC, "fjr_test_cf", "laws", announce="a test law")
    assert mod.twice.ctypes(1.5) == 3.0
    notes = [r.getMessage() for r in caplog.records if r.name == "fjr_mujoco.compile"]
    assert len(notes) == 2 and notes[0].startswith("compiling a test law") and "typically" in notes[0]
    assert notes[1].startswith("compiled a test law in ")
    assert "fjr_test_cf" in json.loads((cache / "compile_times.json").read_text())
    caplog.clear()
    for name in [m for m in sys.modules if m.startswith("fjr_test_cf")]:
        del sys.modules[name]
    codegen.cached_module(CFUNC, "fjr_test_cf", "laws", announce="a test law")
    assert [r for r in caplog.records if r.name == "fjr_mujoco.compile"] == []


SLOW_CFUNC = ("import time\n\nfrom numba import cfunc\n\ntime.sleep(1.0)  # a compile that takes a while: the other "
              "process starts meanwhile\n\n\n@cfunc('float64(float64)', cache=True)\ndef thrice(x):\n"
              "    return 3.0 * x\n")
PROBE = """
import logging, sys
from fjr_mujoco.compiled import codegen
logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stdout)
mod = codegen.cached_module({text!r}, "fjr_test_lock", "laws", announce="a locked law")
assert mod.thrice.ctypes(2.0) == 6.0
"""


def test_processes_starting_together_compile_once(cache):
    """Two processes that need the same uncompiled module at once: one compiles it (and says so), the other waits
    for it and loads numba's cached code (says nothing); both get a working function. Without the lock both
    compile: each would print its "compiling" line."""
    import os
    import subprocess
    env = dict(os.environ, FJR_CACHE_DIR=str(cache))
    code = PROBE.format(text=SLOW_CFUNC)
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=env) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [e for _, e in outs]
    compiling = [line for out, _ in outs for line in out.splitlines() if line.startswith("compiling a locked law")]
    assert len(compiling) == 1, outs
