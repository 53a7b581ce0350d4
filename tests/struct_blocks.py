"""Reading the controller's compressed-row blocks back from its C struct:
shared by the realization and schedule tests."""
import numpy as np


def struct_block(I, prefix, block, n, n_in, n_out):
    """The dense [A B; C D] (n + n_out rows, n + n_in columns) that the
    compressed rows ``I.<prefix>_row`` / ``I.<prefix>`` hold as their
    ``block``-th block (consecutive blocks: the scheduled Ks, the state maps)."""
    nrow = n + n_out + 1
    row = list(getattr(I, f"{prefix}_row"))[block * nrow:(block + 1) * nrow]
    entries = getattr(I, prefix)
    M = np.zeros((n + n_out, n + n_in))
    for r in range(n + n_out):
        for k in range(row[r], row[r + 1]):
            M[r, entries[k].col] = entries[k].val
    return M
