"""Compiled kernels for the hot loops: the flatness test (§3), the Gauss
map clustering (§3, eq. 3–4), the cluster analysis (§3, Analysis), the
denoising projection (core/detect/noise.py), the fold test's plane
moments (core/detect/folds.py) and the kNN rows from cells
(core/detect/cell_grid.py), per point, with numba.

numba is optional. Where it imports (the bundled wheels in Blender, the dev
venv), :func:`load` returns this module's compiled functions; where it does
not (a numpy numba does not support, an unbundled install), it returns None
and the numpy paths in core/detect/flatness.py, core/detect/clustering.py,
core/detect/classify.py, core/detect/noise.py and core/detect/folds.py
run. Both give the same results; tests compare them on random and real
neighbourhoods.
``SHARP_FEATURES_KERNELS=numpy`` in the environment forces the numpy paths,
``SHARP_FEATURES_KERNELS=jit`` numba's compile at run time.

Ahead of time: tools/build_kernels.py compiles the same kernels, with the
same options, into an extension module beside this file
(``_sharp_kernels_<digest>``, named by the digest of their sources, with
a table of its signatures beside it; :func:`_ahead_of_time`). Where one
for these sources and this Python is there, :func:`load` imports it and
numba is not imported at all: a process pays 1 ms for the kernels instead
of numba's import and its first use (0.3 to 0.6 s, docs/results.md,
Speed), and a first session compiles nothing. Its wrappers trust the
types they are given, so each call is checked against the signatures
first (:class:`AheadOfTime`); a call that fits none goes to numba's
kernel, which compiles it.

numba compiles the kernels on a machine's first run (measured in
docs/results.md, Speed) and caches the machine code, by default beside this
module. ``SHARP_FEATURES_KERNEL_CACHE`` names another folder: Blender's
extension sets it to its user folder (operators/kernel_cache.py), since its
own folder is replaced at every upgrade and may be read-only.

That first compile runs in a child Python (:func:`_compile_in_child`), and
this process then reads what it cached. numba's compiler is Python code
that holds the GIL for seconds at a time, so compiled here it would stall
the cancel poll and Blender's interface (measured: a 6.4 s gap between
polls); waiting on a child holds nothing. A marker in the cache folder,
named by the text of the kernels' sources and the numba and Python
versions (:func:`_warm_marker`), says that the cache is warm, so that
later runs start no child. Where it is missing, the cache is first emptied
of these kernels, since numba's own cache would keep a kernel whose file is
unchanged even where a module it imports has changed.

Why compiled: each stage is a few hundred small operations per point on a
neighbourhood's k(k−1)/2 lines. numpy must spread that over dozens of
whole-array passes per block (one per merge round of the clustering), and on
noisy clouds it spends more time in that bookkeeping than in arithmetic
(the profiles before and after: docs/results.md, Speed).

The kernels release the GIL (``nogil``), so the feature test's threads
(core/detect/classify.py) run them on every core; numba's own parallel layer is
not used, since its default thread pool may not be entered from several
threads at once.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import json
import os
import re
import subprocess
import sys
import threading
from functools import lru_cache

from ..progress import call_polling

ENV = "SHARP_FEATURES_KERNELS"
CACHE_ENV = "SHARP_FEATURES_KERNEL_CACHE"


#: One load at a time: the detector's helper thread, its stages and Blender's
#: start-up load may ask at once, and two compiles side by side would only
#: race for the same cache files. Re-entrant: the ahead-of-time kernels' load
#: may hand a call that fits none of their signatures to numba's.
_LOADING = threading.RLock()

#: The kernels that the detector calls (each run once by :func:`_try_each`),
#: the ones that tools/build_kernels.py compiles ahead of time.
KERNELS = ("deviation", "flat_flags", "triangle_lines", "deviation_levels", "repeated_share",
           "plane_fits", "filter_normals", "crease_keeping_heights", "crease_keeping_moves",
           "plane_moments", "own_sheet_rows", "cluster_labels", "cluster_merges", "grid_nearest",
           "bounds", "cell_keys", "analyse_points")
#: The ahead-of-time module's name: this, then 16 hex digits of the
#: kernels' sources (:func:`ahead_of_time_name`).
AOT_PREFIX = "_sharp_kernels_"


#: The folder of core/: its parent is the root that a child Python imports
#: ``core`` from, whatever package this extension is installed as.
_HERE = os.path.dirname(os.path.abspath(__file__))
_ROOT = os.path.dirname(os.path.dirname(_HERE))
#: The module of the kernels; :func:`kernel_sources` follows its imports.
_KERNELS = "numba_kernels.py"
#: The child's whole program: the kernels loaded with the parent's
#: ``sys.path`` and the extension's root before it.
_CHILD = ("import json, os, sys; sys.path[:0] = json.loads(sys.argv[1]); "
          "from core.detect import kernels; "
          "kernels._load_here(os.environ.get(kernels.CACHE_ENV, '').strip())")
#: A child that has not finished by then is stopped, and the compile is done here.
CHILD_TIMEOUT = 900.0
#: ``from .module import names`` and ``from . import modules``, at any
#: indent: a pattern, not a parse, since this runs at every process's start
#: (a parse of the kernels' 100 kB took 0.1 s).
_RELATIVE_IMPORT = re.compile(r"^[ \t]*from[ \t]+\.(\w*)[ \t]+import[ \t]+(\([^)]*\)|[^\n]*)", re.M)
#: The warm marker: ``sharp_features_kernels_<digest>.warm`` in the cache folder.
_MARKER = re.compile(r"^sharp_features_kernels_[0-9a-f]{16}\.warm$")
#: numba's folder for a source folder (``detect_<sha1 of its path>``) in a
#: cache folder.
_NUMBA_FOLDER = re.compile(r"^detect_[0-9a-f]{40}$")


@lru_cache(maxsize=1)
def _compiled():
    """The kernels ahead of time where they are built for these sources,
    else numba's (:func:`_compiled_jit`)."""
    with _LOADING:
        ahead = _ahead_of_time()
        if ahead is not None:
            try:
                _try_each(ahead)
                return ahead
            except Exception:  # a module that cannot run here: numba's, as without it
                pass
        return _compiled_jit()


