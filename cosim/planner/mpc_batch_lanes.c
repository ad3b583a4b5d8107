/* The solves of mpc_batch.c, LANES vehicles at once (issue 29 item 1): every double of solve_one becomes a
 * vector of LANES doubles, lane j holding vehicle j's value, and every operation is the scalar one applied
 * lane by lane (GCC vector extensions, -ffp-contract=off: IEEE +, -, *, / and sqrt per lane, no fused or
 * reordered sums; comparisons give masks, and the scalar `c ? a : 0` is a bitwise select). A vehicle's
 * doubles are therefore those of solve_one, whatever its lane and its neighbours: the gain is that the
 * latency chains of one vehicle (the Cholesky's and the triangular solves' sequences, the reverse sums,
 * the complementarity sums) run beside those of three others instead of one after another.
 * Each lane iterates its own vehicle; a lane whose vehicle stops (converged, non-finite, out of iterations
 * or a failed Cholesky) writes that vehicle's result with solve_one's output code and takes the next
 * unsolved vehicle, initialised by solve_one's own scalar code (load, rows). A lane with no vehicle left
 * restarts its last one, and its results are thrown away. Compiled after mpc_batch.c in one unit. */

#include <stdlib.h>

#define LANES 4
typedef double vd __attribute__((vector_size(8 * LANES)));
typedef long long vm __attribute__((vector_size(8 * LANES)));

static inline vd pk(vm m, vd a, vd b) { return (vd)(((vm)a & m) | ((vm)b & ~m)); }
static inline vd bc(double x) { vd v; int l; for (l = 0; l < LANES; l++) v[l] = x; return v; }
static inline vd vabs(vd x) { const vm m = (vm)bc(-0.0); return (vd)((vm)x & ~m); }

#define DATA_SCALARS(X) X(v0) X(dt) X(dec) X(mg) X(thw) X(len) X(tau) X(cd) X(cr) X(bl) X(wf) X(wsp) X(weff) \
    X(w1) X(w2) X(buf) X(wreg) X(half) X(vmin) X(vmax) X(dmax) X(amax)
#define DATA_ARRAYS(X) X(wtr) X(vb) X(fl) X(cbr) X(cgap) X(ccl) X(ub) X(env) X(vlo) X(vhi) X(vref)
#define DECL_S(f) vd f;
#define DECL_A(f) vd f[N];
typedef struct { DATA_SCALARS(DECL_S) DATA_ARRAYS(DECL_A) } DataV;

typedef struct {                  /* the lanes' iterates, as solve_one's locals */
    DataV d;
    vd V[N], b[N], sg[N], ep[N], g[R][N], s[R][N], lam[R][N], gscale, v0_last;
    int veh[LANES], it[LANES], iters[LANES], live[LANES];
} Lanes;

typedef struct {                  /* solve_lanes' state and scratch, on the heap */
    Lanes st;
    vd tr[N], brk[N], stp[N], hb[N], hs[N], he[N], dV[N], db[N], dsg[N], dep[N];
    vd sig[R][N], rp[R][N], rc[R][N], psi[R][N], y[R][N], jd[R][N];
    vd ds[R][N], dl[R][N], dsa[R][N], dla[R][N], rcs[R][N], M[N][N];
    vd rd[4][N], jp[4][N], rhs[4][N], tmp[3][N];
} Work;

