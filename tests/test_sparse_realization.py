"""The onboard controller's sparse realization of Ks and W1 (rotorloss.design) against its claims.

modal_form: the same discrete transfer function in real modal coordinates,
A block-diagonal (1x1 per real eigenvalue, 2x2 per complex pair), so at most
2n non-zeros in A.  rounding_zeros: entries below 1e-12 of the block's largest
become exact zeros, the response unchanged; the parked-rotor Ks couples its
decoupled channels only through such residue, so it gains zeros.  sparse_block:
compressed rows of [A B; C D] that give back the dense block.  Every frequency
response here is computed in the test (z = e^{j w Ts} up to Nyquist).
"""
import numpy as np
import pytest

from rotorloss import FailureCase
from rotorloss.design import discretized_inner_loop, modal_form, rounding_zeros, sparse_block
from rotorloss.vehicle import Vehicle


def response(A, B, C, D, Ts, n=200):
    out = []
    for w in np.logspace(-2, np.log10(np.pi / Ts), n):
        z = np.exp(1j * w * Ts)
        out.append(D + C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B))
    return np.array(out)


@pytest.fixture(scope="module", params=[(2, "parked"), (1, "parked"), (3, "full")])
def ks(request):
    rotor, inner = request.param
    _case, _d, ctl = discretized_inner_loop(Vehicle.paper(), rotor, inner, None, 1000.0, ())
    return ctl.Ks, ctl.Ts, inner


def test_modal_form_is_block_diagonal_with_the_same_response(ks):
    (A, B, C, D), Ts, _ = ks
    Am, Bm, Cm, Dm = modal_form(A, B, C, D, Ts)
    n = A.shape[0]
    assert Am.shape == (n, n) and np.count_nonzero(Am) <= 2 * n < np.count_nonzero(A)
    i = 0
    while i < n:                              # walk the diagonal blocks
        size = 2 if i + 1 < n and Am[i, i + 1] != 0.0 else 1
        assert not Am[i:i + size, i + size:].any() and not Am[i + size:, i:i + size].any()
        if size == 2:
            assert Am[i, i] == Am[i + 1, i + 1] and Am[i, i + 1] == -Am[i + 1, i]
        i += size
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(Am)), np.sort_complex(np.linalg.eigvals(A)),
                               rtol=1e-9, atol=1e-12)
    H0, H1 = response(A, B, C, D, Ts), response(Am, Bm, Cm, Dm, Ts)
    assert np.abs(H1 - H0).max() <= 1e-9 * np.abs(H0).max()
    np.testing.assert_array_equal(Dm, D)


def test_rounding_zeros_clears_only_residue(ks):
    (A, B, C, D), Ts, inner = ks
    mats = modal_form(A, B, C, D, Ts)
    out = rounding_zeros(*mats, Ts)
    scale = max(np.abs(M).max() for M in mats)
    for M, R in zip(mats, out):
        changed = R != M
        assert np.all(R[changed] == 0.0) and np.all(np.abs(M[changed]) < 1e-12 * scale)
        assert np.all(R[~changed] == M[~changed])
    H0, H1 = response(*mats, Ts), response(*out, Ts)
    assert np.abs(H1 - H0).max() <= 1e-9 * np.abs(H0).max()
    if inner == "parked":   # the decoupled channels' coupling is residue: it goes
        assert sum(np.count_nonzero(R) for R in out) < sum(np.count_nonzero(M) for M in mats)


def test_sparse_block_rows_give_back_the_dense_block(ks):
    (A, B, C, D), Ts, _ = ks
    A, B, C, D = rounding_zeros(*modal_form(A, B, C, D, Ts), Ts)
    n, n_out, n_in = A.shape[0], C.shape[0], B.shape[1]
    row, col, val = sparse_block(A, B, C, D, n_in=n_in, n_out=n_out)
    dense = np.block([[A, B], [C, D]])
    assert len(row) == n + n_out + 1 and row[0] == 0 and row[-1] == len(val) == np.count_nonzero(dense)
    back = np.zeros_like(dense)
    for r in range(n + n_out):
        cols = col[row[r]:row[r + 1]]
        assert cols == sorted(cols)
        back[r, cols] = val[row[r]:row[r + 1]]
    np.testing.assert_array_equal(back, dense)


def test_a_static_block_has_only_its_output_rows():
    D = np.array([[1.0, 0.0], [0.0, -2.0]])
    row, col, val = sparse_block(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), D, n_in=2, n_out=2)
    assert (row, col, val) == ([0, 1, 2], [0, 1], [1.0, -2.0])
