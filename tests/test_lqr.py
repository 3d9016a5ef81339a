import control
import numpy as np

from spong_mj.lqr import PAPER_A, PAPER_B, PAPER_K, balance_design, linearize_analytic, linearize_mujoco, lqr_design


def test_analytic_and_finite_difference_linearizations_agree(model):
    A, B = linearize_analytic(model.params)
    A_fd, B_fd = linearize_mujoco(model, dt=1e-3, eps=1e-5)
    assert np.abs(A - A_fd).max() <= 1e-4
    assert np.abs(B - B_fd).max() <= 1e-4
    # structure of eq. (25): kinematic rows, no velocity coupling at the equilibrium
    np.testing.assert_allclose(A[:2], [[0, 0, 1, 0], [0, 0, 0, 1]])
    np.testing.assert_allclose(A[2:, 2:], 0, atol=1e-12)
    np.testing.assert_allclose(B[:2], 0)


def test_lqr_is_python_control_and_stabilizes(params):
    d = balance_design(params)
    K, S, E = control.lqr(d.A, d.B.reshape(4, 1), np.eye(4), np.eye(1))
    np.testing.assert_array_equal(d.K, np.asarray(K).ravel())
    np.testing.assert_array_equal(d.S, S)
    closed = np.linalg.eigvals(d.A - np.outer(d.B, d.K))
    assert np.all(closed.real < 0)
    np.testing.assert_allclose(np.sort_complex(closed), np.sort_complex(d.poles), rtol=1e-9)
    # the Riccati equation A'S + SA - S B R^-1 B' S + Q = 0 holds for S
    B = d.B.reshape(4, 1)
    residual = d.A.T @ d.S + d.S @ d.A - d.S @ B @ B.T @ d.S + np.eye(4)
    assert np.abs(residual).max() < 1e-6 * np.abs(d.S).max()
    np.testing.assert_allclose(d.K, (B.T @ d.S).ravel(), rtol=1e-9)


def test_paper_gain_is_the_lqr_of_the_printed_matrices():
    """Our convention (u = -Kx, Q = I, R = 1) reproduces eq. (28) from eqs. (25)-(26)."""
    K = lqr_design(PAPER_A, PAPER_B).K
    np.testing.assert_allclose(K, PAPER_K, rtol=1e-3)


def test_table1_differs_from_printed_matrices_by_about_one_to_two_percent(params):
    A, B = linearize_analytic(params)
    rel = np.abs(np.r_[A[2:, :2].ravel(), B[2:]] / np.r_[PAPER_A[2:, :2].ravel(), PAPER_B[2:]] - 1)
    assert 0.005 < rel.max() < 0.02
    K = balance_design(params).K
    assert 0.01 < np.abs(K / PAPER_K - 1).max() < 0.03
