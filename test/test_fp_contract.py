"""The compiled code with floating-point contraction (FMA), as on aarch64 companion computers.

GCC contracts a * b + c into one fused multiply-add wherever the target has one (the
default for GNU C on aarch64); on x86-64 only with -mfma.  The library is compiled here
with ``-ffp-contract=fast`` (and ``-mfma`` on x86-64 CPUs with FMA) into a temporary
directory (test/c_build.py), next to the one setup.py built, which stays in use
elsewhere.  The solver and candidate checks of test_slot_ipm.py and test_candidate.py run
against it through their ``build`` fixture; this file checks that the build really
contracts, that the solver allocates nothing per solve, and that the default plan it
gives is the default plan of the normal build.
"""

import shutil
import subprocess

import c_build
import numpy as np
import pytest
from uavbc_ros.core.config import Config
from uavbc_ros.core.planning.planner import plan_mission, Planner
from uavbc_ros.core.solvers import slot_ipm

pytestmark = [pytest.mark.slow, pytest.mark.skipif(
    not slot_ipm.available(),
    reason='the compiled solver uavbc_ros/core/solvers/_slot_ipm is not built (run python '
           'setup.py build_ext --inplace, or pip install -e . with a C compiler)')]


def test_the_contracted_build_has_fused_multiply_adds():
    """Find FMA instructions (objdump) when the CPU has them (else nothing to fuse)."""
    lib = c_build.contraction_build()
    assert lib.is_file() and lib != slot_ipm.library_path()
    if not c_build.has_fma():
        pytest.skip('this CPU has no fused multiply-add: contraction cannot change results')
    count = c_build.count_fma_instructions(lib)
    if count is None:
        pytest.skip('objdump is not available to inspect the build')
    assert count > 50


@pytest.mark.skipif(shutil.which('nm') is None, reason='nm (binutils) is not available')
def test_the_solver_allocates_nothing(tmp_path):
    """_slot_ipm.c calls no allocator: its memory is the workspace made once per size."""
    lib, _ = c_build.build_library(tmp_path)
    obj = tmp_path / '_slot_ipm.o'
    undefined = subprocess.run(['nm', '-u', str(obj)], check=True, capture_output=True,
                               text=True).stdout.split()
    assert not {'malloc', 'calloc', 'realloc', 'free'} & set(undefined)
    assert 'fmax' in undefined or 'sqrt' in undefined        # nm did list the imports


def test_the_default_plan_with_contraction_is_the_default_plan(monkeypatch):
    """Same value (1e-9 relative), feasible, q within 1 um: round-off changes nothing more.

    (On x86-64 with FMA the two plans differ by about 1e-15 relative.)
    """
    cfg = Config.from_flat({})
    normal = plan_mission(cfg, planner=Planner())
    monkeypatch.setattr(slot_ipm, '_LIB', c_build.contraction_library())
    contracted = plan_mission(cfg, planner=Planner())
    assert contracted.feasible and normal.feasible
    assert contracted.objective_bits == pytest.approx(normal.objective_bits, rel=1e-9)
    np.testing.assert_allclose(contracted.q_xy_m, normal.q_xy_m, rtol=0, atol=1e-6)
    np.testing.assert_allclose(contracted.tau, normal.tau, rtol=0, atol=1e-6)
