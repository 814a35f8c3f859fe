/* The covariances of a chunk's anchor frames (ik.uncertainty_native binds this file).

   The same numbers as ik.uncertainty.covariances (its docstring has the model), from the
   nonzeros of the Jacobians rather than their dense arrays: a marker row touches only the
   root and its own chain (about 9 of 40 unknowns), and an output only its chain, so the
   sums run over nonzeros and the covariance is computed only where an output or a marker
   row reads it. Per anchor: H and the components' M_g from the residual's Jacobian, the
   Cholesky factor of H over the free unknowns (in the IK's fill-reducing order), W = H^-1,
   S_g = M_g W and Cov_g = W M_g W on the entries needed, the held coordinates' conditional
   variances, then the outputs' blocks and (flagged anchors) the noise sums. Only the
   summation order differs from NumPy's: a rounding-level difference.
   Also the anchors' choice (ik.uncertainty_chunk.choose_anchors, rule for rule). */

#include <math.h>
#include <string.h>

typedef long long ll;

#define G 3 /* components: measured, filled (1 m^2 per axis), prior */

/* X = U^-1 (upper triangular, n x n row-major), row by row from the last: row i of X is
   (e_i - sum_{k > i} U_ik X_k) / U_ii, X_k the rows already made (zero multipliers
   skipped). */
static void triangular_inverse(const double *U, ll n, double *X) {
    memset(X, 0, (size_t)(n * n) * sizeof(double));
    for (ll i = n - 1; i >= 0; i--) {
        const double *Ui = U + i * n;
        double *Xi = X + i * n, inv = 1.0 / Ui[i];
        for (ll k = i + 1; k < n; k++) {
            double u = Ui[k];
            if (u == 0.0) continue;
            const double *Xk = X + k * n;
            for (ll j = k; j < n; j++) Xi[j] -= u * Xk[j];
        }
        for (ll j = i + 1; j < n; j++) Xi[j] *= inv;
        Xi[i] = inv;
    }
}

/* Each block's (3 rows') columns, once per call (block_supports): start (blocks + 1) into
   cols, and per nonzero e its column's place in its block's list, place[e]. */
typedef struct {
    const ll *start, *cols, *place;
} supports;

/* Everything one call reads and writes (the Python side fills it: uncertainty_native). */
typedef struct {
    ll A, nx, R, M, K, P, C, nJ, nK, nP, nC, nN;
    const ll *J_layout, *K_layout, *P_layout, *C_layout; /* rowptr, col, pos per matrix */
    const ll *order, *pairs;                               /* elimination order; (nN, 2) */
    const double *Jv, *Kv, *Pv, *Cv;                       /* nonzeros per anchor */
    const double *sqrt_w, *prior_var, *errors;
    const unsigned char *filled, *free_, *noise;
    double *kp, *rot, *coords, *sums;
    double *work;
    ll *free_list;
    supports Js, Ks, Ps; /* the markers' (J's first 3M rows), keypoints', rotations' blocks */
} inputs;

/* The supports of `blocks` blocks of 3 rows of a matrix of nnz nonzeros, in blocks + 1 +
   2 nnz ints taken from *next (which moves past them). mark: nx ints, all -1, left so. */
static supports block_supports(const ll *layout, ll rows, ll blocks, ll nnz, ll **next,
                               ll *mark) {
    const ll *rowptr = layout, *col = rowptr + rows + 1;
    ll *bstart = *next, *bcols = bstart + blocks + 1, *place = bcols + nnz, n = 0;
    *next = place + nnz;
    for (ll b = 0; b < blocks; b++) {
        ll first = bstart[b] = n;
        for (ll e = rowptr[3 * b]; e < rowptr[3 * b + 3]; e++)
            if (mark[col[e]] < first) mark[col[e]] = n, bcols[n++] = col[e];
        for (ll i = first + 1; i < n; i++) /* ascending: the lower triangle is j <= i */
            for (ll j = i; j > first && bcols[j - 1] > bcols[j]; j--) {
                ll t = bcols[j];
                bcols[j] = bcols[j - 1], bcols[j - 1] = t;
            }
        for (ll i = first; i < n; i++) mark[bcols[i]] = i;
        for (ll e = rowptr[3 * b]; e < rowptr[3 * b + 3]; e++) place[e] = mark[col[e]] - first;
    }
    bstart[blocks] = n;
    for (ll i = 0; i < n; i++) mark[bcols[i]] = -1;
    return (supports){bstart, bcols, place};
}

