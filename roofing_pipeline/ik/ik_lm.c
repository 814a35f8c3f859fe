/* The per-frame Levenberg-Marquardt loop (compiled.NativeLM binds it); ik_track.c follows it
   in one library.

   Written in C because, with the residual and Jacobian already compiled, the NumPy bookkeeping
   of one iteration (normal equations, bound mask, factorisation, step) cost five times the
   evaluation. It runs FrameSolver's projected LM rule for rule (solver.py explains each rule);
   only the summation order of the sums differs from NumPy's, a rounding-level difference.
   The residual is the CasADi-generated function, called through a pointer: this file does
   not depend on the model and compiles in a fraction of a second, once per machine. */

#include <math.h>
#include <string.h>

typedef long long ll;
typedef int (*residual_fn)(const double **arg, double **res, ll *iw, double *w, int mem);

/* g = J^T r and the lower triangle of H = J^T J (row-major: H[i * nx + j], j <= i) from the
   nonzeros v of J, listed row by row: row k holds v[pos[e]] in column col[e] for e in
   [rowptr[k], rowptr[k + 1]), columns ascending. val: nx doubles of scratch. */
static void normal_equations(const double *v, const double *r, ll nr, ll nx, const ll *rowptr,
                             const ll *col, const ll *pos, double *g, double *H, double *val) {
    memset(g, 0, (size_t)nx * sizeof(double));
    memset(H, 0, (size_t)(nx * nx) * sizeof(double));
    for (ll k = 0; k < nr; k++) {
        ll e0 = rowptr[k], nz = rowptr[k + 1] - e0;
        const ll *c = col + e0;
        for (ll a = 0; a < nz; a++) val[a] = v[pos[e0 + a]];
        for (ll a = 0; a < nz; a++) {
            double va = val[a];
            if (va == 0.0) continue; /* the rows of a missing marker, mostly */
            double *row = H + c[a] * nx;
            g[c[a]] += va * r[k];
            for (ll b = 0; b <= a; b++) row[c[b]] += va * val[b];
        }
    }
}

/* b becomes A^-1 b, from A's factor U (cholesky_factor). */
static void cholesky_apply(const double *U, ll n, double *b) {
    for (ll k = 0; k < n; k++) { /* U^T y = b */
        const double *Uk = U + k * n;
        b[k] /= Uk[k];
        for (ll i = k + 1; i < n; i++) b[i] -= Uk[i] * b[k];
    }
    for (ll i = n - 1; i >= 0; i--) { /* U x = y */
        const double *Ui = U + i * n;
        double s = b[i];
        for (ll k = i + 1; k < n; k++) s -= Ui[k] * b[k];
        b[i] = s / Ui[i];
    }
}

/* g = J^T r, summed as normal_equations sums it (the same values). */
static void gradient(const double *v, const double *r, ll nr, ll nx, const ll *rowptr,
                     const ll *col, const ll *pos, double *g) {
    memset(g, 0, (size_t)nx * sizeof(double));
    for (ll k = 0; k < nr; k++)
        for (ll e = rowptr[k]; e < rowptr[k + 1]; e++) {
            double va = v[pos[e]];
            if (va != 0.0) g[col[e]] += va * r[k];
        }
}

/* The unknowns free this iteration, in elimination order, into free_; returns their count.
   A coordinate on a bound whose gradient points outwards stays fixed. */
static ll free_set(const double *x, const double *g, const double *lower, const double *upper,
                   const ll *order, ll nx, ll *free_) {
    ll nf = 0;
    for (ll t = 0; t < nx; t++) {
        ll i = order[t];
        if (i >= 6 && ((x[i - 6] <= lower[i - 6] + 1e-12 && g[i] > 0) ||
                       (x[i - 6] >= upper[i - 6] - 1e-12 && g[i] < 0)))
            continue;
        free_[nf++] = i;
    }
    return nf;
}

/* The step (nf values, in free_ order) scattered into dx (nx); returns the decrease the
   Gauss-Newton model predicts for it, -(2 g.dx + dx^T H dx), from the damped system it
   solved (A dx = -g): -g.dx + lam sum H_ii dx_i^2 + 1e-12 |dx|^2; *largest: max |dx_i|.
   *clamped: whether a bound cuts the step (x: the coordinates, n = nx - 6). */
