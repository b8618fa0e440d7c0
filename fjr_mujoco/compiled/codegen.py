"""Generated modules and their cache: the control callback written from its template, and every generated law
module, imported from the cache folder.

The cache folder is ``FJR_CACHE_DIR`` (default ``~/.cache/fjr_mujoco``). A generated module is stored under a name
hashed from its text and from :func:`source_digest` (every source file of this subpackage, which is all the code
a generated module imports or inlines, and the versions of numba, MuJoCo and CasADi), so an edit to any of them
is never served stale. Each file starts with a header line holding the SHA-256 of its body; a file whose body
does not match (a truncated write after a full disk, an edit by hand) or that does not import is rewritten, with
a one-line note on stderr. An unwritable cache folder is not an error: the modules go to a temporary folder for
this process (compiled again by the next process), said once in one line. ``fjr cache info|clear``
(:func:`cache_info`, :func:`clear_cache`) shows and empties the folder.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import json
import logging
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from contextlib import contextmanager
from functools import cache
from pathlib import Path

import mujoco
import numba

from fjr_mujoco.atomic import write_text
from fjr_mujoco.compiled.buffer import NWARNING
from fjr_mujoco.compiled.kernel import Kernel
from fjr_mujoco.compiled.layout import DataLayout, LayoutError, data_layout
from fjr_mujoco.memo import SUBFOLDER as SETUP
from fjr_mujoco.memo import cache_dir, installed_version, sources_digest

#: The subfolders of the cache folder this package writes: generated modules (numba's own cache sits in their
#: __pycache__) and the set-up values of :mod:`fjr_mujoco.memo` (the bound design, the link modes).
SUBFOLDERS = ("callbacks", "laws", SETUP)
_HEADER = "# fjr-cache body-sha256="
#: What is compiled and how long it took, at INFO level: silent in library use, shown by ``fjr`` (cli.main).
COMPILE_LOG = logging.getLogger("fjr_mujoco.compile")
_PACKAGE = Path(__file__).parent
#: Files outside this subpackage whose functions a compiled law runs (njit-ed there): the DSC's command-limit steps
INLINED = (_PACKAGE.parent / "controllers" / "dsc.py",)


@cache
def source_digest() -> str:
    """SHA-256 over every source file of :mod:`fjr_mujoco.compiled` (path and bytes, in path order), the plain-layer
    files whose functions the compiled laws inline (:data:`INLINED`) and the versions of numba, MuJoCo and CasADi:
    what a generated module's compiled form may depend on."""
    inlined = tuple(hashlib.sha256(f.read_bytes()).hexdigest() for f in INLINED)
    return sources_digest(_PACKAGE, (numba.__version__, mujoco.__version__, installed_version("casadi"), *inlined))


def _note(text: str) -> None:
    sys.stderr.write(f"fjr: note: {text}\n")


_FALLBACK: Path | None = None


def _writable_folder(folder: Path) -> Path:
    """``folder`` if generated modules can be written there, else this process's temporary folder (said once)."""
    global _FALLBACK
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=folder, prefix=".probe.", delete=True)
        probe.close()
        return folder
    except OSError as exc:
        if _FALLBACK is None:
            _FALLBACK = Path(tempfile.mkdtemp(prefix="fjr_cache_"))
            _note(f"compile cache {folder} is not writable ({exc.strerror or exc}); compiling into a temporary "
                  f"folder for this process ({_FALLBACK}; set FJR_CACHE_DIR to a writable folder to keep the "
                  "compiled code, or use --backend python)")
        return _FALLBACK / folder.name


def _body_ok(path: Path) -> bool:
    try:
        raw = path.read_bytes()
    except OSError:
        return False
    head, sep, body = raw.partition(b"\n")
    return bool(sep) and head.decode("ascii", "replace") == _HEADER + hashlib.sha256(body).hexdigest()


def _import(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return module


_TIMES = "compile_times.json"  # in the cache folder: seconds the last compile of each module kind took


def _compile_times(root: Path) -> dict:
    try:
        return json.loads((root / _TIMES).read_text())
    except (OSError, ValueError):
        return {}


def _numba_cached(folder: Path, name: str) -> bool:
    """Whether numba's on-disk cache holds compiled code of the generated module ``name`` in ``folder``."""
    return any((folder / "__pycache__").glob(f"{name}.*.nbi"))


def _load(name: str, path: Path):
    try:
        return _import(name, path)
    except SyntaxError as exc:  # a damaged file that still matched its header cannot happen; say so if it does
        raise LayoutError(f"compile cache: {path} does not import ({exc}); run 'fjr cache clear'") from exc


@contextmanager
def _compile_lock(folder: Path, name: str):
    """An exclusive lock on ``folder/.name.lock`` (POSIX ``flock``) while a module is compiled, so that processes
    starting together (test workers, a sweep's pool) compile it once: the others wait, then load numba's cached
    code. Where no lock can be taken (no ``fcntl``, an unwritable folder) each process compiles on its own, as
    before."""
    try:
        import fcntl
        f = open(folder / f".{name}.lock", "a")  # noqa: SIM115 (held for the block)
    except (ImportError, OSError):
        yield
        return
    with f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX)
        except OSError:
            pass
        yield