#define MAXS 64 /* a block's support, at most (nx <= 64) */

/* Block b's 3 rows (rows 3b .. 3b + 2 of a sparse matrix, nonzeros v) dense over its
   support, J3[a][s]; returns the support's size. */
static ll block_rows(const ll *layout, ll rows, const double *v, const supports *sp, ll b,
                     double J3[3][MAXS]) {
    const ll *rowptr = layout, *pos = rowptr + rows + 1 + rowptr[rows];
    ll ns = sp->start[b + 1] - sp->start[b];
    for (int a = 0; a < 3; a++) {
        for (ll s = 0; s < ns; s++) J3[a][s] = 0.0;
        for (ll e = rowptr[3 * b + a]; e < rowptr[3 * b + a + 1]; e++) J3[a][sp->place[e]] = v[pos[e]];
    }
    return ns;
}

/* J3 X J3^T (3 x 3, row-major into out) for X symmetric nx x nx, read on the support. */
static void sandwich(double J3[3][MAXS], const ll *support, ll ns, const double *X, ll nx,
                     double *out) {
    double u[3][MAXS]; /* u_a = J3_a X on the support */
    for (int a = 0; a < 3; a++)
        for (ll s = 0; s < ns; s++) u[a][s] = 0.0;
    for (ll r = 0; r < ns; r++) {
        const double *row = X + support[r] * nx;
        double sub[MAXS];
        for (ll s = 0; s < ns; s++) sub[s] = row[support[s]];
        for (int a = 0; a < 3; a++) {
            double j = J3[a][r];
            if (j == 0.0) continue;
            for (ll s = 0; s < ns; s++) u[a][s] += j * sub[s];
        }
    }
    for (int a = 0; a < 3; a++)
        for (int c = 0; c < 3; c++) {
            double t = 0.0;
            for (ll s = 0; s < ns; s++) t += u[a][s] * J3[c][s];
            out[3 * a + c] = t;
        }
}

/* The 3 x 3 blocks of a sparse output Jacobian times Cov_g times its transpose, for each
   component g that has rows (any[g]; the others' stay as they are); out_g: blocks x 9. */
static void output_blocks(const ll *layout, ll rows, const double *v, const double *cov,
                          const int *any, ll nx, ll blocks, const supports *sp, double *out,
                          ll stride) {
    double J3[3][MAXS];
    for (ll b = 0; b < blocks; b++) {
        ll ns = block_rows(layout, rows, v, sp, b, J3);
        for (int g = 0; g < G; g++)
            if (any[g])
                sandwich(J3, sp->cols + sp->start[b], ns, cov + g * nx * nx, nx,
                         out + g * stride + 9 * b);
    }
}

/* diag(Jc Cov Jc^T): the coordinates' variances. */
static void output_diagonal(const ll *layout, ll rows, const double *v, const double *cov,
                            ll nx, double *out) {
    const ll *rowptr = layout, *col = rowptr + rows + 1, *pos = col + rowptr[rows];
    for (ll r = 0; r < rows; r++) {
        double s = 0.0;
        for (ll e = rowptr[r]; e < rowptr[r + 1]; e++)
            for (ll f = rowptr[r]; f < rowptr[r + 1]; f++)
                s += v[pos[e]] * cov[col[e] * nx + col[f]] * v[pos[f]];
        out[r] = s;
    }
}

/* H and the components' M_g (lower triangles, row >= column): a marker's 3 rows at once on
   their support (one scatter of their sum J3^T J3, weighted by w_m into M_g), then the
   pull rows one by one. any[g]: the component has a nonzero row. */
