/* The warm tracking loop and the row evaluator (compiled after ik_lm.c, in one library).

   ik_track_warm runs TrialTracker's warm frames rule for rule (track_native.py binds it);
   ik_eval_rows evaluates a compiled function on many rows (CompiledFunction.rows). Both are
   appended to ik_lm.c, whose static functions they call, and built as one library. */

/* r's marker rows, sqrt_w (model point - target) per coordinate, as the residual function
   computes them: points, targets (3, M) column-major. */
static void marker_rows(const double *points, const double *targets, const double *sqrt_w,
                        ll M, double *r) {
    for (ll k = 0; k < M; k++)
        for (int i = 0; i < 3; i++)
            r[3 * k + i] = (points[3 * k + i] - targets[3 * k + i]) * sqrt_w[k];
}

static double median_of(double *v, ll n) { /* sorts v (n small: insertion sort) */
    for (ll i = 1; i < n; i++) {
        double x = v[i];
        ll j = i - 1;
        for (; j >= 0 && v[j] > x; j--) v[j + 1] = v[j];
        v[j + 1] = x;
    }
    return n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
}

/* TrialTracker's warm frames, in C (track_native.py): frames [0, F) of a chunk, each from
   the previous one's solution, until a frame needs Python: too few root markers, weights
   other than ref_w (the coordinate pulls follow them), or a solution that looks like a local
   minimum (TrialTracker._looks_like_local_minimum, rule for rule). Returns the frames done
   (the state is that after the last of them), or -1 when the residual failed.
   tr: ints [F, M, n, min_root, retry_every, history size H]; reals [jump_deg,
   error_jump_factor, high_error_m, restart_error_factor]; targets (F, M, 3); sqrt_w (F, M);
   ref_w (M); root (M, bytes); rotational (n, bytes); start pose p (3), R (9, column-major),
   x (n); history (H) ring of RMS values and its [count, head, frames_since_retry]; then the
   outputs per frame: p (3), R (9, row-major), x (n), marker errors (M; NaN: unweighted),
   iterations, converged; work (2 M doubles); the model's markers (M, 3). */
