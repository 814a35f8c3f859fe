/* The Cholesky factor both C libraries of the IK use: compiled before ik_lm.c (the LM
   loop) and before uncertainty_kernel.c (the error bars), each library its own copy. */

#include <math.h>

typedef long long ll;

/* Cholesky A = U^T U in place; A: n x n, upper triangle, row-major (A[i * n + j], j >= i),
   overwritten by U. Returns 1 when A is not positive definite (a pivot <= 0 or NaN:
   LAPACK's test). Row-wise updates keep the inner loops contiguous, so the compiler
   vectorises them; rows with a zero multiplier are skipped, which, in a fill-reducing order,
   is most of them (limbs do not couple). */
static int cholesky_factor(double *A, ll n) {
    for (ll j = 0; j < n; j++) {
        double *Uj = A + j * n;
        double d = Uj[j];
        if (!(d > 0.0)) return 1;
        d = sqrt(d);
        Uj[j] = d;
        double inv = 1.0 / d;
        for (ll i = j + 1; i < n; i++) Uj[i] *= inv;
        for (ll k = j + 1; k < n; k++) {
            double u = Uj[k], *Ak = A + k * n;
            if (u == 0.0) continue;
            for (ll i = k; i < n; i++) Ak[i] -= u * Uj[i];
        }
    }
    return 0;
}