static void normal_matrices(const inputs *in, ll a, double *H, double *Mg, int *any) {
    ll nx = in->nx, R = in->R, M = in->M, nn = nx * nx;
    const ll *rowptr = in->J_layout, *col = rowptr + R + 1, *pos = col + rowptr[R];
    const double *Jv = in->Jv + a * in->nJ, *sqrt_w = in->sqrt_w + a * M;
    const double *prior_var = in->prior_var + a * (R - 3 * M);
    const unsigned char *filled = in->filled + a * M;
    double J3[3][MAXS];
    for (ll m = 0; m < M; m++) {
        double s = sqrt_w[m];
        if (s == 0.0) continue; /* a missing marker: its rows are zero */
        int g = filled[m] ? 1 : 0;
        double d = s * s, *Mk = Mg + g * nn;
        ll ns = block_rows(in->J_layout, R, Jv, &in->Js, m, J3);
        const ll *support = in->Js.cols + in->Js.start[m];
        for (ll i = 0; i < ns; i++) {
            ll si = support[i];
            double *Hrow = H + si * nx, *Mrow = Mk + si * nx;
            for (ll j = 0; j <= i; j++) {
                ll sj = support[j];
                double t = J3[0][i] * J3[0][j] + J3[1][i] * J3[1][j] + J3[2][i] * J3[2][j];
                Hrow[sj] += t;
                Mrow[sj] += d * t;
                any[g] |= t != 0.0;
            }
        }
    }
    double val[MAXS];
    for (ll k = 3 * M; k < R; k++) {
        double d = prior_var[k - 3 * M];
        ll e0 = rowptr[k], nz = rowptr[k + 1] - e0;
        const ll *c = col + e0;
        for (ll e = 0; e < nz; e++) val[e] = Jv[pos[e0 + e]];
        double *Mk = Mg + 2 * nn;
        for (ll e = 0; e < nz; e++) {
            double ve = val[e];
            if (ve == 0.0) continue;
            double *Hrow = H + c[e] * nx, *Mrow = Mk + c[e] * nx;
            for (ll f = 0; f <= e; f++) {
                double t = ve * val[f];
                Hrow[c[f]] += t;
                Mrow[c[f]] += d * t;
            }
            any[2] |= d != 0.0;
        }
    }
}

/* The noise sums of an anchor: per fitted marker, the leverage h_i = tr(Jw_i W Jw_i^T) and
   the fitted marker's variance tr(J_i Cov_g J_i^T) = tr(Jw_i Cov_g Jw_i^T) / w_i, by
   class. */
static void noise_sums(const inputs *in, ll a, const double *W, const double *cov,
                       const int *any) {
    ll nx = in->nx, M = in->M, nn = nx * nx;
    const double *Jv = in->Jv + a * in->nJ, *sqrt_w = in->sqrt_w + a * M;
    const double *errors = in->errors + a * M;
    const unsigned char *filled = in->filled + a * M;
    double *residual = in->sums, *design = residual + 2, *prior = design + 4;
    double *samples = prior + 2;
    double J3[3][MAXS], out[9];
    for (ll m = 0; m < M; m++) {
        double s = sqrt_w[m];
        if (!(s > 0.0)) continue;
        int c = filled[m] ? 1 : 0;
        ll ns = block_rows(in->J_layout, in->R, Jv, &in->Js, m, J3);
        const ll *support = in->Js.cols + in->Js.start[m];
        double fitted[G] = {0.0, 0.0, 0.0};
        sandwich(J3, support, ns, W, nx, out);
        double h = out[0] + out[4] + out[8];
        for (int g = 0; g < G; g++)
            if (any[g]) {
                sandwich(J3, support, ns, cov + g * nn, nx, out);
                fitted[g] = out[0] + out[4] + out[8];
            }
        double w = s * s;
        residual[c] += errors[m] * errors[m];
        samples[c] += 1.0;
        design[2 * c + c] += 3.0 - 2.0 * h;
        design[2 * c + 0] += fitted[0] / w;
        design[2 * c + 1] += fitted[1] / w;
        prior[c] += fitted[2] / w;
    }
}