static double scatter_step(const double *step, const double *g, const double *H,
                           const ll *free_, ll nf, ll nx, double lam, const double *x,
                           const double *lower, const double *upper, double *dx,
                           double *largest, int *clamped) {
    double predicted = 0.0;
    *largest = 0.0;
    memset(dx, 0, (size_t)nx * sizeof(double));
    for (ll a = 0; a < nf; a++) {
        ll i = free_[a];
        dx[i] = step[a];
        *largest = fmax(*largest, fabs(step[a]));
        predicted += step[a] * (-g[i] + (lam * H[i * nx + i] + 1e-12) * step[a]);
    }
    *clamped = 0;
    for (ll i = 0; i < nx - 6 && !*clamped; i++) {
        double v = x[i] + dx[6 + i];
        *clamped = v < lower[i] || v > upper[i];
    }
    return predicted;
}

/* out = R exp([w]x), Rodrigues' formula as rotations.exp_so3; matrices column-major. */
static void rotate(const double *R, const double *w, double *out) {
    double theta = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    double K[9] = {0.0, w[2], -w[1], -w[2], 0.0, w[0], w[1], -w[0], 0.0};
    double a = 1.0, b = 0.5, bK[9], E[9];
    if (!(theta < 1e-8)) {
        a = sin(theta) / theta;
        b = (1.0 - cos(theta)) / (theta * theta);
    }
    for (int i = 0; i < 9; i++) bK[i] = b * K[i];
    for (int j = 0; j < 3; j++)
        for (int i = 0; i < 3; i++) {
            double s = 0.0;
            for (int k = 0; k < 3; k++) s += bK[i + 3 * k] * K[k + 3 * j];
            E[i + 3 * j] = (i == j ? 1.0 : 0.0) + a * K[i + 3 * j] + s;
        }
    for (int j = 0; j < 3; j++)
        for (int i = 0; i < 3; i++) {
            double s = 0.0;
            for (int k = 0; k < 3; k++) s += R[i + 3 * k] * E[k + 3 * j];
            out[i + 3 * j] = s;
        }
}

static double sum_squares(const double *r, ll n) {
    double s = 0.0;
    for (ll i = 0; i < n; i++) s += r[i] * r[i];
    return s;
}

/* One frame's projected LM; ctx: the pointers below, fixed for a problem, so that a call
   from Python converts one argument.
   Slot s is the pointer arrays arg[s], res[s] of the residual: its inputs 0-2 are the pose
   (p, R, x), the others shared; its outputs r, J (nonzeros), model points. Slot 0 holds the
   start; the return value is the slot holding the solution (-1: the residual failed).
   layout: residual rows nr, unknowns nx (6 + n), iteration limit, then J's nonzeros row by
   row (see normal_equations): rowptr (nr + 1), col, pos; then the unknowns in elimination
   order (nx; fill-reducing: distal joints first, the root's six, on every chain, late). tol: step
   tolerance, relative cost tolerance; lower, upper: (n) bounds; work: 2 nx^2 + 7 nx doubles;
   iwork: 2 nx; out: cost, iterations, converged (1 or 0). evaluated: slot 0's outputs are
   those of its pose already (ik_track_warm), so the start is not evaluated again. */
