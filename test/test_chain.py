"""The chain assembly gives the J, C and K of eq. (3), written out here by hand."""

from __future__ import annotations

import numpy as np

from drillstring_twin.model import Chain, ModelParameters, disk_names

# Table 1
GP, GR, GB = 3.08, 0.82, 0.49
ZR, ZB, ZRT, ZRB = 1.27, 1.20, 2.73, 0.53
BP, BR, BB = 28.31, 43.68, 36.80


def test_one_pipe_matrices_of_eq_3() -> None:
    chain = Chain.from_parameters(ModelParameters(n_pipes=1))
    j = np.diag([1.0, GP, GR, GB])
    c = np.array(
        [
            [1 + ZRT, -1, 0, 0],
            [-1, 1 + ZR, -ZR, 0],
            [0, -ZR, ZR + ZB, -ZB],
            [0, 0, -ZB, ZB + ZRB],
        ]
    )
    k = np.array(
        [
            [BP, -BP, 0, 0],
            [-BP, BP + BR, -BR, 0],
            [0, -BR, BR + BB, -BB],
            [0, 0, -BB, BB],
        ]
    )
    np.testing.assert_allclose(chain.inertia_matrix(), j, rtol=0, atol=1e-15)
    np.testing.assert_allclose(chain.damping_matrix(), c, rtol=0, atol=1e-14)
    np.testing.assert_allclose(chain.stiffness_matrix(), k, rtol=0, atol=1e-13)


def test_three_pipe_matrices_of_eq_3() -> None:
    chain = Chain.from_parameters(ModelParameters(n_pipes=3))
    j = np.diag([1.0, GP, GP, GP, GR, GB])
    c = np.array(
        [
            [1 + ZRT, -1, 0, 0, 0, 0],
            [-1, 2, -1, 0, 0, 0],
            [0, -1, 2, -1, 0, 0],
            [0, 0, -1, 1 + ZR, -ZR, 0],
            [0, 0, 0, -ZR, ZR + ZB, -ZB],
            [0, 0, 0, 0, -ZB, ZB + ZRB],
        ]
    )
    k = np.array(
        [
            [BP, -BP, 0, 0, 0, 0],
            [-BP, 2 * BP, -BP, 0, 0, 0],
            [0, -BP, 2 * BP, -BP, 0, 0],
            [0, 0, -BP, BP + BR, -BR, 0],
            [0, 0, 0, -BR, BR + BB, -BB],
            [0, 0, 0, 0, -BB, BB],
        ]
    )
    np.testing.assert_allclose(chain.inertia_matrix(), j, rtol=0, atol=1e-15)
    np.testing.assert_allclose(chain.damping_matrix(), c, rtol=0, atol=1e-14)
    np.testing.assert_allclose(chain.stiffness_matrix(), k, rtol=0, atol=1e-13)


def test_chain_elements_and_names() -> None:
    chain = Chain.from_parameters(ModelParameters(n_pipes=2))
    assert chain.n_disks == 5
    assert chain.names == ("rotary_table", "pipe_1", "pipe_2", "collar", "bit")
    assert disk_names(1) == ["rotary_table", "pipe_1", "collar", "bit"]
    np.testing.assert_array_equal(chain.link_damping, [1.0, 1.0, ZR, ZB])
    np.testing.assert_array_equal(chain.link_stiffness, [BP, BP, BR, BB])
    np.testing.assert_array_equal(chain.ground_damping, [ZRT, 0, 0, 0, ZRB])
    d = chain.difference_matrix()
    theta = np.array([5.0, 4.0, 2.5, 2.0, -1.0])
    np.testing.assert_array_equal(d @ theta, [1.0, 1.5, 0.5, 3.0])


def test_rigid_rotation_is_free_of_elastic_and_link_forces() -> None:
    """K annihilates a rigid rotation; C only feels the dampers to ground."""
    chain = Chain.from_parameters(ModelParameters(n_pipes=7))
    ones = np.ones(chain.n_disks)
    np.testing.assert_allclose(chain.stiffness_matrix() @ ones, 0.0, atol=1e-12)
    np.testing.assert_allclose(chain.damping_matrix() @ ones, chain.ground_damping, atol=1e-12)
    for matrix in (chain.damping_matrix(), chain.stiffness_matrix()):
        np.testing.assert_array_equal(matrix, matrix.T)
        assert np.all(np.linalg.eigvalsh(matrix) >= -1e-12)