/* One anchor; returns 1 when H is not positive definite (its outputs: NaN). */
static int anchor(const inputs *in, ll a) {
    ll nx = in->nx, M = in->M, nn = nx * nx;
    const double *sqrt_w = in->sqrt_w + a * M;
    const unsigned char *filled = in->filled + a * M, *free_ = in->free_ + a * nx;
    double *H = in->work, *Mg = H + nn, *Uf = Mg + G * nn, *X = Uf + nn, *W = X + nn;
    double *S = W + nn, *ST = S + nn, *cov = ST + nn;
    ll *free_list = in->free_list;
    int any[G] = {0, 0, 0}, used[G] = {1, 0, 1};
    for (ll m = 0; m < M; m++) used[1] |= filled[m] && sqrt_w[m] != 0.0;
    /* only the components this anchor has rows of are summed (and so zeroed) */
    memset(H, 0, (size_t)(2 * nn) * sizeof(double));
    if (used[1]) memset(Mg + nn, 0, (size_t)nn * sizeof(double));
    memset(Mg + 2 * nn, 0, (size_t)nn * sizeof(double));
    normal_matrices(in, a, H, Mg, any);
    for (ll i = 0; i < nx; i++)
        for (ll j = 0; j < i; j++) {
            H[j * nx + i] = H[i * nx + j];
            for (int g = 0; g < G; g++)
                if (used[g]) Mg[g * nn + j * nx + i] = Mg[g * nn + i * nx + j];
        }
    /* the free unknowns in elimination order; H over them, factored and inverted */
    ll nf = 0;
    for (ll t = 0; t < nx; t++)
        if (free_[in->order[t]]) free_list[nf++] = in->order[t];
    for (ll u = 0; u < nf; u++)
        for (ll v = u; v < nf; v++) Uf[u * nf + v] = H[free_list[u] * nx + free_list[v]];
    if (cholesky_factor(Uf, nf)) return 1;
    triangular_inverse(Uf, nf, X);
    memset(W, 0, (size_t)nn * sizeof(double));
    for (ll u = 0; u < nf; u++)
        for (ll v = u; v < nf; v++) { /* (X X^T)_uv: X upper, so k from v */
            const double *Xu = X + u * nf, *Xv = X + v * nf;
            double s = 0.0;
            for (ll k = v; k < nf; k++) s += Xu[k] * Xv[k];
            W[free_list[u] * nx + free_list[v]] = s;
            W[free_list[v] * nx + free_list[u]] = s;
        }
    /* Cov_g = W M_g W on the needed entries: S = M_g W (rows of M_g's nonzeros times rows of
       W), Cov_pq = S^T_p . W_q. W's held rows and columns are zero, which drops M_g's. */
    double *kp = in->kp + a * G * in->K * 9, *rot = in->rot + a * G * in->P * 9;
    double *coords = in->coords + a * G * in->C;
    for (int g = 0; g < G; g++) {
        double *Cg = cov + g * nn; /* written on the pairs only: the outputs read no other */
        if (!any[g]) { /* no row of this component (no filled marker): all zero */
            memset(kp + g * in->K * 9, 0, (size_t)(in->K * 9) * sizeof(double));
            memset(rot + g * in->P * 9, 0, (size_t)(in->P * 9) * sizeof(double));
            memset(coords + g * in->C, 0, (size_t)in->C * sizeof(double));
            continue;
        }
        const double *Mk = Mg + g * nn;
        memset(S, 0, (size_t)nn * sizeof(double));
        for (ll k = 0; k < nx; k++) {
            if (!free_[k]) continue; /* W's row k is zero: Cov never reads S's */
            double *Sk = S + k * nx;
            const double *Mrow = Mk + k * nx;
            for (ll j = 0; j < nx; j++) {
                double m = Mrow[j];
                if (m == 0.0 || !free_[j]) continue;
                const double *Wj = W + j * nx;
                for (ll q = 0; q < nx; q++) Sk[q] += m * Wj[q];
            }
        }
        for (ll i = 0; i < nx; i++)
            for (ll j = 0; j < nx; j++) ST[j * nx + i] = S[i * nx + j];
        for (ll e = 0; e < in->nN; e++) {
            ll p = in->pairs[2 * e], q = in->pairs[2 * e + 1];
            const double *Sp = ST + p * nx, *Wq = W + q * nx;
            double s = 0.0;
            if (free_[p] && free_[q])
                for (ll k = 0; k < nx; k++) s += Sp[k] * Wq[k];
            Cg[p * nx + q] = s;
            Cg[q * nx + p] = s;
        }
        /* a held coordinate's own conditional variance: M_jj / H_jj^2 */
        for (ll j = 0; j < nx; j++)
            if (!free_[j]) Cg[j * nx + j] = Mk[j * nx + j] / (H[j * nx + j] * H[j * nx + j]);
        output_diagonal(in->C_layout, in->C, in->Cv + a * in->nC, Cg, nx, coords + g * in->C);
    }
    output_blocks(in->K_layout, 3 * in->K, in->Kv + a * in->nK, cov, any, nx, in->K, &in->Ks,
                  kp, in->K * 9);
    output_blocks(in->P_layout, 3 * in->P, in->Pv + a * in->nP, cov, any, nx, in->P, &in->Ps,
                  rot, in->P * 9);
    if (in->noise[a]) noise_sums(in, a, W, cov, any);
    return 0;
}