/* lane j <- vehicle i: solve_one's set-up, scalar, word for word */
static void lane_init(Lanes *st, int j, int i, const double *P, const double *W0, const double *lim) {
    const double *p = P + (long)i * NP, *w0 = W0 + (long)i * NW, *li = lim + (long)i * LIM;
    const double vmin = li[0], vmax = li[1], dmax = li[2], amax = li[3];
    Data d;
    double V[N], b[N], sg[N], ep[N], g[R][N], flmax = 0.0, tmax = 0.0;
    int k, r;
    load(&d, p, vmin, vmax, dmax, amax);
    for (k = 0; k < N; k++) {
        const double *u = w0 + k * 6;
        V[k] = fmin(fmax(u[5], vmin), vmax);
        b[k] = fmax(u[1], 0.0) + 1e-2;
        sg[k] = fmax(u[2], 0.0) + 1e-2;
        ep[k] = fmax(u[3], 0.0) + 1e-2;
        if (fabs(d.fl[k]) > flmax) flmax = fabs(d.fl[k]);
        if (fabs(d.wtr[k] * 20.0) > tmax) tmax = fabs(d.wtr[k] * 20.0);
    }
    rows(&d, V, b, sg, ep, g);
#define PUT_S(f) st->d.f[j] = d.f;
#define PUT_A(f) for (k = 0; k < N; k++) st->d.f[k][j] = d.f[k];
    DATA_SCALARS(PUT_S) DATA_ARRAYS(PUT_A)
    for (k = 0; k < N; k++) { st->V[k][j] = V[k]; st->b[k][j] = b[k]; st->sg[k][j] = sg[k]; st->ep[k][j] = ep[k]; }
    for (r = 0; r < R; r++)
        for (k = 0; k < N; k++) {
            const double sv = fmax(-g[r][k], 1e-2);
            st->g[r][k][j] = g[r][k];
            st->s[r][k][j] = sv;
            st->lam[r][k][j] = fmin(1.0 / sv, 1e2);
        }
    st->gscale[j] = 1.0 + flmax + tmax;
    st->v0_last[j] = 0.0;
    st->veh[j] = i; st->it[j] = 0; st->iters[j] = 0;
}

/* lane j's vehicle is done: solve_one's output code */
static void lane_out(const Lanes *st, int j, int okv, double *W, int *ok, int *iters) {
    double P = 0.0;
    const double v0 = st->d.v0[j], dt = st->d.dt[j];
    double *w = W + (long)st->veh[j] * NW;
    int k;
    for (k = 0; k < N; k++) {
        const double vk = st->V[k][j], vp = k ? st->V[k - 1][j] : v0;
        P += dt * vk;
        w[k * 6 + 0] = (vk - vp) / dt;
        w[k * 6 + 1] = st->b[k][j]; w[k * 6 + 2] = st->sg[k][j]; w[k * 6 + 3] = st->ep[k][j];
        w[k * 6 + 4] = P; w[k * 6 + 5] = vk;
    }
    ok[st->veh[j]] = okv;
    iters[st->veh[j]] = st->iters[j];
}

static void rows_v(const DataV *d, const vd *V, const vd *b, const vd *sg, const vd *ep, vd g[R][N]) {
    const vd zero = bc(0.0);
    vd P = zero, Pprev;
    int k;
    for (k = 0; k < N; k++) {
        const vd vp = k ? V[k - 1] : d->v0, a = (V[k] - vp) / d->dt;
        const vd e = pk(V[k] > d->half, V[k] - d->half, zero);
        const vd D = e * e / (2.0 * d->dec);
        Pprev = P;
        P += d->dt * V[k];
        g[TR][k] = -(b[k] + a + d->cr + d->cd * d->vb[k] * (2.0 * V[k] - d->vb[k]));
        g[WHI][k] = V[k] - sg[k] - d->vhi[k];
        g[WLO][k] = d->vlo[k] - V[k] - sg[k];
        g[BR][k] = d->tau * V[k] + D + Pprev + d->cbr[k];
        g[GAP][k] = d->thw * V[k] + P + d->cgap[k];
        g[CL][k] = d->thw * V[k] + P - ep[k] + d->ccl[k];
        g[ST][k] = P + d->env[k] * D - d->ub[k];
        g[AMAX][k] = a - d->amax;
        g[AMIN][k] = -d->dmax - a;
        g[VMAX][k] = V[k] - d->vmax;
        g[VMIN][k] = d->vmin - V[k];
        g[RB][k] = -b[k]; g[RS][k] = -sg[k]; g[RE][k] = -ep[k];
    }
}

