"""The compiled float kernel agrees with the numpy code it replaces.

systems/float_kernel.py restates formulas of navigation_function.py and
path_tracking_controller.py; the numpy code stays the reference (it also
serves AutoDiffXd). The tolerance 1e-12 is that of tests/test_float_paths.py:
the same formulas in a different order of floating-point operations, on
values of order one.
"""

import re
from pathlib import Path

import numpy as np
import pytest

from systems import float_kernel
from systems.navigation_function import _value_and_gradients, clearances
from systems.path_tracking_controller import (
    ControllerParameters,
    _kernel_arguments,
    _with_acceleration,
    path_rate,
)
from systems.reference_path import PathPoint
from tests.test_float_paths import LAM, WORLD, K

ROOT = Path(__file__).resolve().parent.parent


def interior_samples(count: int, seed: int):
    """(qbar, p, J) with p inside F and errors from 1e-8 rad to several rad."""
    rng = np.random.default_rng(seed)
    while count:
        p = rng.uniform([0.0, -0.5], [1.0, 0.5])
        if np.min(clearances(p, WORLD)) <= 1e-3:
            continue
        yield (
            rng.normal(0.0, 10 ** rng.uniform(-8.0, 0.5), 2),
            p,
            rng.normal(0.0, 0.5, (2, 2)),
        )
        count -= 1


@pytest.mark.parametrize("kappa", [1, 8, 20])
def test_navigation_kernel_matches_the_general_path(kappa):
    arguments = _kernel_arguments(WORLD, ControllerParameters(kappa=kappa))
    centers, signs, squared_radii, near = arguments[:4]
    for qbar, p, J in interior_samples(200, kappa):
        ok, *got = float_kernel.navigation_interior(
            qbar, p, J, centers, signs, squared_radii, float(kappa), LAM, K, near
        )
        want = _value_and_gradients(qbar, p, J, WORLD, kappa, LAM, K)
        assert ok
        for a, b in zip(got, want, strict=True):
            scale = max(1.0, np.max(np.abs(b)))
            assert np.max(np.abs(np.asarray(a) - b)) <= 1e-12 * scale


def test_navigation_kernel_declines_the_edge_cases():
    centers, signs, squared_radii, near = _kernel_arguments(
        WORLD, ControllerParameters()
    )[:4]
    J = np.eye(2)
    for qbar, p in [
        (np.zeros(2), np.array([0.8, 0.1])),  # the target: s = 0
        (np.array([0.3, 0.2]), np.array([1.0, 0.0])),  # on the wall
        (np.array([0.3, 0.2]), np.array([0.9, -0.08])),  # inside O_3
        # 1e-9 m from the wall: the general code's exact O_i must serve
        (np.array([0.3, 0.2]), np.array([1.0 - 1e-9, 0.0])),
    ]:
        ok = float_kernel.navigation_interior(
            qbar, p, J, centers, signs, squared_radii, 8.0, LAM, K, near
        )[0]
        assert not ok


@pytest.mark.parametrize("law", ["proposed", "naive", "quadratic"])
def test_rate_kernel_matches_path_rate_and_acceleration(law):
    params = ControllerParameters(law=law)
    rng = np.random.default_rng(3)
    for qbar, p, J in interior_samples(100, 7):
        point = PathPoint(
            phi=rng.normal(size=2),
            dphi=rng.normal(size=2),
            ddphi=rng.normal(size=2),
            v=float(rng.uniform(0.5, 2.0)),
            dv=float(rng.normal()),
        )
        t, g = float(rng.uniform(0.0, 5.0)), float(rng.uniform(0.0, 9.0))
        q, v = point.phi + qbar, rng.normal(size=2)
        qbar = q - point.phi  # as the kernel computes it, rounded
        ok, W, rdot, gdot, rddot, *vectors = float_kernel.rate_and_acceleration(
            t,
            q,
            v,
            g,
            point.phi,
            point.dphi,
            point.ddphi,
            point.v,
            point.dv,
            p,
            J,
            *_kernel_arguments(WORLD, params),
        )
        assert ok
        if law == "quadratic":
            potential = (K * qbar.dot(qbar), 2 * K * qbar, np.zeros(2))
        else:
            potential = _value_and_gradients(qbar, p, J, WORLD, 8, LAM, K)
        rate = path_rate(
            t=t,
            v=v,
            g=g,
            point=point,
            W=potential[0],
            dW_dqbar=potential[1],
            dW_dphi=potential[2],
            qbar=qbar,
            params=params,
        )
        want = _with_acceleration(t=t, g=g, point=point, terms=rate, params=params)
        names = ("qbar", "dW_dqbar", "dW_dphi", "qbar_dot", "phi_dot", "phi_ddot")
        pairs = [(W, want.W), (rdot, want.rdot), (gdot, want.gdot)]
        pairs += [(rddot, want.rddot)]
        pairs += list(zip(vectors, (getattr(want, n) for n in names), strict=True))
        for a, b in pairs:
            scale = max(1.0, np.max(np.abs(b)))
            assert np.max(np.abs(np.asarray(a) - b)) <= 1e-12 * scale


def test_stale_kernel_caches_are_dropped_once(tmp_path):
    # numba keys a function's cache on its own file, so the caches of every
    # kernel module go when any kernel source changes (a stored digest that
    # differs from today's), and stay while it matches.
    kernel = tmp_path / "stage_kernel.sphere_stage-452.py311.nbi"
    data = tmp_path / "chain_model.points_into-601.py311.1.nbc"
    other = tmp_path / "somebody_else.f-1.py311.nbi"
    for path in (kernel, data, other):
        path.write_bytes(b"cache")
    assert float_kernel.drop_stale_caches(tmp_path)
    assert not kernel.exists() and not data.exists() and other.exists()
    stamp = tmp_path / float_kernel.CACHE_DIGEST_FILE
    assert stamp.read_text() == float_kernel.kernel_digest()
    kernel.write_bytes(b"cache")  # compiled from today's sources
    assert not float_kernel.drop_stale_caches(tmp_path)
    assert kernel.exists()
    stamp.write_text("the digest of older sources")
    assert float_kernel.drop_stale_caches(tmp_path)
    assert not kernel.exists()
    kernel.write_bytes(b"cache")
    stamp.write_bytes(b"\xff\xfe not text")  # a corrupt stamp is replaced
    assert float_kernel.drop_stale_caches(tmp_path)
    assert stamp.read_text() == float_kernel.kernel_digest()
    assert [p.name for p in tmp_path.iterdir() if ".digest." in p.name] == []


def test_kernel_digest_covers_every_compiled_module():
    # every module of systems/ with compiled functions is in the digest
    folder = Path(float_kernel.__file__).parent
    decorator = re.compile(r"^@(float_kernel\.)?compiled$", re.MULTILINE)
    compiled = {
        path.stem for path in folder.glob("*.py") if decorator.search(path.read_text())
    }
    assert compiled == set(float_kernel.KERNEL_MODULES)


def test_the_kernels_import_without_compilation(tmp_path):
    # NUMBA_DISABLE_JIT=1 (numba's switch for debugging) leaves plain
    # functions, which have no cache to check
    import os
    import subprocess
    import sys

    environment = dict(os.environ, NUMBA_DISABLE_JIT="1")
    result = subprocess.run(
        [sys.executable, "-c", "import systems.stage_kernel"],
        cwd=Path(float_kernel.__file__).parents[1],
        env=environment,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