def _module_name(text: str, prefix: str, key: tuple[str, ...]) -> str:
    h = hashlib.sha256()
    for part in (text, *key, source_digest()):
        h.update(part.encode() + b"\0")
    return f"{prefix}_{h.hexdigest()[:16]}"


def cached_module(text: str, prefix: str, subfolder: str, key: tuple[str, ...] = (), *,
                  announce: str | None = None):
    """Import the generated module source ``text`` from the cache folder's ``subfolder``, written there once
    (atomically, with its header) under ``prefix`` and a hash of the text, ``key`` (anything else its compiled
    form depends on) and :func:`source_digest`, and registered in ``sys.modules`` under that name: numba's on-disk
    cache, and generated modules importing each other, find it by name. A damaged file is rewritten (one note).

    ``announce``: what the module is, for a user. Where numba has no compiled code of it yet (its import compiles
    it: the control callback is compiled eagerly), :data:`COMPILE_LOG` says what is compiled and about how long
    it takes (the last compile of the same kind in this cache folder, else the typical range), then the time it
    took, which is kept for the next estimate."""
    name = _module_name(text, prefix, key)
    if name in sys.modules:
        return sys.modules[name]
    folder = _writable_folder(cache_dir() / subfolder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.py"
    body = text.encode()
    content = f"{_HEADER}{hashlib.sha256(body).hexdigest()}\n{text}"
    if not path.exists():
        write_text(path, content)
    elif not _body_ok(path):
        _note(f"compile cache: {path} is damaged (its text does not match its checksum); rebuilt")
        for stale in (folder / "__pycache__").glob(f"{name}.*"):
            stale.unlink(missing_ok=True)
        write_text(path, content)

    def compiled() -> bool:
        return _numba_cached(folder, name)

    if compiled():
        return _load(name, path)
    with _compile_lock(folder, name):  # one process compiles, the others wait and then load what it wrote
        cold = announce is not None and not compiled()
        if cold:
            times = _compile_times(cache_dir())
            last = times.get(prefix)
            COMPILE_LOG.info(f"compiling {announce} (once per code version in {cache_dir()}; "
                             + (f"about {last:.0f} s, as last time)" if last else "typically 10-40 s)"))
            t0 = time.perf_counter()
        module = _load(name, path)
        if cold:
            took = time.perf_counter() - t0
            COMPILE_LOG.info(f"compiled {announce} in {took:.1f} s")
            try:
                write_text(cache_dir() / _TIMES, json.dumps(_compile_times(cache_dir()) | {prefix: round(took, 1)},
                                                            indent=1, sort_keys=True))
            except OSError:  # an unwritable cache keeps no estimate
                pass
    return module


def _callback_text(layout: DataLayout) -> str:
    """The control callback's module text for this mjData layout."""
    if (layout.time % 8 or any(getattr(layout, f) % 8 for f in DataLayout.POINTERS) or layout.badqacc_number % 4
            or layout.warning % 4):
        raise LayoutError(f"mjData offsets are not aligned: {layout}")
    TIME, NUM, WARN = layout.time // 8, layout.badqacc_number // 4, layout.warning // 4
    CTRL, QFRC, UD, SENS, ACTF = (getattr(layout, f) // 8 for f in DataLayout.POINTERS)
    words = max(TIME, CTRL, QFRC, UD, SENS, ACTF, NUM // 2, (WARN + 2 * NWARNING) // 2) + 1
    return _fill((_PACKAGE / "callback_template.py").read_text(),  # read, never imported: cfuncs compile eagerly
                 "# @LAYOUT", f"TIME, NUM, CTRL, QFRC, UD, SENS, ACTF, WORDS, WARN, NW = {TIME}, {NUM}, {CTRL}, "
                 f"{QFRC}, {UD}, {SENS}, {ACTF}, {words}, {WARN}, {NWARNING}  # @LAYOUT")


def _make_callback(layout: DataLayout):
    """The cfunc void(mjModel*, mjData*) running the law of the sim buffer found through userdata.

    The cfunc is :mod:`fjr_mujoco.compiled.callback_template` with the layout's offsets filled in, compiled with
    numba's on-disk cache under a name hashed from that text and :func:`source_digest`: one callback for every law
    (the buffer holds the address of the law's entry, :func:`law_entry`), compiled once per code version.
    """
    return cached_module(_callback_text(layout), "fjr_cb", "callbacks", announce="the control loop").callback


def compile_loop_in_background():
    """Where numba has no compiled control loop in the cache folder yet, start a process that compiles it and
    return it (else None): the caller's set-up and its law's compile then run meanwhile, on another core, and its
    own :func:`compiled_callback` waits on the loop's compile lock and loads what that process wrote (in any order:
    if the caller gets there first, it compiles the loop itself and the other process only loads it). Said in one
    note of :data:`COMPILE_LOG`. A process that cannot be started is no error: the loop is then compiled where it is
    needed, as without this."""
    import subprocess
    layout = data_layout()
    name = _module_name(_callback_text(layout), "fjr_cb", ())
    folder = cache_dir() / "callbacks"
    if _writable_folder(folder) != folder:  # nowhere to leave it for this process
        return None
    if name in sys.modules or _numba_cached(folder, name):
        return None
    try:
        proc = subprocess.Popen([sys.executable, "-c", "from fjr_mujoco.compiled.codegen import compiled_callback; "
                                 "compiled_callback()"], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, env=dict(os.environ, FJR_CACHE_DIR=str(cache_dir())))
    except OSError:
        return None
    last = _compile_times(cache_dir()).get("fjr_cb")
    COMPILE_LOG.info(f"compiling the control loop in a background process while the run is set up (once per code "
                     f"version in {cache_dir()}; " + (f"about {last:.0f} s)" if last else "typically 10-40 s)"))
    return proc


def _fill(src: str, mark: str, line: str) -> str:
    """``src`` with its one line ending in ``mark`` replaced by ``line``."""
    lines = src.splitlines()
    at = [i for i, x in enumerate(lines) if x.endswith(mark)]
    if len(at) != 1:
        raise LayoutError(f"template: {len(at)} lines end with {mark!r}, expected 1")
    lines[at[0]] = line
    return "\n".join(lines) + "\n"


def _make_entry(law: Callable, announce: str):
    """The cfunc void(double *buffer, double t) running ``law`` on the buffer's sections:
    :mod:`fjr_mujoco.compiled.law_entry_template` with the law filled in, compiled with numba's on-disk cache under a
    name hashed from that text, :func:`source_digest` and the law's own source file (a law registered from outside
    this subpackage, or a generated one): a later process loads it instead of compiling it again (numba's cache
    does not follow changes in called functions, hence the hash)."""
    mod, name = law.py_func.__module__, law.py_func.__name__
    text = _fill((_PACKAGE / "law_entry_template.py").read_text(), "# @LAW",
                 f"from {mod} import {name} as law  # @LAW")
    key = (Path(inspect.getsourcefile(law.py_func)).read_text(),)
    return cached_module(text, f"fjr_law_{name}", "callbacks", key, announce=announce).entry


_CALLBACKS: dict[DataLayout, object] = {}
_ENTRIES: dict[str, object] = {}


def compiled_callback(kernel: Kernel | None = None, layout: DataLayout | None = None):
    """The process's control callback for this mjData layout (compiled on first use), the same for every kernel;
    ``kernel``: when given, its law's entry is compiled too (:func:`law_entry`), before the callback."""
    layout = layout or data_layout()
    if kernel is not None:  # first: a loop compiling in the background (compile_loop_in_background) is then done
        law_entry(kernel)
    if layout not in _CALLBACKS:
        _CALLBACKS[layout] = _make_callback(layout)
    return _CALLBACKS[layout]


def law_entry(kernel: Kernel):
    """The process's compiled entry of this kernel's law (compiled on first use); its ``.address`` goes into the
    sim buffer (``make_buffer(law=...)``)."""
    if kernel.key not in _ENTRIES:
        _ENTRIES[kernel.key] = _make_entry(kernel.law, f"the control law '{kernel.key}'")
    return _ENTRIES[kernel.key]


def cache_info() -> dict:
    """The cache folder, and per subfolder: generated modules, numba cache files and their bytes."""
    root = cache_dir()
    out = {"folder": str(root), "exists": root.is_dir(), "subfolders": {}}
    for sub in SUBFOLDERS:
        files = [f for f in (root / sub).rglob("*") if f.is_file()] if (root / sub).is_dir() else []
        out["subfolders"][sub] = {"modules": sum(f.suffix == ".py" for f in files),
                                  "damaged": sum(f.suffix == ".py" and not _body_ok(f) for f in files),
                                  "numba_files": sum(f.suffix in (".nbi", ".nbc") for f in files),
                                  "values": sum(f.suffix == ".pkl" for f in files),
                                  "bytes": sum(f.stat().st_size for f in files)}
    return out


def clear_cache() -> int:
    """Remove the cache folder's generated modules and numba's cache of them; returns the bytes freed. Only the
    subfolders this package writes are touched."""
    root, freed = cache_dir(), 0
    for sub in SUBFOLDERS:
        folder = root / sub
        if folder.is_dir():
            freed += sum(f.stat().st_size for f in folder.rglob("*") if f.is_file())
            shutil.rmtree(folder)
    return freed