static void alphas_v(const DataV *d, const vd *V, vd *tr, vd *brk, vd *stp) {
    int k;
    for (k = 0; k < N; k++) {
        const vd dD = pk(V[k] > d->half, V[k] - d->half, bc(0.0)) / d->dec;
        tr[k] = -(1.0 / d->dt + 2.0 * d->cd * d->vb[k]);
        brk[k] = d->tau + dD;
        stp[k] = d->env[k] * dD;
    }
}

static void jt_v(const DataV *d, const vd *tr, const vd *brk, const vd *stp, vd y[R][N], vd *gv, vd *gb, vd *gs,
                 vd *ge) {
    vd cum = bc(0.0), cumb = bc(0.0), prev_next = bc(0.0);
    int k;
    for (k = N - 1; k >= 0; k--) {
        const vd loc = tr[k] * y[TR][k] + y[WHI][k] - y[WLO][k] + brk[k] * y[BR][k]
                       + d->thw * (y[GAP][k] + y[CL][k]) + stp[k] * y[ST][k]
                       + (y[AMAX][k] - y[AMIN][k]) / d->dt + y[VMAX][k] - y[VMIN][k];
        cum += y[GAP][k] + y[CL][k] + y[ST][k];
        gv[k] = loc + prev_next + d->dt * cum + d->dt * cumb;
        cumb += y[BR][k];
        prev_next = y[TR][k] / d->dt - (y[AMAX][k] - y[AMIN][k]) / d->dt;
        gb[k] = -(y[TR][k] + y[RB][k]);
        gs[k] = -(y[WHI][k] + y[WLO][k] + y[RS][k]);
        ge[k] = -(y[CL][k] + y[RE][k]);
    }
}

static void jv_v(const DataV *d, const vd *tr, const vd *brk, const vd *stp, const vd *dV, const vd *db,
                 const vd *dsg, const vd *dep, vd out[R][N]) {
    vd cP = bc(0.0), cPprev;
    int k;
    for (k = 0; k < N; k++) {
        const vd dprev = k ? dV[k - 1] : bc(0.0), da = (dV[k] - dprev) / d->dt;
        cPprev = cP;
        cP += d->dt * dV[k];
        out[TR][k] = tr[k] * dV[k] + dprev / d->dt - db[k];
        out[WHI][k] = dV[k] - dsg[k];
        out[WLO][k] = -dV[k] - dsg[k];
        out[BR][k] = brk[k] * dV[k] + cPprev;
        out[GAP][k] = d->thw * dV[k] + cP;
        out[CL][k] = d->thw * dV[k] + cP - dep[k];
        out[ST][k] = stp[k] * dV[k] + cP;
        out[AMAX][k] = da;
        out[AMIN][k] = -da;
        out[VMAX][k] = dV[k];
        out[VMIN][k] = -dV[k];
        out[RB][k] = -db[k]; out[RS][k] = -dsg[k]; out[RE][k] = -dep[k];
    }
}

static void grad_v(const DataV *d, const vd *V, const vd *b, const vd *sg, const vd *ep, vd *gv, vd *gb, vd *gs,
                   vd *ge) {
    vd ga[N + 1];
    int k;
    for (k = 0; k < N; k++) {
        const vd vp = k ? V[k - 1] : d->v0;
        ga[k] = d->fl[k] + 2.0 * d->weff * (V[k] - vp) / d->dt;
    }
    ga[N] = bc(0.0);
    for (k = 0; k < N; k++) {
        gv[k] = (ga[k] - ga[k + 1]) / d->dt + 2.0 * d->fl[k] * d->cd * V[k] + 2.0 * d->wtr[k] * (V[k] - d->vref[k]);
        gb[k] = d->fl[k] * d->bl + 2.0 * d->wreg * b[k];
        gs[k] = d->w1 + 2.0 * d->w2 * sg[k];
        ge[k] = 2.0 * d->wsp * ep[k];
    }
}