@lru_cache(maxsize=1)
def _compiled_jit():
    with _LOADING:
        cache_dir = os.environ.get(CACHE_ENV, "").strip()
        marker = _warm_marker(cache_dir)
        cold = marker is not None and not os.path.exists(marker)
        if cold:
            # numba would keep what it cached for a kernel whose own file is
            # unchanged, even where a module it imports has changed.
            _forget_stale_kernels(os.path.dirname(marker))
            _compile_in_child()
        try:
            numba_kernels = _load_here(cache_dir)
        except Exception:  # no numba, numba refusing this numpy, or a failed compile
            return None
        if cold:
            try:
                with open(marker, "w", encoding="utf-8") as out:
                    out.write("the kernels' cache beside this file is warm\n")
            except OSError:
                pass  # the next run asks a child again; it then compiles nothing
        return numba_kernels


def _load_here(cache_dir: str):
    """The kernels imported and run once in this process (a cache read, or
    the compile itself where the cache is cold)."""
    numba_kernels = _import_kernels(cache_dir)
    _try_each(numba_kernels)
    return numba_kernels


def kernel_sources() -> list[str]:
    """The files of core/detect whose text decides the kernels' machine
    code: numba_kernels.py and every module of the package that it imports,
    directly or not (numba freezes their constants into the machine code
    and compiles the jitted functions it calls into their callers), and
    this module, whose :func:`_try_each` fixes the kernels' signatures.

    numba's own cache checks only the file a function is defined in: after
    a change of a constant in gauss_map.py, or of a helper in numba_eigen.py
    alone (an upgrade of the extension, whose cache in the user folder is
    kept), it would run the old machine code. So the warm marker is named
    by all of these (:func:`_warm_marker`), and a cold cache is emptied of
    these kernels before they compile (:func:`_forget_stale_kernels`)."""
    todo, seen = [_KERNELS], []
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.append(name)
        with open(os.path.join(_HERE, name), "rb") as source:
            text = source.read().decode("utf-8")
        for module, names in _RELATIVE_IMPORT.findall(text):
            found = [module] if module else re.findall(r"\w+", names)
            todo.extend(f"{m}.py" for m in found if os.path.isfile(os.path.join(_HERE, f"{m}.py")))
    return sorted(set(seen) | {os.path.basename(__file__)})