/* The covariances of A anchors (ctx: the inputs struct's fields, in order, as the binding
   lays them out). Returns the anchors whose H was not positive definite (NaN outputs). */
int unc_covariances(const ll *ints, void *const *ptr) {
    inputs in;
    in.A = ints[0], in.nx = ints[1], in.R = ints[2], in.M = ints[3], in.K = ints[4];
    in.P = ints[5], in.C = ints[6], in.nJ = ints[7], in.nK = ints[8], in.nP = ints[9];
    in.nC = ints[10], in.nN = ints[11];
    in.J_layout = ptr[0], in.K_layout = ptr[1], in.P_layout = ptr[2], in.C_layout = ptr[3];
    in.order = ptr[4], in.pairs = ptr[5];
    in.Jv = ptr[6], in.Kv = ptr[7], in.Pv = ptr[8], in.Cv = ptr[9];
    in.sqrt_w = ptr[10], in.prior_var = ptr[11], in.errors = ptr[12];
    in.filled = ptr[13], in.free_ = ptr[14], in.noise = ptr[15];
    in.kp = ptr[16], in.rot = ptr[17], in.coords = ptr[18], in.sums = ptr[19];
    in.work = ptr[20];
    if (in.nx > MAXS) return -1;
    /* iwork (ptr[21]): the free list (nx), marks (nx), then the markers', keypoints' and
       rotations' block supports (blocks + 1 + 2 nnz each) */
    ll *iwork = ptr[21], *mark = iwork + in.nx, *next = iwork + 2 * in.nx;
    in.free_list = iwork;
    for (ll i = 0; i < in.nx; i++) mark[i] = -1;
    in.Js = block_supports(in.J_layout, in.R, in.M, in.nJ, &next, mark);
    in.Ks = block_supports(in.K_layout, 3 * in.K, in.K, in.nK, &next, mark);
    in.Ps = block_supports(in.P_layout, 3 * in.P, in.P, in.nP, &next, mark);
    int failed = 0;
    for (ll a = 0; a < in.A; a++) {
        if (anchor(&in, a)) {
            failed++;
            double nan = NAN;
            for (ll i = 0; i < G * in.K * 9; i++) in.kp[a * G * in.K * 9 + i] = nan;
            for (ll i = 0; i < G * in.P * 9; i++) in.rot[a * G * in.P * 9 + i] = nan;
            for (ll i = 0; i < G * in.C; i++) in.coords[a * G * in.C + i] = nan;
        }
    }
    return failed;
}

/* settled's rule on one coordinate's column h (F frames, `stride` apart): a run of frames on,
   or off, a bound shorter than `frames` takes the state of the long run before it (before
   the first long run: that run's). runs: scratch, 2 F. */