static void matrix_v(const DataV *d, const vd *V, const vd *tr, const vd *brk, const vd *stp, vd sig[R][N],
                     vd lam[R][N], vd M[N][N], vd *hb, vd *hs, vd *he) {
    vd diag[N], off[N], qin[N], qst[N], r[N + 1], wa[N], wt[N];
    const vd zero = bc(0.0), dt = d->dt, beta = 1.0 / dt;
    vd cum = zero;
    int i, j, k;
    for (k = 0; k < N; k++) {
        vd wg;
        hb[k] = 2.0 * d->wreg + sig[TR][k] + sig[RB][k];
        hs[k] = 2.0 * d->w2 + sig[WHI][k] + sig[WLO][k] + sig[RS][k];
        he[k] = 2.0 * d->wsp + sig[CL][k] + sig[RE][k];
        wt[k] = sig[TR][k] - sig[TR][k] * sig[TR][k] / hb[k];
        wa[k] = sig[AMAX][k] + sig[AMIN][k] + 2.0 * d->weff;
        wg = sig[GAP][k] + sig[CL][k] - sig[CL][k] * sig[CL][k] / he[k];
        diag[k] = sig[WHI][k] + sig[WLO][k] - (sig[WLO][k] - sig[WHI][k]) * (sig[WLO][k] - sig[WHI][k]) / hs[k]
                  + sig[VMAX][k] + sig[VMIN][k] + 2.0 * d->fl[k] * d->cd + 2.0 * d->wtr[k]
                  + pk(V[k] > d->half, (lam[BR][k] + lam[ST][k] * d->env[k]) / d->dec, zero)
                  + wt[k] * tr[k] * tr[k] + wa[k] * beta * beta
                  + wg * d->thw * d->thw + sig[ST][k] * stp[k] * stp[k] + sig[BR][k] * brk[k] * brk[k];
        off[k] = wt[k] * tr[k] * beta - wa[k] * beta * beta;
        qin[k] = wg * d->thw + sig[ST][k] * stp[k];
        qst[k] = sig[BR][k] * brk[k];
        r[k] = wg + sig[ST][k];
    }
    for (k = 0; k < N - 1; k++)
        diag[k] += wt[k + 1] * beta * beta + wa[k + 1] * beta * beta;
    {
        vd cb = zero;
        r[N] = zero;
        for (k = N - 1; k >= 0; k--) {
            cum += r[k];
            r[k] = cum + cb;
            cb += sig[BR][k];
        }
    }
    for (i = 0; i < N; i++) {
        for (j = 0; j <= i; j++) {
            vd m = dt * (qin[i] + (j < i ? qst[i] : zero)) + dt * dt * r[i];
            if (j == i) m += dt * qin[i] + diag[i];
            if (j == i - 1) m += off[i];
            M[j][i] = m;
        }
    }
}

/* cholesky of mpc_batch.c per lane; returns the lanes where it fails (a pivot not > 0) */
static vm cholesky_v(vd M[N][N]) {
    vm bad = (vm)bc(0.0);
    int i, j, k, l;
    for (k = 0; k < N; k++) {
        vd *lk = M[k];
        bad |= ~(lk[k] > bc(0.0));
        for (l = 0; l < LANES; l++) lk[k][l] = sqrt(lk[k][l]);
        for (i = k + 1; i < N; i++) lk[i] = lk[i] / lk[k];
        for (j = k + 1; j < N; j++) {
            vd *row = M[j];
            const vd ljk = lk[j];
            for (i = j; i < N; i++) row[i] -= lk[i] * ljk;
        }
    }
    return bad;
}

static void chol_solve_v(vd U[N][N], vd *x) {
    int i, k;
    for (k = 0; k < N; k++) {
        const vd *lk = U[k];
        const vd xk = x[k] / lk[k];
        x[k] = xk;
        for (i = k + 1; i < N; i++) x[i] -= lk[i] * xk;
    }
    for (i = N - 1; i >= 0; i--) {
        const vd *li = U[i];
        vd t = x[i];
        for (k = i + 1; k < N; k++) t -= li[k] * x[k];
        x[i] = t / li[i];
    }
}

