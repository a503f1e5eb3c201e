"""``make kernels``: the detector's numba kernels compiled ahead of time.

numba compiles the kernels of core/detect/numba_kernels.py at run time and
caches the machine code, but every process still pays for numba's import
and its first use before a cached kernel runs (0.3 to 0.6 s on these
machines; docs/results.md, Speed): more than a third of a whole command
line run on 100k points. numba's ahead-of-time compiler (``numba.pycc``)
turns the same functions into an extension module that imports in a
millisecond and needs no numba at run time. core/detect/kernels.py loads it
where it is there (its ``_ahead_of_time``).

What is built, for the Python that runs this script:

- ``_sharp_kernels_<digest>`` + the Python's extension suffix, the module:
  each kernel of kernels.KERNELS once per signature that kernels._try_each
  gives numba's kernel (the only types the detector calls them with; a
  test holds that), exported as ``<kernel>_<i>``. The digest is that of
  the kernels' sources (kernels.ahead_of_time_name), so that a module from
  other sources is never imported.
- ``_sharp_kernels_<digest>.json``, the table: per kernel, its exports
  and their argument types (kernels._argument_check reads them), the
  numba version and the processor it is for.

The compile uses the kernels' own options: the functions they call are
compiled by their own dispatchers, as at run time, and the exported ones
get the options of ``numba.njit(nogil=True, error_model="numpy")`` (the
module's wrappers release the GIL, so the detector's threads run them on
every core). The machine code is for this machine's processor, as numba's
own is (for the platform's generic one the kernels ran 10 % slower on
these machines: docs/results.md, Speed), and the table names the
processor (kernels.this_cpu), so that the module is not loaded on a machine
whose processor differs (a clone on a shared drive). ``--cpu generic``
builds for any processor of the platform, ``--cpu x86-64-v3`` (the
zips') for those with AVX2 and FMA, as fast here as this processor's
build, loaded where /proc/cpuinfo shows the level's flags.

Usage: python tools/build_kernels.py [--out DIR] [--force] [--cpu host|generic|x86-64-v3]
  DIR defaults to core/detect, where the detector looks for it. Without
  --force, nothing is compiled where the module for these sources and
  this Python is already in DIR. Older modules of these kernels in DIR
  (other digests) are removed. Exit code 2 where numba cannot compile.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import sysconfig
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from core.detect import kernels  # noqa: E402

#: The options that numba gives every exported kernel
#: (core/detect/numba_kernels.py's ``njit``; ``cache`` is not among them),
#: which the export reproduces.
KERNEL_OPTIONS = {"nogil": True, "nopython": True, "error_model": "numpy"}


class BuildError(Exception):
    """What stops the build, said in one line."""


def signature_specs(dispatcher) -> list[tuple[object, list[str]]]:
    """(numba signature, its argument specs) for each signature that
    numba's kernel has compiled: ``int``, ``float``, ``bool`` or
    ``<dtype>:<ndim>`` for a C-contiguous writable aligned array."""
    from numba.core import types
    from numba.np.numpy_support import as_dtype

    found = []
    for args in dispatcher.signatures:
        signature = dispatcher.overloads[args].signature
        specs = []
        for t in args:
            if t == types.int64:
                specs.append("int")
            elif t == types.float64:
                specs.append("float")
            elif t == types.boolean:
                specs.append("bool")
            elif isinstance(t, types.Array) and t.layout == "C" and t.mutable and t.aligned:
                specs.append(f"{as_dtype(t.dtype).str}:{t.ndim}")
            else:
                raise BuildError(f"{dispatcher.py_func.__name__}: no check for argument type {t}")
        found.append((signature, specs))
    return found


def built_files(out: str, name: str) -> tuple[str, str]:
    """The module's and the table's paths for this Python."""
    suffix = sysconfig.get_config_var("EXT_SUFFIX")
    return os.path.join(out, name + suffix), os.path.join(out, name + ".json")


#: The processors a build may be for, beside ``host`` (this one) and
#: ``generic`` (any of the platform): an x86-64 level, with the flags that
#: /proc/cpuinfo shows on a processor that has it (kernels._cpu_fits).
CPU_LEVELS = {
    "x86-64-v3": ("cx16", "lahf_lm", "popcnt", "pni", "ssse3", "sse4_1", "sse4_2", "avx", "avx2",
                  "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave"),
}
CPUS = ("host", "generic", *CPU_LEVELS)


def _cpu_entry(cpu: str) -> str:
    """What the table says of a build for ``cpu``: this processor's name,
    ``generic``, or the level's name."""
    if cpu == "host":
        return kernels.this_cpu() or "generic"
    return cpu


