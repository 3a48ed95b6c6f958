"""Build the compiled solver library by hand, with setup.py's flags plus extra ones.

The tests build a second copy with floating-point contraction (``-ffp-contract=fast``, and
``-mfma`` on x86-64 CPUs that have FMA, so that contraction really happens) into a
temporary directory and load it with :class:`uavbc_ros.core.solvers.slot_ipm.Library`;
scripts/compare_step_solver.py builds the library of another revision the same way.  The
compile command is the one setuptools runs for the Extension of setup.py: the compiler and
flags Python was built with (sysconfig), the Extension's macros and extra_compile_args
(read from setup.py, not repeated here), then the shared link.
"""

from __future__ import annotations

import ast
import atexit
import functools
from pathlib import Path
import platform
import resource
import shlex
import shutil
import subprocess
import sysconfig
import tempfile
import time

REPO_ROOT = Path(__file__).resolve().parents[1]
SOURCES = ('uavbc_ros/core/solvers/_slot_ipm.c', 'uavbc_ros/core/solvers/_plan_candidate.c')


def extension_arguments(setup_py: Path = REPO_ROOT / 'setup.py') -> dict:
    """Return the literal keyword arguments of the ``Extension(...)`` in ``setup_py``."""
    tree = ast.parse(setup_py.read_text())
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id == 'Extension'):
            out = {}
            for kw in node.keywords:
                try:
                    out[kw.arg] = ast.literal_eval(kw.value)
                except ValueError:
                    pass
            return out
    raise LookupError('{}: no Extension(...) call'.format(setup_py))


def has_fma() -> bool:
    """Tell whether the CPU has fused multiply-add (aarch64 always; x86-64 per cpuinfo)."""
    machine = platform.machine().lower()
    if machine in ('aarch64', 'arm64'):
        return True
    try:
        flags = Path('/proc/cpuinfo').read_text()
    except OSError:
        return False
    return machine in ('x86_64', 'amd64') and ' fma' in flags


def contraction_flags() -> list[str]:
    """Return the flags that make gcc contract a * b + c into FMAs on this machine."""
    flags = ['-ffp-contract=fast']
    if platform.machine().lower() in ('x86_64', 'amd64') and has_fma():
        flags.append('-mfma')
    return flags


def build_library(out_dir: Path, source_root: Path = REPO_ROOT, extra_flags=(),
                  setup_py: Path | None = None) -> tuple[Path, dict[str, tuple[float, float]]]:
    """Compile and link the library into ``out_dir``; (path, seconds per source).

    The seconds of a source are (wall, CPU) of its compiler (user + system time, which
    the load of a shared machine changes less than the wall time).

    ``source_root`` holds the C sources (and the headers they include) at the paths of
    :data:`SOURCES`; ``extra_flags`` come after setup.py's.  CalledProcessError when a step
    fails.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    ext = extension_arguments(setup_py or source_root / 'setup.py')
    cc = shlex.split(sysconfig.get_config_var('CC'))
    cflags = shlex.split(sysconfig.get_config_var('CFLAGS') or '')
    cflags += shlex.split(sysconfig.get_config_var('CCSHARED') or '')
    macros = ['-D{}={}'.format(name, value) for name, value in ext.get('define_macros', [])]
    include = ['-I' + sysconfig.get_paths()['include']]
    objects, seconds = [], {}
    for src in ext.get('sources', SOURCES):
        obj = out_dir / (Path(src).stem + '.o')
        cmd = (cc + cflags + macros + include + ['-c', str(source_root / src), '-o', str(obj)]
               + list(ext.get('extra_compile_args', [])) + list(extra_flags))
        start, cpu = time.perf_counter(), _children_cpu_s()
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        seconds[src] = (time.perf_counter() - start, _children_cpu_s() - cpu)
        objects.append(str(obj))
    lib = out_dir / ('_slot_ipm' + sysconfig.get_config_var('EXT_SUFFIX'))
    libs = ['-l' + name for name in ext.get('libraries', [])]
    subprocess.run(shlex.split(sysconfig.get_config_var('LDSHARED')) + objects + libs
                   + ['-o', str(lib)], check=True, capture_output=True, text=True)
    return lib, seconds


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def count_fma_instructions(lib: Path) -> int | None:
    """Count the FMA instructions in ``lib`` (objdump); None without objdump."""
    try:
        out = subprocess.run(['objdump', '-d', str(lib)], check=True, capture_output=True,
                             text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    words = ('vfmadd', 'vfmsub', 'vfnmadd', 'vfnmsub', '\tfmadd', '\tfmsub', '\tfnmadd',
             '\tfnmsub', '\tfmla', '\tfmls')
    return sum(line.count(w) for line in out.splitlines() for w in words)


@functools.lru_cache(maxsize=None)
def contraction_build() -> Path:
    """Build the library with :func:`contraction_flags`, once per test session.

    In a temporary directory removed at exit; the library setup.py built is not touched.
    """
    out = Path(tempfile.mkdtemp(prefix='uavbc-fp-contract-'))
    atexit.register(shutil.rmtree, out, True)
    return build_library(out, extra_flags=contraction_flags())[0]


@functools.lru_cache(maxsize=None)
def contraction_library():
    """Load :func:`contraction_build` as a :class:`uavbc_ros.core.solvers.slot_ipm.Library`."""
    from uavbc_ros.core.solvers.slot_ipm import Library
    return Library(contraction_build())