static void settle_column(unsigned char *h, ll F, ll stride, ll frames, ll *runs) {
    ll R = 0, first_long = -1;
    for (ll f = 0; f < F; f++) {
        if (f == 0 || h[f * stride] != h[(f - 1) * stride]) runs[2 * R] = f, runs[2 * R + 1] = 0, R++;
        runs[2 * R - 1]++;
    }
    for (ll r = 0; r < R && first_long < 0; r++)
        if (runs[2 * r + 1] >= frames) first_long = r;
    if (R < 2 || first_long < 0) return; /* one state throughout, or no long run: as it is */
    unsigned char state = h[runs[2 * first_long] * stride];
    for (ll r = 0; r < R; r++) {
        ll start = runs[2 * r], length = runs[2 * r + 1];
        if (length >= frames) state = h[start * stride];
        for (ll f = start; f < start + length; f++) h[f * stride] = state;
    }
}

/* ik.uncertainty_chunk.settled and runs, rule for rule: ints [F, M, n, frames]; sqrt_w,
   filled (F, M); held (F, n) the coordinates on a bound, settled in place; flags (F, 2):
   solved (read) and changed (written: the markers' weights or fills, the bound states or the
   solved state differ from the frame before; the first frame's: 1). runs: scratch, 2 F. */
void unc_pattern(const ll *ints, const double *sqrt_w, const unsigned char *filled,
                 unsigned char *held, unsigned char *flags, ll *runs) {
    ll F = ints[0], M = ints[1], n = ints[2], frames = ints[3];
    if (frames > 1)
        for (ll j = 0; j < n; j++) settle_column(held + j, F, n, frames, runs);
    for (ll f = 0; f < F; f++) {
        int c = f == 0 || flags[2 * f] != flags[2 * (f - 1)];
        const double *w = sqrt_w + f * M;
        const unsigned char *fi = filled + f * M, *h = held + f * n;
        for (ll m = 0; m < M && !c; m++) c = w[m] != w[m - M] || fi[m] != fi[m - M];
        for (ll j = 0; j < n && !c; j++) c = h[j] != h[j - n];
        flags[2 * f + 1] = (unsigned char)c;
    }
}

/* How far frame f has turned from frame a: the largest change of a coordinate (rad or m, as
   choose_anchors takes it) or the root's rotation angle between them (R row-major). */
static double turned(const double *x, const double *R, ll n, ll f, ll a) {
    double angle = 0.0;
    for (ll i = 0; i < n; i++) angle = fmax(angle, fabs(x[f * n + i] - x[a * n + i]));
    const double *Ra = R + 9 * a, *Rf = R + 9 * f;
    double trace = 0.0; /* tr(Ra^T Rf) */
    for (int i = 0; i < 9; i++) trace += Ra[i] * Rf[i];
    double c = (trace - 1.0) / 2.0;
    c = c < -1.0 ? -1.0 : (c > 1.0 ? 1.0 : c);
    return fmax(angle, acos(c));
}

/* choose_anchors' loop (ik.uncertainty_chunk), rule for rule: ints [F, n, stride]; x (F, n);
   R (F, 9); flags (F, 2): solved, changed; out: the anchors, ascending. Returns their count. */
ll unc_anchors(const ll *ints, const double *x, const double *R, const unsigned char *flags,
               double anchor_rad, ll *out) {
    ll F = ints[0], n = ints[1], stride = ints[2], count = 0, last = -1;
    for (ll f = 0; f < F; f++) {
        if (!flags[2 * f]) {
            last = -1;
            continue;
        }
        int ends_run = f + 1 == F || !flags[2 * (f + 1)] || flags[2 * (f + 1) + 1];
        if (last < 0 || flags[2 * f + 1] || ends_run) {
            out[count++] = f;
            last = f;
        } else if (f - last >= stride || turned(x, R, n, f, last) > anchor_rad) {
            last = f - 1 > last ? f - 1 : f;
            out[count++] = last;
            if (last != f && turned(x, R, n, f, last) > anchor_rad) {
                out[count++] = f;
                last = f;
            }
        }
    }
    return count;
}