def _warm_marker(cache_dir: str) -> str | None:
    """The path of the file that says the cache is warm for these kernels:
    ``sharp_features_kernels_<digest>.warm`` in ``cache_dir`` (or, where none
    is given, in ``__pycache__`` beside this module, where numba then
    caches), the digest of the numba and Python versions, the platform and
    the text of :func:`kernel_sources`. None where numba is missing, the
    sources are not on disk (imported from an archive: numba caches nothing
    then) or the folder cannot be made or written: the kernels then compile
    in this process, as numba's own fallback folder is not ours to mark.

    numba's own folder inside the cache folder is already 48 characters
    long and its file names up to 69 (with a write's temporary suffix), so
    the cache adds no folder of its own: on Windows, whose paths stop at
    260 characters unless long paths are enabled, Blender's user folder
    leaves room for a user name of about 30 characters as it is."""
    try:
        import numba  # the kernels' load imports it next in any case
    except Exception:  # not installed, or refusing this numpy
        return None
    digest = _sources_digest(f"{numba.__version__} {sys.version} {sys.platform}")
    if digest is None:
        return None
    folder = cache_dir or os.path.join(_HERE, "__pycache__")
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError:
        return None
    if not os.access(folder, os.W_OK):
        return None
    return os.path.join(folder, f"sharp_features_kernels_{digest.hexdigest()[:16]}.warm")


def _sources_digest(prefix: str):
    """sha256 of ``prefix`` and the names and text of :func:`kernel_sources`,
    or None where they cannot be read (imported from an archive)."""
    digest = hashlib.sha256(prefix.encode())
    try:
        for name in kernel_sources():
            with open(os.path.join(_HERE, name), "rb") as source:
                digest.update(name.encode() + b"\0" + source.read() + b"\0")
    except (OSError, UnicodeDecodeError):
        return None
    return digest


#: The ahead-of-time module's format (the table beside it), in its digest:
#: a module built by another format is another name, so never read.
AOT_FORMAT = 1


def ahead_of_time_name() -> str | None:
    """``_sharp_kernels_<16 hex>``: the name of the ahead-of-time module that
    holds these kernels (the digest of AOT_FORMAT and the text of
    :func:`kernel_sources`), or None where the sources are not on disk. The
    Python version and platform are in the module file's own suffix
    (``.cpython-311-x86_64-linux-gnu.so``), so one name serves every build
    of the same sources, and a module built from other sources is never
    imported: after an upgrade a stale one is passed over, and numba's
    kernels run."""
    digest = _sources_digest(f"ahead of time {AOT_FORMAT}")
    return None if digest is None else AOT_PREFIX + digest.hexdigest()[:16]


#: The /proc/cpuinfo fields that list the instruction-set flags (x86's,
#: ARM's), and those that name the processor with them (this_cpu).
_CPU_FLAG_FIELDS = ("flags", "Features")
_CPU_FIELDS = ("vendor_id", "model name", *_CPU_FLAG_FIELDS)


def _field(line: str) -> str:
    """The field name of a /proc/cpuinfo line."""
    return line.split(":")[0].strip()