/* max_step of mpc_batch.c per lane: the smallest -x/dx over dx < 0, at most cap (a NaN ratio never wins) */
static vd max_step_v(vd x[R][N], vd dx[R][N], double cap) {
    const vd zero = bc(0.0), one = bc(-1.0);
    vd acc = bc(cap);
    int r, k;
    for (r = 0; r < R; r++)
        for (k = 0; k < N; k++) {
            const vm neg = dx[r][k] < zero;
            const vd t = -x[r][k] / pk(neg, dx[r][k], one);
            acc = pk(neg & (t < acc), t, acc);
        }
    return acc;
}

/* lane j takes the next vehicle (from *next when shared by threads, else from *mine): 1, or 0 when none is
 * left (then the lane is dead: it restarts its last vehicle, whose results are thrown away) */
static int lane_next(Lanes *st, int j, int K, int *next, int *mine, int *done, const double *P, const double *W0,
                     const double *lim) {
    const int i = next ? __atomic_fetch_add(next, 1, __ATOMIC_RELAXED) : (*mine)++;
    if (i >= K) {
        st->live[j] = 0;
        return 0;
    }
    lane_init(st, j, i, P, W0, lim);
    st->live[j] = 1;
    (*done)++;
    return 1;
}

/* solve_one's iteration for all lanes, lane by lane the same doubles; returns the vehicles this call solved */
static int solve_lanes(int K, const double *P, const double *W0, double *W, int *ok, int *iters, const double *lim,
                       double tol, int max_iter, double settle, int *next) {
    Work *w = 0;
    const double m = (double)(R * N);
    int mine = 0, done = 0, first = -1, j, k, r, pass;
    if (posix_memalign((void **)&w, 64, sizeof *w)) {   /* ~160 kB, off the (thread's) stack; else one by one */
        int i;
        while ((i = next ? __atomic_fetch_add(next, 1, __ATOMIC_RELAXED) : mine++) < K) {
            ok[i] = solve_one(P + (long)i * NP, W0 + (long)i * NW, W + (long)i * NW, lim + (long)i * LIM, tol,
                              max_iter, settle, iters + i);
            done++;
        }
        return done;
    }
    Lanes *const stp_ = &w->st;
#define st (*stp_)
    vd *const tr = w->tr, *const brk = w->brk, *const stp = w->stp, *const hb = w->hb, *const hs = w->hs;
    vd *const he = w->he, *const dV = w->dV, *const db = w->db, *const dsg = w->dsg, *const dep = w->dep;
    vd (*const sig)[N] = w->sig, (*const rp)[N] = w->rp, (*const rc)[N] = w->rc, (*const psi)[N] = w->psi;
    vd (*const y)[N] = w->y, (*const jd)[N] = w->jd, (*const ds)[N] = w->ds, (*const dl)[N] = w->dl;
    vd (*const dsa)[N] = w->dsa, (*const dla)[N] = w->dla, (*const rcs)[N] = w->rcs, (*const M)[N] = w->M;
    vd (*const rd)[N] = w->rd, (*const jp)[N] = w->jp, (*const rhs)[N] = w->rhs, (*const tmp)[N] = w->tmp;
    for (j = 0; j < LANES; j++)
        if (lane_next(&st, j, K, next, &mine, &done, P, W0, lim) && first < 0) first = st.veh[j];
    if (first < 0) {                                  /* nothing left to solve */
        free(w);
        return 0;
    }
    for (j = 0; j < LANES; j++)
        if (!st.live[j]) lane_init(&st, j, first, P, W0, lim);     /* a dead lane from the start */
    memset(w->y, 0, sizeof w->y);
    for (;;) {
        vd err_d = bc(0.0), err_p = bc(0.0), mu = bc(0.0), a_p, a_d, mu_aff, sigma;
        vm bad;
        int refilled = 0, alive = 0;
        alphas_v(&st.d, st.V, tr, brk, stp);
        grad_v(&st.d, st.V, st.b, st.sg, st.ep, rd[0], rd[1], rd[2], rd[3]);
        jt_v(&st.d, tr, brk, stp, st.lam, jp[0], jp[1], jp[2], jp[3]);
        for (r = 0; r < 4; r++)
            for (k = 0; k < N; k++) {
                rd[r][k] += jp[r][k];
                err_d = pk(vabs(rd[r][k]) > err_d, vabs(rd[r][k]), err_d);
            }
        err_d /= st.gscale;
        for (r = 0; r < R; r++)
            for (k = 0; k < N; k++) {
                rp[r][k] = st.g[r][k] + st.s[r][k];
                err_p = pk(vabs(rp[r][k]) > err_p, vabs(rp[r][k]), err_p);
                mu += st.s[r][k] * st.lam[r][k];
            }
        mu /= m;
        for (j = 0; j < LANES; j++) {
            int fin = -1;
            if (!isfinite(err_d[j]) || !isfinite(err_p[j])) fin = 0;
            else if (err_d[j] < tol && err_p[j] < tol && mu[j] < tol * 1e-2) fin = 1;
            else if (settle > 0.0 && st.it[j] > 0 && err_p[j] < tol && mu[j] < settle
                     && fabs(st.V[0][j] - st.v0_last[j]) < settle) fin = 1;
            else if (st.it[j] == max_iter) fin = 0;
            if (fin < 0) continue;
            if (!st.live[j]) {                        /* a dead lane: restart it, nothing to wait for */
                lane_init(&st, j, st.veh[j], P, W0, lim);
                continue;
            }
            lane_out(&st, j, fin, W, ok, iters);
            if (lane_next(&st, j, K, next, &mine, &done, P, W0, lim)) refilled = 1;
            else lane_init(&st, j, st.veh[j], P, W0, lim);
        }
        for (j = 0; j < LANES; j++) alive += st.live[j];
        if (!alive) break;
        if (refilled) continue;                       /* the new lanes' residuals (the others' are the same) */
        for (j = 0; j < LANES; j++) { st.v0_last[j] = st.V[0][j]; st.iters[j]++; }
        for (r = 0; r < R; r++)
            for (k = 0; k < N; k++) sig[r][k] = st.lam[r][k] / st.s[r][k];
        matrix_v(&st.d, st.V, tr, brk, stp, sig, st.lam, M, hb, hs, he);
        bad = cholesky_v(M);
        a_p = a_d = bc(1.0);
        for (pass = 0; pass < 2; pass++) {
            if (pass == 0) {
                for (r = 0; r < R; r++)
                    for (k = 0; k < N; k++) rc[r][k] = st.s[r][k] * st.lam[r][k];
            } else {
                mu_aff = bc(0.0);
                for (r = 0; r < R; r++)
                    for (k = 0; k < N; k++)
                        mu_aff += (st.s[r][k] + a_p * dsa[r][k]) * (st.lam[r][k] + a_d * dla[r][k]);
                mu_aff /= m;
                for (j = 0; j < LANES; j++) {
                    double sj = mu[j] > 0.0 ? fmin(fmax(mu_aff[j] / mu[j], 0.0), 1.0) : 0.0;
                    sigma[j] = sj * sj * sj;
                }
                for (r = 0; r < R; r++)
                    for (k = 0; k < N; k++)
                        rc[r][k] = st.s[r][k] * st.lam[r][k] + dsa[r][k] * dla[r][k] - sigma * mu;
            }
            for (r = 0; r < R; r++)
                for (k = 0; k < N; k++) {
                    rcs[r][k] = rc[r][k] / st.s[r][k];
                    psi[r][k] = sig[r][k] * rp[r][k] - rcs[r][k];
                }
            jt_v(&st.d, tr, brk, stp, psi, jp[0], jp[1], jp[2], jp[3]);
            for (r = 0; r < 4; r++)
                for (k = 0; k < N; k++) rhs[r][k] = -(rd[r][k] + jp[r][k]);
            for (k = 0; k < N; k++) {
                y[TR][k] = -sig[TR][k] * rhs[1][k] / hb[k];
                y[WHI][k] = -sig[WHI][k] * rhs[2][k] / hs[k];
                y[WLO][k] = -sig[WLO][k] * rhs[2][k] / hs[k];
                y[CL][k] = -sig[CL][k] * rhs[3][k] / he[k];
            }
            jt_v(&st.d, tr, brk, stp, y, dV, tmp[0], tmp[1], tmp[2]);
            for (k = 0; k < N; k++) dV[k] = rhs[0][k] - dV[k];
            chol_solve_v(M, dV);
            memset(db, 0, sizeof w->db); memset(dsg, 0, sizeof w->dsg); memset(dep, 0, sizeof w->dep);
            jv_v(&st.d, tr, brk, stp, dV, db, dsg, dep, jd);
            for (k = 0; k < N; k++) {
                db[k] = (rhs[1][k] + sig[TR][k] * jd[TR][k]) / hb[k];
                dsg[k] = (rhs[2][k] + sig[WHI][k] * jd[WHI][k] + sig[WLO][k] * jd[WLO][k]) / hs[k];
                dep[k] = (rhs[3][k] + sig[CL][k] * jd[CL][k]) / he[k];
            }
            jv_v(&st.d, tr, brk, stp, dV, db, dsg, dep, jd);
            {
                vd (*DS)[N] = pass == 0 ? dsa : ds, (*DL)[N] = pass == 0 ? dla : dl;
                for (r = 0; r < R; r++)
                    for (k = 0; k < N; k++) {
                        DS[r][k] = -rp[r][k] - jd[r][k];
                        DL[r][k] = sig[r][k] * (jd[r][k] + rp[r][k]) - rcs[r][k];
                    }
            }
            if (pass == 0) {
                a_p = max_step_v(st.s, dsa, 1.0);
                a_d = max_step_v(st.lam, dla, 1.0);
            }
        }
        {
            const vd sp = max_step_v(st.s, ds, 1.0 / 0.995), sd = max_step_v(st.lam, dl, 1.0 / 0.995);
            for (j = 0; j < LANES; j++) {
                a_p[j] = fmin(1.0, 0.995 * sp[j]);
                a_d[j] = fmin(1.0, 0.995 * sd[j]);
            }
        }
        for (j = 0; j < LANES; j++)                   /* a failed Cholesky: the vehicle ends before this step */
            if (bad[j] && st.live[j]) lane_out(&st, j, 0, W, ok, iters);
        for (k = 0; k < N; k++) {
            st.V[k] += a_p * dV[k]; st.b[k] += a_p * db[k]; st.sg[k] += a_p * dsg[k]; st.ep[k] += a_p * dep[k];
        }
        for (r = 0; r < R; r++)
            for (k = 0; k < N; k++) { st.s[r][k] += a_p * ds[r][k]; st.lam[r][k] += a_d * dl[r][k]; }
        rows_v(&st.d, st.V, st.b, st.sg, st.ep, st.g);
        for (j = 0; j < LANES; j++) {
            st.it[j]++;
            if (bad[j] && !(st.live[j] && lane_next(&st, j, K, next, &mine, &done, P, W0, lim)))
                lane_init(&st, j, st.veh[j], P, W0, lim);
        }
    }
#undef st
    free(w);
    return done;
}

void mpc_batch_solve_lanes(int K, const double *P, const double *W0, double *W, int *ok, int *iters,
                           const double *lim, double tol, int max_iter, double settle) {
    solve_lanes(K, P, W0, W, ok, iters, lim, tol, max_iter, settle, 0);
}

int mpc_batch_solve_lanes_shared(int K, const double *P, const double *W0, double *W, int *ok, int *iters,
                                 const double *lim, double tol, int max_iter, double settle, int *next) {
    return solve_lanes(K, P, W0, W, ok, iters, lim, tol, max_iter, settle, next);
}