/* sqrt of a variance: 0 for a rounding-negative one, NaN for NaN (as NumPy's clip, sqrt). */
static double root(double v) { return v > 0.0 ? sqrt(v) : (v == v ? 0.0 : NAN); }

/* Every frame's error bars from the anchors (ik.uncertainty_trial.frame_uncertainty, rule
   for rule): ints [F, K, C, D = 18 K + C]; combined (A, D) the anchors' outputs weighted by
   the noise variances (keypoints' 3 x 3, rotations' 3 x 3, coordinates'); i0, i1 (F) the
   anchors before and after (i0 < 0: not solved, NaN), t (F) the second's weight; zxy (F, K, 3)
   float32 the stored angles (deg, NaN taken as 0); hinge (K). Outputs, float32: cov (F, K, 9),
   sd (F, K, 3), zxy_sd (F, K, 3) deg, angle_sd (F, K) deg, coords_sd (F, C). */
void unc_frames(const ll *ints, const double *combined, const ll *i0, const ll *i1,
                const double *t, const float *zxy, const unsigned char *hinge, float *cov,
                float *sd, float *zxy_sd, float *angle_sd, float *coords_sd) {
    ll F = ints[0], K = ints[1], C = ints[2], D = ints[3];
    const double pi = 3.14159265358979323846; /* M_PI is POSIX, not C11 */
    const double deg = 180.0 / pi, rad = pi / 180.0;
    double v[18 * 64 + 256];
    for (ll f = 0; f < F; f++) {
        if (i0[f] < 0) {
            for (ll d = 0; d < D; d++) v[d] = NAN;
        } else {
            const double *a = combined + i0[f] * D, *b = combined + i1[f] * D;
            for (ll d = 0; d < D; d++) v[d] = a[d] + t[f] * (b[d] - a[d]);
        }
        for (ll k = 0; k < K; k++) {
            const double *P = v + 9 * k, *Q = v + 9 * K + 9 * k;
            for (int i = 0; i < 9; i++) cov[(f * K + k) * 9 + i] = (float)P[i];
            for (int i = 0; i < 3; i++) sd[(f * K + k) * 3 + i] = (float)root(P[4 * i]);
            angle_sd[f * K + k] = (float)(deg * root(Q[0] + Q[4] + Q[8]));
            const float *angles = zxy + (f * K + k) * 3; /* as ik.h5 stores them */
            double z = angles[0] == angles[0] ? angles[0] * rad : 0.0;
            double x = angles[1] == angles[1] ? angles[1] * rad : 0.0;
            double ca = cos(z), sa = sin(z), ic = 1.0 / cos(x), sb = sin(x);
            /* E^-1's rows e_i, (z, x, y) of the rotation increment (_euler_rates_inverse):
               (sb sa / cb, -sb ca / cb, 1), (ca, sa, 0), (-sa / cb, ca / cb, 0); the variances
               e_i^T Q e_i of the symmetric Q */
            double e0 = sb * sa * ic, e1 = -sb * ca * ic, f0 = -sa * ic, f1 = ca * ic;
            double var[3] = {
                e0 * e0 * Q[0] + e1 * e1 * Q[4] + Q[8] +
                    2.0 * (e0 * e1 * Q[1] + e0 * Q[2] + e1 * Q[5]),
                ca * ca * Q[0] + sa * sa * Q[4] + 2.0 * ca * sa * Q[1],
                f0 * f0 * Q[0] + f1 * f1 * Q[4] + 2.0 * f0 * f1 * Q[1],
            };
            for (int i = 0; i < 3; i++) {
                double out = deg * root(var[i]);
                if (hinge[k] && i > 0) out = out == out ? 0.0 : NAN;
                zxy_sd[(f * K + k) * 3 + i] = (float)out;
            }
        }
        for (ll c = 0; c < C; c++) coords_sd[f * C + c] = (float)root(v[18 * K + c]);
    }
}
