"""Reference fit for tests/test_gmm.cpp: scikit-learn's GaussianMixture on the
same points from the same start as eadreg::GmmEmFitter with GmmInit::Means.

Usage: gmm_sklearn.py INPUT OUTPUT

INPUT (text): "N J max_iter tol reg_covar", then N lines "x y z", then J lines
with the initial means. The start is rebuilt here independently of the C++
code: every point goes to its nearest initial mean (lowest index on ties),
then one M-step with scikit-learn's formulas gives weights, means and
covariances, which are passed to GaussianMixture as weights_init,
means_init and precisions_init.

OUTPUT (text): "score lower_bound n_iter converged", then J lines of
weights, J lines of means, J lines of 9 covariance entries (row-major).

Exit status 3 means scikit-learn cannot be imported (the test then skips).
"""
import sys


def main() -> int:
    try:
        import numpy as np
        from sklearn.mixture import GaussianMixture
    except ImportError as exc:  # the C++ test skips on this status
        print(f"gmm_sklearn.py: cannot import numpy/sklearn: {exc}", file=sys.stderr)
        return 3

    with open(sys.argv[1]) as f:
        header = f.readline().split()
        n, j, max_iter = int(header[0]), int(header[1]), int(header[2])
        tol, reg_covar = float(header[3]), float(header[4])
        rows = np.loadtxt(f, dtype=np.float64, ndmin=2)
    x, means_init = rows[:n], rows[n:n + j]
    assert x.shape == (n, 3) and means_init.shape == (j, 3)

    # Hard start: nearest initial mean, then scikit-learn's M-step formulas.
    d2 = ((x[:, None, :] - means_init[None, :, :]) ** 2).sum(axis=2)
    resp = np.zeros((n, j))
    resp[np.arange(n), d2.argmin(axis=1)] = 1.0
    nk = resp.sum(axis=0) + 10 * np.finfo(np.float64).eps
    means = resp.T @ x / nk[:, None]
    covs = np.empty((j, 3, 3))
    for c in range(j):
        diff = x - means[c]
        covs[c] = (resp[:, c] * diff.T) @ diff / nk[c]
        covs[c].flat[::4] += reg_covar
    weights = nk / nk.sum()

    gm = GaussianMixture(n_components=j, covariance_type="full", tol=tol, reg_covar=reg_covar,
                         max_iter=max_iter, n_init=1, weights_init=weights, means_init=means,
                         precisions_init=np.linalg.inv(covs))
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # tol = 0 never converges, on purpose
        gm.fit(x)

    with open(sys.argv[2], "w") as f:
        f.write(f"{gm.score(x):.17g} {gm.lower_bound_:.17g} {gm.n_iter_} {int(gm.converged_)}\n")
        for c in range(j):
            f.write(f"{gm.weights_[c]:.17g}\n")
        for c in range(j):
            f.write(" ".join(f"{v:.17g}" for v in gm.means_[c]) + "\n")
        for c in range(j):
            f.write(" ".join(f"{v:.17g}" for v in gm.covariances_[c].ravel()) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