int ik_track_warm(void *const *ctx, void *const *tr) {
    const ll *ints = tr[0];
    const double *reals = tr[1], *targets = tr[2], *sqrt_w = tr[3], *ref_w = tr[4];
    const unsigned char *root = tr[5], *rotational = tr[6];
    double *start = tr[7], *hist = tr[8], *p_out = tr[10], *R_out = tr[11], *x_out = tr[12];
    double *err_out = tr[13], *work = tr[16], *points_out = tr[17];
    ll *hstate = tr[9], *it_out = tr[14], *conv_out = tr[15];
    ll F = ints[0], M = ints[1], n = ints[2], min_root = ints[3], retry_every = ints[4];
    ll H = ints[5];
    const double **arg0 = (const double **)ctx[1];
    double **res[2] = {(double **)ctx[3], (double **)ctx[4]};
    const double **arg[2] = {(const double **)ctx[1], (const double **)ctx[2]};
    const double *out = ctx[13];
    double *tbuf = (double *)arg0[3], *wbuf = (double *)arg0[4];
    /* A frame starts at the last one's solution, whose Jacobian and model points do not
       depend on the targets: only the marker rows of r change (J, the regularisation and
       root task rows follow the pose and the weights, equal within the call). So the start
       is not evaluated again: a fifth of a warm frame's evaluations. */
    const ll *layout = ctx[7];
    ll nr = layout[0], sizes[3] = {nr, layout[3 + nr], 3 * M};
    int last = 0;
    for (ll f = 0; f < F; f++) {
        const double *t = targets + f * M * 3, *w = sqrt_w + f * M;
        ll n_root = 0;
        for (ll m = 0; m < M; m++) n_root += root[m] && w[m] > 0.0;
        if (n_root < min_root || memcmp(w, ref_w, (size_t)M * sizeof(double)) != 0) return f;
        for (ll i = 0; i < 3 * M; i++) tbuf[i] = isfinite(t[i]) ? t[i] : 0.0;
        memcpy(wbuf, w, (size_t)M * sizeof(double));
        memcpy((double *)arg0[0], start, 3 * sizeof(double));
        memcpy((double *)arg0[1], start + 3, 9 * sizeof(double));
        memcpy((double *)arg0[2], start + 12, (size_t)n * sizeof(double));
        if (f > 0) { /* the start is the last frame's solution, with the same weights */
            if (last != 0)
                for (int o = 0; o < 3; o++)
                    memcpy(res[0][o], res[last][o], (size_t)sizes[o] * sizeof(double));
            marker_rows(res[0][2], tbuf, wbuf, M, res[0][0]);
        }
        int slot = lm_run(ctx, f > 0);
        if (slot < 0) return -1;
        last = slot;
        const double *pts = res[slot][2], *x = arg[slot][2];
        double *err = err_out + f * M, sq = 0.0;
        ll counted = 0, n_high = 0;
        for (ll m = 0; m < M; m++) {
            double dx = pts[3 * m] - t[3 * m], dy = pts[3 * m + 1] - t[3 * m + 1];
            double dz = pts[3 * m + 2] - t[3 * m + 2];
            err[m] = w[m] > 0.0 ? sqrt(dx * dx + dy * dy + dz * dz) : NAN;
            if (err[m] == err[m]) {
                sq += err[m] * err[m];
                counted++;
                n_high += err[m] > reals[2];
            }
        }
        double rms = sqrt(sq / (double)counted), step = 0.0;
        for (ll i = 0; i < n; i++)
            if (rotational[i]) step = fmax(step, fabs(x[i] - start[12 + i]));
        int stuck = step * 57.29577951308232 > reals[0];
        ll count = hstate[0], since = hstate[2] + 1;
        if (!stuck && count >= 5) {
            double window[64];
            int has_nan = 0;
            for (ll i = 0; i < count; i++) {
                window[i] = hist[i];
                has_nan |= hist[i] != hist[i];
            }
            double median = has_nan ? NAN : median_of(window, count);
            stuck = rms > reals[1] * median && rms > 0.01;
        }
        if (!stuck && n_high > 0 && since >= retry_every) {
            ll k = 0;
            for (ll m = 0; m < M; m++)
                if (err[m] == err[m]) work[k++] = err[m];
            double limit = reals[3] * median_of(work, k);
            for (ll m = 0; m < M && !stuck; m++) stuck = err[m] > reals[2] && err[m] > limit;
        }
        if (stuck) return f;
        hist[hstate[1]] = rms; /* the ring: oldest value replaced once full */
        hstate[1] = (hstate[1] + 1) % H;
        hstate[0] = count < H ? count + 1 : H;
        hstate[2] = since;
        memcpy(start, arg[slot][0], 3 * sizeof(double));
        memcpy(start + 3, arg[slot][1], 9 * sizeof(double));
        memcpy(start + 12, x, (size_t)n * sizeof(double));
        memcpy(p_out + 3 * f, start, 3 * sizeof(double));
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) R_out[9 * f + 3 * i + j] = start[3 + i + 3 * j];
        memcpy(x_out + n * f, x, (size_t)n * sizeof(double));
        memcpy(points_out + 3 * M * f, pts, (size_t)(3 * M) * sizeof(double)); /* (3, M) F */
        it_out[f] = (ll)out[1];
        conv_out[f] = (ll)out[2];
    }
    return F;
}

/* A compiled function evaluated on F rows (CompiledFunction.rows): spec holds the function,
   its arg, res, iw, w, then ints [F, n_in, n_out, sz_arg, sz_res, input strides (n_in; 0: a
   constant, its buffer in arg kept), output strides (n_out)], the inputs' and the outputs'
   first rows. Row f reads input i at in[i] + f * stride and writes output o likewise.
   Returns the rows done (< F: the function failed on the next). */
int ik_eval_rows(void *const *spec) {
    residual_fn f = (residual_fn)spec[0];
    const ll *ints = spec[5];
    ll F = ints[0], n_in = ints[1], n_out = ints[2], sz_arg = ints[3], sz_res = ints[4];
    const ll *in_stride = ints + 5, *out_stride = in_stride + n_in;
    const double *const *in = spec[6];
    double *const *out = spec[7];
    const double *arg[sz_arg];
    double *res[sz_res];
    memcpy(arg, spec[1], (size_t)sz_arg * sizeof(double *));
    memcpy(res, spec[2], (size_t)sz_res * sizeof(double *));
    for (ll r = 0; r < F; r++) {
        for (ll i = 0; i < n_in; i++)
            if (in_stride[i]) arg[i] = in[i] + r * in_stride[i];
        for (ll o = 0; o < n_out; o++) res[o] = out[o] + r * out_stride[o];
        if (f(arg, res, spec[3], spec[4], 0) != 0) return (int)r;
    }
    return (int)F;
}