def _cpu_lines() -> list[str]:
    """The first processor's vendor, model and instruction-set flags in
    /proc/cpuinfo, or [] where it cannot be read (not Linux)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as info:
            text = info.read(1 << 16)
    except OSError:
        return []
    return [line for line in text.split("\n\n")[0].splitlines() if _field(line) in _CPU_FIELDS]


def _cpu_flags(lines: list[str]) -> set[str]:
    """The instruction-set flags of :func:`_cpu_lines`."""
    return {flag for line in lines if _field(line) in _CPU_FLAG_FIELDS
            for flag in line.split(":", 1)[1].split()}


def this_cpu(lines: list[str] | None = None) -> str | None:
    """16 hex digits that name this machine's processor (:func:`_cpu_lines`,
    or the ``lines`` already read), or None where it cannot be read. A
    module built for the processor it was built on (tools/build_kernels.py's
    default) is loaded only where this is the same: on another, its
    instructions could be missing, which kills the process rather than
    raising."""
    lines = _cpu_lines() if lines is None else lines
    return hashlib.sha256("\n".join(lines).encode()).hexdigest()[:16] if lines else None


def _cpu_fits(table: dict, lines: list[str] | None = None) -> bool:
    """Whether this processor (``lines`` of :func:`_cpu_lines`, read here
    where not given) runs the module of ``table``: built for any processor
    of its platform (``generic``), for this one (:func:`this_cpu`), or for a
    level of the instruction set whose flags this one has (the zips'
    x86-64-v3: AVX2 and FMA, every x86 processor since 2013-15)."""
    lines = _cpu_lines() if lines is None else lines
    cpu = table["cpu"]
    if cpu == "generic" or cpu == this_cpu(lines):
        return True
    needs = table.get("flags")
    return bool(needs) and set(needs) <= _cpu_flags(lines)


def _ahead_of_time_places(name: str):
    """(module to import, folder of its table) for each place where the
    module ``name`` may be, in order: beside this file (``make kernels``),
    then at the top level (a zip's wheel, installed into Blender's
    site-packages for the extension: tools/build_extension.py). The second
    is looked up only where the first is not taken."""
    yield f"{__package__}.{name}", _HERE
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return
    if spec is not None and spec.origin:
        yield name, os.path.dirname(spec.origin)


def _ahead_of_time():
    """The :class:`AheadOfTime` kernels that tools/build_kernels.py built for
    these sources, this Python and this processor (:func:`_cpu_fits`), from
    the first of :func:`_ahead_of_time_places` that has them, with their
    table beside them. None where there is none (not built, built for
    another Python, platform, processor or from other sources) or it does
    not load."""
    name = ahead_of_time_name()
    if name is None:
        return None
    cpu = _cpu_lines()
    for module, folder in _ahead_of_time_places(name):
        try:
            with open(os.path.join(folder, name + ".json"), encoding="utf-8") as table:
                info = json.load(table)
            if _cpu_fits(info, cpu):
                return AheadOfTime(importlib.import_module(module), info)
        except (OSError, ValueError, ImportError, KeyError, AttributeError, TypeError):
            pass
    return None


class AheadOfTime:
    """The kernels of an ahead-of-time module, as attributes named as in
    numba_kernels, each called through a check of its arguments.

    The module's wrappers convert what they are given as if it had the
    types of their signature: a float32 array read as float64 reads past
    its end. numba's dispatcher looks at the types first and compiles for
    new ones; here a call whose arguments fit none of a kernel's signatures
    goes to numba's kernel (:func:`_compiled_jit`), and its name is added
    to ``misses`` (the tests hold it empty after every kind of run).
    numba_version: the numba that compiled the module."""

    def __init__(self, module, table: dict):
        self.numba_version = str(table["numba"])
        self.misses: list[str] = []
        for name in KERNELS:
            variants = tuple((getattr(module, export), tuple(_argument_check(a) for a in args))
                             for export, args in table["kernels"][name])
            if not variants:
                raise KeyError(name)
            setattr(self, name, _CheckedKernel(self, name, variants))


class _CheckedKernel:
    """One kernel of :class:`AheadOfTime`: its compiled variants, each with
    a check per argument (:func:`_argument_check`)."""

    def __init__(self, owner: AheadOfTime, name: str, variants: tuple):
        self.owner, self.name, self.variants = owner, name, variants

    def __call__(self, *args):
        for function, checks in self.variants:
            if len(args) == len(checks) and all(fits(a) for fits, a in zip(checks, args, strict=True)):
                return function(*args)
        self.owner.misses.append(self.name)
        jit = _compiled_jit()
        if jit is None:
            raise TypeError(f"kernel {self.name}: no compiled signature fits the arguments, "
                            "and numba is not there to compile one")
        return getattr(jit, self.name)(*args)


def _argument_check(spec: str):
    """A test of one argument against a signature's ``spec`` as
    tools/build_kernels.py writes it: ``int``, ``float`` or ``bool`` (the
    Python or numpy scalars that numba types as int64, float64 and
    boolean), or ``<dtype>:<ndim>`` (an array of that dtype and dimension,
    C-contiguous, writable and aligned: numba's ``Array(..., 'C')``)."""
    import numpy as np

    scalars = {"int": (int, np.int64), "float": (float, np.float64), "bool": (bool, np.bool_)}
    if spec in scalars:
        kinds = scalars[spec]
        return lambda value: type(value) in kinds
    dtype_text, ndim_text = spec.rsplit(":", 1)
    dtype, ndim = np.dtype(dtype_text), int(ndim_text)

    def fits(value) -> bool:
        if type(value) is not np.ndarray or value.ndim != ndim or value.dtype != dtype:
            return False
        flags = value.flags
        return flags.c_contiguous and flags.writeable and flags.aligned

    return fits


def _forget_stale_kernels(folder: str) -> None:
    """Delete what ``folder`` holds of these kernels from other sources or
    versions: numba's files of them, beside it or in numba's folders in it,
    and the warm markers, matched by name only (anything else stays, and
    a folder of numba's stays where something else is in it), so that the
    next load compiles every kernel afresh. Best effort: what cannot be
    read or removed stays."""
    try:
        names = os.listdir(folder)
        modules = "|".join(re.escape(name[:-3]) for name in kernel_sources())
    except (OSError, UnicodeDecodeError):
        return
    # numba's files of a module's functions, and a write's leftover
    # temporary file: numba_eigen.largest-30.py311.1.nbc(.tmp.<16 hex>).
    numba_file = re.compile(rf"^(?:{modules})\..+\.nb[ic](?:\.tmp\.[0-9a-f]{{16}})?$")
    for name in names:
        path = os.path.join(folder, name)
        if numba_file.match(name) or _MARKER.match(name):
            _remove(path)
        elif _NUMBA_FOLDER.match(name) and os.path.isdir(path):
            try:
                for inner in os.listdir(path):
                    if numba_file.match(inner):
                        _remove(os.path.join(path, inner))
                os.rmdir(path)  # only where nothing else was in it
            except OSError:
                pass


def _remove(path: str) -> None:
    try:
        os.remove(path)
    except OSError:
        pass


def _compile_in_child() -> bool:
    """Compile the kernels into numba's cache in a child Python; True when it
    finished well. The wait holds no GIL. Where no child can run (no Python
    executable: an embedding that gives none), it fails and the caller
    compiles here, as before."""
    executable = sys.executable
    if not executable or not os.path.basename(executable).lower().startswith("python"):
        return False
    try:
        done = subprocess.run(
            [executable, "-I", "-B", "-c", _CHILD,
             json.dumps([_ROOT, *(str(entry) for entry in sys.path)])],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            timeout=CHILD_TIMEOUT, creationflags=getattr(subprocess, "CREATE_NO_WINDOW", 0))
    except (OSError, ValueError, subprocess.SubprocessError):
        return False
    return done.returncode == 0


def _import_kernels(cache_dir: str):
    """core/detect/numba_kernels.py, imported with numba's cache in
    ``cache_dir`` when one is given. numba picks a function's cache folder
    when the function is decorated, from ``numba.config.CACHE_DIR``, so it
    is set for the import alone and then given back: other users of numba
    in the same process (other add-ons) keep theirs."""
    if not cache_dir:
        from . import numba_kernels
        return numba_kernels
    import numba
    before = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = cache_dir
    try:
        from . import numba_kernels
    finally:
        numba.config.CACHE_DIR = before
    return numba_kernels


def _try_each(k) -> None:
    """Run each kernel once on a tiny input: it loads their machine code
    (from numba's cache, or compiles it the first time on a machine), and a
    kernel that cannot run here fails now, so that the numpy path takes over
    instead of the run failing halfway."""
    import numpy as np

    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.5]], dtype=np.float64)
    centres = np.zeros(1, dtype=np.int64)
    nbr = np.array([[1, 2, 3]], dtype=np.int64)
    k.deviation(points, centres, nbr, 3, 0.17, np.empty(1))
    for mean in (0, 1):  # without and with the mean's flags
        k.flat_flags(points, centres, nbr, 3, 0.17, 0.2, np.empty(1, dtype=bool),
                     np.empty(mean, dtype=bool))
    k.triangle_lines(points, centres, nbr, 3, 0.17, np.empty((1, 3, 3)), np.empty((1, 3), dtype=bool))
    k.deviation_levels(points, centres, nbr, 3, np.array([3], dtype=np.int64), 0.17,
                       np.empty((1, 1)))
    k.repeated_share(points, centres, nbr, 3, 0.17, 0.99, np.empty(1))
    k.plane_fits(points, np.array([[0, 1, 2, 3]], dtype=np.int64), np.empty((1, 3)),
                 np.empty((1, 3)), np.empty(1))
    row = np.array([[0, 1, 2, 3]], dtype=np.int64)
    k.filter_normals(points, 0, row, 1.0, np.empty((1, 3)))
    k.crease_keeping_heights(points, 0, row, points, points, np.ones(4), 1.0, np.empty((1, 4)),
                             np.empty((1, 4)))
    k.crease_keeping_moves(points, 0, row, points, np.zeros((1, 4)), np.ones((1, 4)),
                           np.empty((1, 3)))
    k.plane_moments(points, np.array([[0, 1, 2, 3]], dtype=np.int64), 2, np.empty(1), np.empty(1))
    k.own_sheet_rows(points, np.array([[0, 1, 2, 3]], dtype=np.int64), 2, 3, 0.1, 0.375,
                     np.empty((1, 2), dtype=np.int64), np.empty(1, dtype=bool))
    lines = np.zeros((1, 3, 3))
    lines[0, :, 2] = 1.0
    k.cluster_labels(lines, np.ones((1, 3), dtype=bool), np.full(1, 0.1),
                     np.empty((1, 3), dtype=np.int64))
    k.cluster_merges(lines, np.ones((1, 3), dtype=bool), 0.05, 0.07, 0.1,
                     np.empty((1, 3), dtype=np.int64), np.empty((1, 3), dtype=np.int64),
                     np.empty((1, 3), dtype=np.int64),
                     np.empty((1, 3), dtype=np.int64), np.empty((1, 3)),
                     np.empty(1, dtype=np.int64), np.empty(1, dtype=np.int64))
    one = np.zeros(1, dtype=np.int64)
    everyone = np.arange(4, dtype=np.int64)
    rings = np.zeros((2, 9), dtype=np.int64)
    for dtype in (np.int64, np.int32):  # the kNN rows and the fold test's wider rows
        k.grid_nearest(points, everyone, one, np.array([0, 4], dtype=np.int64),
                       np.array([0, 1], dtype=np.int64), np.zeros(3), 2.0,
                       np.ones(3, dtype=np.int64), rings, rings, points, everyone, everyone, 2, 1, 100,
                       np.empty((4, 1), dtype=dtype), np.empty(4, dtype=bool))
    k.bounds(points, np.empty(3), np.empty(3))
    k.cell_keys(points, np.arange(3), np.zeros(3), 2.0, np.ones(3, dtype=np.int64),
                np.empty((4, 3)), np.empty(4, dtype=np.int64))
    labels = np.zeros((1, 3), dtype=np.int64)
    pairs = np.array([0, 0, 1], dtype=np.int64), np.array([1, 2, 2], dtype=np.int64)
    k.analyse_points(points, np.ones(4), nbr, centres, lines, np.ones((1, 3), dtype=bool), labels,
                     np.full(1, 0.1), *pairs, 0.05, 4, 0.3, 0.05, 2.5, 0.2, 0.6, 2.0, 3.0, 150.0,
                     centres, np.zeros(1, dtype=bool), np.zeros(1, dtype=np.int8),
                     np.full(1, 180.0, dtype=np.float32), np.empty((1, 1)), False)