static int lm_run(void *const *ctx, int evaluated) {
    residual_fn f = (residual_fn)ctx[0];
    const double **arg[2] = {(const double **)ctx[1], (const double **)ctx[2]};
    double **res[2] = {(double **)ctx[3], (double **)ctx[4]};
    ll *iw = ctx[5];
    double *w = ctx[6];
    const ll *layout = ctx[7];
    const double *tol = ctx[8], *lower = ctx[9], *upper = ctx[10];
    double *work = ctx[11], *out = ctx[13];
    ll *iwork = ctx[12];
    ll nr = layout[0], nx = layout[1], max_iterations = layout[2], n = nx - 6;
    const ll *rowptr = layout + 3, *col = rowptr + nr + 1, *pos = col + rowptr[nr];
    const ll *order = pos + rowptr[nr];
    double *g = work, *H = g + nx, *A = H + nx * nx, *step = A + nx * nx, *dx = step + nx;
    double *val = dx + nx, *g2 = val + nx, *step2 = g2 + nx, *dx2 = step2 + nx;
    ll *free_ = iwork, *free2 = iwork + nx;
    int cur = 0, converged = 0, fresh = 0, factored = 0, near = 0, clamped;
    ll iteration = 0, nf = 0;
    if (!evaluated && f(arg[0], res[0], iw, w, 0) != 0) return -1;
    double cost = sum_squares(res[0][0], nr), lam = 1e-6, lam_factored = 0.0, largest;
    while (iteration < max_iterations) {
        iteration++;
        const double *x = arg[cur][2];
        if (!fresh && factored && near) {
            /* After an accepted step, before forming the normal equations anew: the
               gradient there and the last factor (the Hessian changes little over a step
               this close to a minimum) predict the next step. When that step is negligible
               by half the tolerance (room for the factor's age), this iterate is the
               solution: a warm frame's last system is never formed. Tried only once a step
               took less than 1% off the cost: before that it would fail anyway. */
            gradient(res[cur][1], res[cur][0], nr, nx, rowptr, col, pos, g2);
            ll nf2 = free_set(x, g2, lower, upper, order, nx, free2);
            if (nf2 == nf && memcmp(free2, free_, (size_t)nf * sizeof(ll)) == 0) {
                for (ll a = 0; a < nf; a++) step2[a] = -g2[free_[a]];
                cholesky_apply(A, nf, step2);
                double predicted = scatter_step(step2, g2, H, free_, nf, nx, lam_factored, x,
                                                lower, upper, dx2, &largest, &clamped);
                if (!clamped && (largest < tol[0] || predicted <= 0.5 * tol[1] * cost)) {
                    converged = 1;
                    break;
                }
            }
        }
        if (!fresh)
            normal_equations(res[cur][1], res[cur][0], nr, nx, rowptr, col, pos, g, H, val);
        fresh = 1;
        nf = free_set(x, g, lower, upper, order, nx, free_);
        for (ll a = 0; a < nf; a++) {
            for (ll b = a; b < nf; b++) {
                ll i = free_[a], j = free_[b];
                A[a * nf + b] = i > j ? H[i * nx + j] : H[j * nx + i];
            }
            A[a * nf + a] *= 1.0 + lam;
            A[a * nf + a] += 1e-12;
            step[a] = -g[free_[a]];
        }
        factored = !cholesky_factor(A, nf);
        if (!factored) {
            lam = fmax(lam * 10.0, 1e-6);
            continue;
        }
        lam_factored = lam;
        cholesky_apply(A, nf, step);
        double predicted = scatter_step(step, g, H, free_, nf, nx, lam, x, lower, upper, dx,
                                        &largest, &clamped);
        /* A step too small to matter, by its size or by the decrease the model predicts for
           it (which tracks the true one closely near a minimum), is not taken: its
           evaluation would only confirm convergence. */
        if (!clamped && (largest < tol[0] || predicted <= tol[1] * cost)) {
            converged = 1;
            break;
        }
        int cand = 1 - cur;
        double *p1 = (double *)arg[cand][0], *R1 = (double *)arg[cand][1];
        double *x1 = (double *)arg[cand][2];
        for (int i = 0; i < 3; i++) p1[i] = arg[cur][0][i] + dx[i];
        rotate(arg[cur][1], dx + 3, R1);
        for (ll i = 0; i < n; i++) {
            double v = x[i] + dx[6 + i];
            x1[i] = v < lower[i] ? lower[i] : (v > upper[i] ? upper[i] : v);
        }
        if (f(arg[cand], res[cand], iw, w, 0) != 0) return -1;
        double cost_new = sum_squares(res[cand][0], nr);
        if (cost_new <= cost) {
            int small = largest < tol[0] || cost - cost_new <= tol[1] * cost;
            near = cost - cost_new <= 1e-2 * cost;
            cur = cand;
            cost = cost_new;
            fresh = 0;
            lam = fmax(lam * 0.2, 1e-9);
            if (small) {
                converged = 1;
                break;
            }
        } else {
            lam = fmax(lam * 10.0, 1e-4);
            if (lam > 1e10) {
                converged = 1; /* no descent direction left: a (local) minimum */
                break;
            }
        }
    }
    out[0] = cost;
    out[1] = (double)iteration;
    out[2] = converged;
    return cur;
}

int ik_lm_solve(void *const *ctx) { return lm_run(ctx, 0); }