def build(out: str, force: bool = False, cpu: str = "host") -> str:
    """Build the module into ``out``; returns the module's path. cpu: one
    of CPUS (``host`` where this processor cannot be named is ``generic``)."""
    name = kernels.ahead_of_time_name()
    if name is None:
        raise BuildError("the kernels' sources are not readable")
    module_path, table_path = built_files(out, name)
    entry = _cpu_entry(cpu)
    if not force and os.path.exists(module_path) and os.path.exists(table_path):
        with open(table_path, encoding="utf-8") as built:
            if json.load(built).get("cpu") == entry:
                return module_path
    os.environ[kernels.ENV] = "jit"  # numba's kernels give the signatures
    compiled = kernels.load()
    if compiled is None:
        raise BuildError("numba does not import or compile here")
    import numba
    import numba.pycc.compiler as pycc_compiler
    from numba.pycc import CC

    class KernelFlags(pycc_compiler.Flags):
        """The exported functions' flags: the kernels' options."""

        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.release_gil = True
            self.error_model = "numpy"

    table = {"numba": numba.__version__, "cpu": entry, "kernels": {}}
    cc = CC(name)
    cc.verbose = False
    if entry != "generic":
        cc.target_cpu = cpu
    if cpu in CPU_LEVELS:
        table["flags"] = list(CPU_LEVELS[cpu])
    for kernel in kernels.KERNELS:
        dispatcher = getattr(compiled, kernel)
        # numba adds boundscheck=None (the default) once a kernel has compiled.
        options = {key: value for key, value in dispatcher.targetoptions.items()
                   if key != "boundscheck" or value is not None}
        if options != KERNEL_OPTIONS:
            raise BuildError(f"{kernel}: options {options}, not {KERNEL_OPTIONS}")
        exports = []
        for i, (signature, specs) in enumerate(signature_specs(dispatcher)):
            cc.export(f"{kernel}_{i}", signature)(dispatcher.py_func)
            exports.append([f"{kernel}_{i}", specs])
        if not exports:
            raise BuildError(f"{kernel}: kernels._try_each does not run it")
        table["kernels"][kernel] = exports
    os.makedirs(out, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="sharp-kernels-") as work:
        cc.output_dir = work
        # pycc's compile keeps its temporary objects in the working folder.
        here = os.getcwd()
        os.chdir(work)
        original_flags = pycc_compiler.Flags
        pycc_compiler.Flags = KernelFlags
        try:
            cc.compile()
        finally:
            pycc_compiler.Flags = original_flags
            os.chdir(here)
        built = glob.glob(os.path.join(work, name + "*"))
        if len(built) != 1:
            raise BuildError(f"numba.pycc made {len(built)} files, not one module")
        os.replace(built[0], module_path)
    with open(table_path + ".partial", "w", encoding="utf-8") as partial:
        json.dump(table, partial, indent=1)
    os.replace(table_path + ".partial", table_path)
    for stale in glob.glob(os.path.join(out, kernels.AOT_PREFIX + "*")):
        if not os.path.basename(stale).startswith(name):
            os.remove(stale)
    return module_path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join(REPO, "core", "detect"))
    parser.add_argument("--force", action="store_true", help="compile even where it is built")
    parser.add_argument("--cpu", default="host", choices=CPUS,
                        help="the processor to compile for: this one (host), any of the "
                        "platform (generic), or an instruction-set level")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    try:
        path = build(os.path.abspath(args.out), args.force, args.cpu)
    except BuildError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"kernels ahead of time: {os.path.relpath(path, REPO)} "
          f"({time.perf_counter() - start:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
