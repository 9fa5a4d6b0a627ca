"""nkauto.jit: the compiled kernels are optional; NKAUTO_NUMBA=0 (or no numba) runs the numpy code."""
from __future__ import annotations

import os
import subprocess
import sys

from nkauto import jit


def test_numba_off_leaves_no_kernel_and_the_numpy_code_runs():
    """With NKAUTO_NUMBA=0 no kernel exists, numba is never imported, and the passive model, the
    matcher's DP and the DEM's line sampling, the exposure, a polygon's blend, the camera's
    projection, the passive search's pixel selection and the world's step still work (their numpy
    twins, the interpreted velocity update)."""
    code = (
        "import sys, numpy as np\n"
        "from nkauto import jit\n"
        "from nkauto_vision import silhouette_kernels as sk\n"
        "from nkauto_terrain import dem_kernel, dp_kernel, stereo_match as sm\n"
        "from nkauto.sim import expose_kernel, render\n"
        "assert not jit.AVAILABLE and not jit.enabled()\n"
        "assert sk.PIXELS is None and sk.GEOMETRY is None and sk.BOUNDARY is None and sk.OUTSIDE is None\n"
        "assert dp_kernel.DP_BOTH is None\n"
        "assert dem_kernel.LINE_HEIGHTS is None\n"
        "from nkauto_planning import astar, graph_kernel\n"
        "assert graph_kernel.HALF16_CSR is None\n"
        "h = astar.cost_to_go(np.full((6, 7), 2.0), (0, 0), 0.1)\n"
        "assert abs(h[0, 6] - 1.2) < 1e-9\n"
        "assert expose_kernel.QUANTISE is None and expose_kernel.SPOT is None\n"
        "from nkauto.sim import paint_kernel\n"
        "from nkauto.camera import project_kernel, stereo_rig\n"
        "assert paint_kernel.BLEND is None and project_kernel.PROJECT is None\n"
        "uv = stereo_rig().cameras['left'].project_camera(np.array([[0.1, -0.2, 3.0], [0.0, 0.0, 2.0]]))\n"
        "assert uv.shape == (2, 2) and abs(uv[1, 0] - stereo_rig().cameras['left'].K[0, 2]) < 1e-9\n"
        "img = np.full((30, 30), 100.0, np.float32)\n"
        "square = np.array([[5.0, 5.0], [20.0, 5.0], [20.0, 20.0], [5.0, 20.0]])\n"
        "render.SceneRenderer._fill(img, square, 900.0, (0, 0, 30, 30))\n"
        "assert img[12, 12] == np.float32(900.0) and img[0, 0] == np.float32(100.0)\n"
        "from nkauto_vision import band_kernels as bk\n"
        "assert bk.NEAR_EDGES is None and bk.INSIDE is None and bk.INSIDE_ANY is None\n"
        "from nkauto.sim.world import World, traction\n"
        "from nkauto.sim.world.testworld import make_test_world_model\n"
        "w = World(make_test_world_model(rocks=5))\n"
        "w.set_track_speeds(0.005, 0.005)\n"
        "w.step(40)\n"
        "assert not w.compiled and w.path_length_m > 0.009 and traction.compiled_velocity_func() is None\n"
        "f = render.expose(np.full((4, 5), 100.0, np.float32), np.random.default_rng(0), 8.0, 4095.0)\n"
        "assert f.dtype == np.uint16 and f.shape == (4, 5)\n"
        "vol = np.random.default_rng(1).uniform(-1, 1, (4, 3, 9)).astype(np.float32)\n"
        "k = sm.dp_both(vol, np.zeros(3, np.int64), 0.1, 0.9)\n"
        "assert k.shape == (6, 9)\n"
        "assert 'numba' not in sys.modules\n"
    )
    env = dict(os.environ, NKAUTO_NUMBA="0")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_use_compiled_switches_and_restores():
    before = jit.enabled()
    with jit.use_compiled(False):
        assert not jit.enabled()
        with jit.use_compiled(True):
            assert jit.enabled() == jit.AVAILABLE
        assert not jit.enabled()
    assert jit.enabled() == before


def test_a_kernel_numba_cannot_compile_raises_kernel_error_and_leaves_the_others(monkeypatch):
    """numba failing on a kernel is a KernelError with one warning, and the same error (no warning)
    on every later call, so its caller runs the numpy twin; other kernels and the switch are not
    affected, and a kernel's own errors are not swallowed."""
    import pytest

    if not jit.AVAILABLE:
        pytest.skip("numba is not installed (or NKAUTO_NUMBA=0)")
    monkeypatch.setitem(jit._state, "on", True)

    def not_compilable(x):
        return {x: object()}  # numba cannot type object()

    def raises(x):
        raise ValueError("the kernel's own error")

    k = jit.kernel(raises)
    assert k is not None
    with pytest.raises(ValueError):
        k(1.0)
    assert jit.enabled()
    bad = jit.kernel(not_compilable)
    assert bad is not None
    with pytest.warns(RuntimeWarning, match="not_compilable"), pytest.raises(jit.KernelError):
        bad(1.0)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no second warning
        with pytest.raises(jit.KernelError):
            bad(2.0)
    assert jit.enabled()

    def double(x):
        return 2.0 * x

    good = jit.kernel(double)
    assert good is not None and good(1.5) == 3.0