def load(tick=None):
    """The compiled kernels (the :class:`AheadOfTime` module built for these
    sources, or else the module core/detect/numba_kernels.py, its machine
    code loaded), or None where numba is missing, fails, or is turned off.
    The detector calls this once on a helper thread at its start, so that
    the loading overlaps the kd-tree work, which releases the GIL.

    tick: called about every 0.05 s while the loading is still going on
    (a first compile takes seconds, docs/results.md, In Blender), so that a
    caller's cancel check keeps its 0.2 s promise; it may raise to stop the
    wait (the loading itself goes on and is cached)."""
    mode = os.environ.get(ENV, "").strip().lower()
    if mode in ("numpy", "0", "off", "no"):
        return None
    loader = _compiled_jit if mode == "jit" else _compiled
    if tick is None or loader.cache_info().currsize:
        return loader()
    return call_polling(loader, tick, 0.05)


def writable(array, dtype=None):
    """``array`` as a writable C-contiguous array (a copy only where it is
    not one already). numba compiles a kernel once per type of each
    argument, and a read-only array is another type: a view such as a
    broadcast σ would make a run compile the kernel again, in this process
    and with the GIL held, after :func:`load` has loaded the rest."""
    import numpy as np

    return np.require(array, dtype, ("C_CONTIGUOUS", "WRITEABLE"))


def backend() -> str:
    """"numba x.y", "numba x.y, ahead of time" (:class:`AheadOfTime`) or
    "numpy": which implementation the detector runs."""
    k = load()
    if k is None:
        return "numpy"
    if isinstance(k, AheadOfTime):
        return f"numba {k.numba_version}, ahead of time"
    return f"numba {k.numba.__version__}"

