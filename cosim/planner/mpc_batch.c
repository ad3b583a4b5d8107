/* Eq. 7 for K vehicles in one call: the primal-dual interior-point method of cosim/planner/mpc_batch.py
 * (same rows, same elimination, same Mehrotra steps), one vehicle after another in C. The Python module
 * prepends the layout's #defines (horizon N, parameter offsets) and compiles this file once per machine.
 * Each vehicle brings its own limits (v_min, v_max [m/s], max decel, max accel [m/s^2]: LIM doubles per
 * vehicle), so vehicles on lanes of any speed limit share one call; each vehicle's iterations, stopping
 * test and result depend on its own data only. */
#include <math.h>
#include <string.h>

#define R 14
#define LIM 4     /* per-vehicle limits: v_min, v_max, max decel, max accel */
enum { TR, WHI, WLO, BR, GAP, CL, ST, AMAX, AMIN, VMAX, VMIN, RB, RS, RE };

typedef struct {
    double v0, dt, dec, mg, thw, len, tau, cd, cr, bl, wf, wsp, weff, w1, w2, buf, wreg, half;
    double wtr[N], vb[N], fl[N], cbr[N], cgap[N], ccl[N], ub[N], env[N], vlo[N], vhi[N], vref[N];
    double vmin, vmax, dmax, amax;
} Data;

static void load(Data *d, const double *p, double vmin, double vmax, double dmax, double amax) {
    int k;
    d->v0 = p[I_V0]; d->dt = p[I_DT]; d->dec = p[I_DECEL]; d->mg = p[I_MIN_GAP]; d->thw = p[I_T_HW];
    d->len = p[I_LENGTH]; d->tau = p[I_TAU]; d->cd = p[I_C_DRAG]; d->cr = p[I_C_ROLL]; d->bl = p[I_BRAKE_LOSS];
    d->wf = p[I_W_FUEL]; d->wsp = p[I_W_SPACE]; d->weff = p[I_W_EFFORT]; d->w1 = p[I_W_SLACK1];
    d->w2 = p[I_W_SLACK2]; d->buf = p[I_BUFFER]; d->wreg = p[I_W_REG];
    d->half = 0.5 * d->dec * d->dt;
    d->vmin = vmin; d->vmax = vmax; d->dmax = dmax; d->amax = amax;
    for (k = 0; k < N; k++) {
        const double ls0 = p[I_LEADER_S + k], ls1 = p[I_LEADER_S + k + 1];
        d->wtr[k] = k == N - 1 ? p[I_W_TRACK_END] : p[I_W_TRACK];
        d->vb[k] = p[I_V_BAR + k];
        d->fl[k] = d->wf * d->vb[k] * d->dt;
        d->cbr[k] = -(ls0 - d->len) + d->mg - p[I_LEADER_BRAKE + k];
        d->cgap[k] = d->mg - (ls1 - d->len) - p[I_GAP_RELIEF + k];
        d->ccl[k] = d->mg + d->buf - (ls1 - d->len);
        d->ub[k] = p[I_STOP_UB + k]; d->env[k] = p[I_STOP_ENV + k];
        d->vlo[k] = p[I_V_LO + k]; d->vhi[k] = p[I_V_HI + k]; d->vref[k] = p[I_V_REF + k];
    }
}

static void rows(const Data *d, const double *V, const double *b, const double *sg, const double *ep,
                 double g[R][N]) {
    double P = 0.0, Pprev;
    int k;
    for (k = 0; k < N; k++) {
        const double vp = k ? V[k - 1] : d->v0, a = (V[k] - vp) / d->dt;
        const double e = V[k] > d->half ? V[k] - d->half : 0.0;   /* mpc_problem.stop_distance */
        const double D = e * e / (2.0 * d->dec);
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

/* coefficients of V_k in the rows whose V-coefficient varies (tract, braking condition, stop line) */
static void alphas(const Data *d, const double *V, double *tr, double *brk, double *stp) {
    int k;
    for (k = 0; k < N; k++) {
        const double dD = (V[k] > d->half ? V[k] - d->half : 0.0) / d->dec;
        tr[k] = -(1.0 / d->dt + 2.0 * d->cd * d->vb[k]);
        brk[k] = d->tau + dD;
        stp[k] = d->env[k] * dD;
    }
}

/* J^T y: V part gv, auxiliaries gb, gs, ge */
static void jt(const Data *d, const double *tr, const double *brk, const double *stp, double y[R][N],
               double *gv, double *gb, double *gs, double *ge) {
    double cum = 0.0, cumb = 0.0, prev_next = 0.0;
    int k;
    for (k = N - 1; k >= 0; k--) {
        const double loc = tr[k] * y[TR][k] + y[WHI][k] - y[WLO][k] + brk[k] * y[BR][k]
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

/* J dz (V part, then the auxiliaries' -1 entries) */
static void jv(const Data *d, const double *tr, const double *brk, const double *stp, const double *dV,
               const double *db, const double *dsg, const double *dep, double out[R][N]) {
    double cP = 0.0, cPprev;
    int k;
    for (k = 0; k < N; k++) {
        const double dprev = k ? dV[k - 1] : 0.0, da = (dV[k] - dprev) / d->dt;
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

static void grad(const Data *d, const double *V, const double *b, const double *sg, const double *ep,
                 double *gv, double *gb, double *gs, double *ge) {
    double ga[N + 1];
    int k;
    for (k = 0; k < N; k++) {
        const double vp = k ? V[k - 1] : d->v0;
        ga[k] = d->fl[k] + 2.0 * d->weff * (V[k] - vp) / d->dt;
    }
    ga[N] = 0.0;
    for (k = 0; k < N; k++) {
        gv[k] = (ga[k] - ga[k + 1]) / d->dt + 2.0 * d->fl[k] * d->cd * V[k] + 2.0 * d->wtr[k] * (V[k] - d->vref[k]);
        gb[k] = d->fl[k] * d->bl + 2.0 * d->wreg * b[k];
        gs[k] = d->w1 + 2.0 * d->w2 * sg[k];
        ge[k] = 2.0 * d->wsp * ep[k];
    }
}

/* reduced Newton matrix in V (N x N, full storage) and the auxiliaries' diagonal Hessians */
static void matrix(const Data *d, const double *V, const double *tr, const double *brk, const double *stp,
                   double sig[R][N], double lam[R][N], double M[N][N], double *hb, double *hs, double *he) {
    double diag[N], off[N], qin[N], qst[N], r[N + 1], wa[N], wt[N];
    double cum = 0.0;
    const double dt = d->dt, beta = 1.0 / dt;
    int i, j, k;
    for (k = 0; k < N; k++) {
        double wg;
        hb[k] = 2.0 * d->wreg + sig[TR][k] + sig[RB][k];
        hs[k] = 2.0 * d->w2 + sig[WHI][k] + sig[WLO][k] + sig[RS][k];
        he[k] = 2.0 * d->wsp + sig[CL][k] + sig[RE][k];
        wt[k] = sig[TR][k] - sig[TR][k] * sig[TR][k] / hb[k];
        wa[k] = sig[AMAX][k] + sig[AMIN][k] + 2.0 * d->weff;
        wg = sig[GAP][k] + sig[CL][k] - sig[CL][k] * sig[CL][k] / he[k];
        diag[k] = sig[WHI][k] + sig[WLO][k] - (sig[WLO][k] - sig[WHI][k]) * (sig[WLO][k] - sig[WHI][k]) / hs[k]
                  + sig[VMAX][k] + sig[VMIN][k] + 2.0 * d->fl[k] * d->cd + 2.0 * d->wtr[k]
                  + (V[k] > d->half ? (lam[BR][k] + lam[ST][k] * d->env[k]) / d->dec : 0.0)
                  + wt[k] * tr[k] * tr[k] + wa[k] * beta * beta
                  + wg * d->thw * d->thw + sig[ST][k] * stp[k] * stp[k] + sig[BR][k] * brk[k] * brk[k];
        off[k] = wt[k] * tr[k] * beta - wa[k] * beta * beta;
        qin[k] = wg * d->thw + sig[ST][k] * stp[k];
        qst[k] = sig[BR][k] * brk[k];
        r[k] = wg + sig[ST][k];           /* weight of the P_k rows, summed in reverse below */
    }
    for (k = 0; k < N - 1; k++)
        diag[k] += wt[k + 1] * beta * beta + wa[k + 1] * beta * beta;
    /* r_m = sum_{k>=m} (w_gap + w_stop)_k + sum_{k>=m+1} w_brake_k */
    {
        double cb = 0.0;
        r[N] = 0.0;
        for (k = N - 1; k >= 0; k--) {
            cum += r[k];
            r[k] = cum + cb;
            cb += sig[BR][k];
        }
    }
    for (i = 0; i < N; i++) {
        for (j = 0; j <= i; j++) {
            double m = dt * (qin[i] + (j < i ? qst[i] : 0.0)) + dt * dt * r[i];
            if (j == i) m += dt * qin[i] + diag[i];
            if (j == i - 1) m += off[i];
#ifdef MPC_ROWWISE
            M[i][j] = m;
#endif
            M[j][i] = m;                  /* the upper triangle: all the Cholesky below reads */
        }
    }
}

#ifdef MPC_ROWWISE
/* the row-wise loops before issue 29 item 2 (the reference of tests/test_batch_speedups.py) */
static int cholesky(double M[N][N]) {
    int i, j, k;
    for (j = 0; j < N; j++) {
        double s = M[j][j];
        for (k = 0; k < j; k++) s -= M[j][k] * M[j][k];
        if (!(s > 0.0)) return 0;
        M[j][j] = sqrt(s);
        for (i = j + 1; i < N; i++) {
            double t = M[i][j];
            for (k = 0; k < j; k++) t -= M[i][k] * M[j][k];
            M[i][j] = t / M[j][j];
        }
    }
    return 1;
}

static void chol_solve(double L[N][N], double *x) {
    int i, k;
    for (i = 0; i < N; i++) {
        double t = x[i];
        for (k = 0; k < i; k++) t -= L[i][k] * x[k];
        x[i] = t / L[i][i];
    }
    for (i = N - 1; i >= 0; i--) {
        double t = x[i];
        for (k = i + 1; k < N; k++) t -= L[k][i] * x[k];
        x[i] = t / L[i][i];
    }
}

static double max_step(double x[R][N], double dx[R][N], double cap) {
    double a = cap;
    int r, k;
    for (r = 0; r < R; r++)
        for (k = 0; k < N; k++)
            if (dx[r][k] < 0.0 && -x[r][k] / dx[r][k] < a) a = -x[r][k] / dx[r][k];
    return a;
}

#else
/* Cholesky of the symmetric M from its upper triangle, L^T written over it (row k of the upper triangle
 * holds column k of L, contiguous), right-looking: column k is finished, then subtracted from every entry
 * to its lower right at once (independent updates along rows, which vectorise). Each entry still takes
 * the same operations in the same order as the textbook left-looking form (t = M_ij - sum_{k<j} L_ik L_jk,
 * k ascending; L_ij = t / L_jj), so the doubles are those of the row-wise loops it replaced. */
static int cholesky(double M[N][N]) {
    int i, j, k;
    for (k = 0; k < N; k++) {
        double *lk = M[k];
        if (!(lk[k] > 0.0)) return 0;
        lk[k] = sqrt(lk[k]);
        for (i = k + 1; i < N; i++) lk[i] = lk[i] / lk[k];
        for (j = k + 1; j < N; j++) {
            double *row = M[j];
            const double ljk = lk[j];
            for (i = j; i < N; i++) row[i] -= lk[i] * ljk;
        }
    }
    return 1;
}

/* L L^T x = b in place, with L^T in the upper triangle of U (cholesky above). The forward sweep subtracts
 * column by column (x_i's terms still in ascending k, then its division), the backward one row by row,
 * as before. */
static void chol_solve(double U[N][N], double *x) {
    int i, k;
    for (k = 0; k < N; k++) {
        const double *lk = U[k];
        const double xk = x[k] / lk[k];
        x[k] = xk;
        for (i = k + 1; i < N; i++) x[i] -= lk[i] * xk;
    }
    for (i = N - 1; i >= 0; i--) {
        const double *li = U[i];
        double t = x[i];
        for (k = i + 1; k < N; k++) t -= li[k] * x[k];
        x[i] = t / li[i];
    }
}

typedef double v4d __attribute__((vector_size(32)));
typedef long long v4i __attribute__((vector_size(32)));

static inline v4d pick(v4i m, v4d a, v4d b) { return (v4d)(((v4i)a & m) | ((v4i)b & ~m)); }

/* The longest step a <= cap with x + a dx >= 0: the smallest -x/dx over dx < 0 (a NaN ratio never
 * wins), four lanes at a time without branches. A minimum is the same double in any order, so this
 * is the value of the element-by-element loop. */
static double max_step(double x[R][N], double dx[R][N], double cap) {
    const double *xs = &x[0][0], *ds = &dx[0][0];
    const v4d zero = {0.0, 0.0, 0.0, 0.0}, one = {-1.0, -1.0, -1.0, -1.0};
    v4d acc = {cap, cap, cap, cap};
    double a;
    int i, l;
    for (i = 0; i + 4 <= R * N; i += 4) {
        v4d xv, dv, t;
        v4i neg;
        memcpy(&xv, xs + i, sizeof xv);
        memcpy(&dv, ds + i, sizeof dv);
        neg = dv < zero;
        t = -xv / pick(neg, dv, one);
        acc = pick(neg & (t < acc), t, acc);
    }
    a = acc[0];
    for (l = 1; l < 4; l++)
        if (acc[l] < a) a = acc[l];
    for (; i < R * N; i++)
        if (ds[i] < 0.0 && -xs[i] / ds[i] < a) a = -xs[i] / ds[i];
    return a;
}
#endif

/* settle > 0 (issue 29 item 2, an option, off at 0): stop as converged once the iterate is feasible to tol
 * and its first-stage speed V_0 moved less than settle [m/s] in the last iteration (the commanded speed has
 * settled; the rest of the plan and the multipliers may still move). */
static int solve_one(const double *p, const double *w0, double *w, const double *lim, double tol, int max_iter,
                     double settle, int *iters) {
    const double vmin = lim[0], vmax = lim[1], dmax = lim[2], amax = lim[3];
    Data d;
    double V[N], b[N], sg[N], ep[N], tr[N], brk[N], stp[N];
    double g[R][N], s[R][N], lam[R][N], sig[R][N], rp[R][N], rc[R][N], psi[R][N], y[R][N], jd[R][N];
    double ds[R][N], dl[R][N], dsa[R][N], dla[R][N], rcs[R][N], M[N][N];
    double rd[4][N], jp[4][N], rhs[4][N], hb[N], hs[N], he[N], dV[N], db[N], dsg[N], dep[N], tmp[3][N];
    double gscale = 1.0, flmax = 0.0, tmax = 0.0;
    const double m = (double)(R * N);
    double v0_last = 0.0;
    int it, k, r, ok = 0;
    load(&d, p, vmin, vmax, dmax, amax);
    memset(y, 0, sizeof y);           /* only its TR, WHI, WLO and CL rows are ever written (below) */
    for (k = 0; k < N; k++) {
        const double *u = w0 + k * 6;
        V[k] = fmin(fmax(u[5], vmin), vmax);
        b[k] = fmax(u[1], 0.0) + 1e-2;
        sg[k] = fmax(u[2], 0.0) + 1e-2;
        ep[k] = fmax(u[3], 0.0) + 1e-2;
        if (fabs(d.fl[k]) > flmax) flmax = fabs(d.fl[k]);
        if (fabs(d.wtr[k] * 20.0) > tmax) tmax = fabs(d.wtr[k] * 20.0);
    }
    gscale = 1.0 + flmax + tmax;
    rows(&d, V, b, sg, ep, g);
    for (r = 0; r < R; r++)
        for (k = 0; k < N; k++) {
            s[r][k] = fmax(-g[r][k], 1e-2);
            lam[r][k] = fmin(1.0 / s[r][k], 1e2);
        }
    *iters = 0;
    for (it = 0; it <= max_iter; it++) {
        double err_d = 0.0, err_p = 0.0, mu = 0.0, a_p, a_d, mu_aff, sigma;
        int pass;
        alphas(&d, V, tr, brk, stp);
        grad(&d, V, b, sg, ep, rd[0], rd[1], rd[2], rd[3]);
        jt(&d, tr, brk, stp, lam, jp[0], jp[1], jp[2], jp[3]);
        for (r = 0; r < 4; r++)
            for (k = 0; k < N; k++) {
                rd[r][k] += jp[r][k];
                if (fabs(rd[r][k]) > err_d) err_d = fabs(rd[r][k]);
            }
        err_d /= gscale;
        for (r = 0; r < R; r++)
            for (k = 0; k < N; k++) {
                rp[r][k] = g[r][k] + s[r][k];
                if (fabs(rp[r][k]) > err_p) err_p = fabs(rp[r][k]);
                mu += s[r][k] * lam[r][k];
            }
        mu /= m;
        if (!isfinite(err_d) || !isfinite(err_p)) break;
        if (err_d < tol && err_p < tol && mu < tol * 1e-2) { ok = 1; break; }
        if (settle > 0.0 && it > 0 && err_p < tol && mu < settle && fabs(V[0] - v0_last) < settle) {
            ok = 1;
            break;
        }
        if (it == max_iter) break;
        v0_last = V[0];
        (*iters)++;
        for (r = 0; r < R; r++)
            for (k = 0; k < N; k++) sig[r][k] = lam[r][k] / s[r][k];
        matrix(&d, V, tr, brk, stp, sig, lam, M, hb, hs, he);
        if (!cholesky(M)) break;
        a_p = a_d = 1.0;
        for (pass = 0; pass < 2; pass++) {
            if (pass == 0) {
                for (r = 0; r < R; r++)
                    for (k = 0; k < N; k++) rc[r][k] = s[r][k] * lam[r][k];
            } else {
                mu_aff = 0.0;
                for (r = 0; r < R; r++)
                    for (k = 0; k < N; k++)
                        mu_aff += (s[r][k] + a_p * dsa[r][k]) * (lam[r][k] + a_d * dla[r][k]);
                mu_aff /= m;
                sigma = mu > 0.0 ? fmin(fmax(mu_aff / mu, 0.0), 1.0) : 0.0;
                sigma = sigma * sigma * sigma;
                for (r = 0; r < R; r++)
                    for (k = 0; k < N; k++) rc[r][k] = s[r][k] * lam[r][k] + dsa[r][k] * dla[r][k] - sigma * mu;
            }
            for (r = 0; r < R; r++)
                for (k = 0; k < N; k++) {
                    rcs[r][k] = rc[r][k] / s[r][k];
                    psi[r][k] = sig[r][k] * rp[r][k] - rcs[r][k];
                }
            jt(&d, tr, brk, stp, psi, jp[0], jp[1], jp[2], jp[3]);
            for (r = 0; r < 4; r++)
                for (k = 0; k < N; k++) rhs[r][k] = -(rd[r][k] + jp[r][k]);
            for (k = 0; k < N; k++) {
                y[TR][k] = -sig[TR][k] * rhs[1][k] / hb[k];
                y[WHI][k] = -sig[WHI][k] * rhs[2][k] / hs[k];
                y[WLO][k] = -sig[WLO][k] * rhs[2][k] / hs[k];
                y[CL][k] = -sig[CL][k] * rhs[3][k] / he[k];
            }
            jt(&d, tr, brk, stp, y, dV, tmp[0], tmp[1], tmp[2]);
            for (k = 0; k < N; k++) dV[k] = rhs[0][k] - dV[k];
            chol_solve(M, dV);
            memset(db, 0, sizeof db); memset(dsg, 0, sizeof dsg); memset(dep, 0, sizeof dep);
            jv(&d, tr, brk, stp, dV, db, dsg, dep, jd);
            for (k = 0; k < N; k++) {
                db[k] = (rhs[1][k] + sig[TR][k] * jd[TR][k]) / hb[k];
                dsg[k] = (rhs[2][k] + sig[WHI][k] * jd[WHI][k] + sig[WLO][k] * jd[WLO][k]) / hs[k];
                dep[k] = (rhs[3][k] + sig[CL][k] * jd[CL][k]) / he[k];
            }
            jv(&d, tr, brk, stp, dV, db, dsg, dep, jd);
            {                             /* the predictor's step into dsa, dla; the corrector's into ds, dl */
                double (*DS)[N] = pass == 0 ? dsa : ds, (*DL)[N] = pass == 0 ? dla : dl;
                for (r = 0; r < R; r++)
                    for (k = 0; k < N; k++) {
                        DS[r][k] = -rp[r][k] - jd[r][k];
#ifdef MPC_ROWWISE
                        DL[r][k] = sig[r][k] * (jd[r][k] + rp[r][k]) - rc[r][k] / s[r][k];
#else
                        DL[r][k] = sig[r][k] * (jd[r][k] + rp[r][k]) - rcs[r][k];     /* rc / s of psi above */
#endif
                    }
            }
            if (pass == 0) {
                a_p = max_step(s, dsa, 1.0);
                a_d = max_step(lam, dla, 1.0);
            }
        }
        /* fraction to the boundary: 0.995 of the longest step, never above 1 */
        a_p = fmin(1.0, 0.995 * max_step(s, ds, 1.0 / 0.995));
        a_d = fmin(1.0, 0.995 * max_step(lam, dl, 1.0 / 0.995));
        for (k = 0; k < N; k++) {
            V[k] += a_p * dV[k]; b[k] += a_p * db[k]; sg[k] += a_p * dsg[k]; ep[k] += a_p * dep[k];
        }
        for (r = 0; r < R; r++)
            for (k = 0; k < N; k++) { s[r][k] += a_p * ds[r][k]; lam[r][k] += a_d * dl[r][k]; }
        rows(&d, V, b, sg, ep, g);
    }
    {
        double P = 0.0;
        for (k = 0; k < N; k++) {
            const double vp = k ? V[k - 1] : d.v0;
            P += d.dt * V[k];
            w[k * 6 + 0] = (V[k] - vp) / d.dt;
            w[k * 6 + 1] = b[k]; w[k * 6 + 2] = sg[k]; w[k * 6 + 3] = ep[k];
            w[k * 6 + 4] = P; w[k * 6 + 5] = V[k];
        }
    }
    return ok;
}

void mpc_batch_solve(int K, const double *P, const double *W0, double *W, int *ok, int *iters, const double *lim,
                     double tol, int max_iter, double settle) {
    int i;
    for (i = 0; i < K; i++)
        ok[i] = solve_one(P + (long)i * NP, W0 + (long)i * NW, W + (long)i * NW, lim + (long)i * LIM, tol, max_iter,
                          settle, iters + i);
}

/* The same solves, shared by the threads that call this at once on the same arrays: each takes the next
 * unsolved vehicle from *next (an atomic counter starting at 0) until none is left. A vehicle's solve reads
 * only its own rows of P, W0 and lim and writes only its own of W, ok and iters, and all scratch is on the
 * calling thread's stack, so the doubles are those of mpc_batch_solve whatever the thread count. Returns how
 * many vehicles this thread solved. */
int mpc_batch_solve_shared(int K, const double *P, const double *W0, double *W, int *ok, int *iters,
                            const double *lim, double tol, int max_iter, double settle, int *next) {
    int i, done = 0;
    while ((i = __atomic_fetch_add(next, 1, __ATOMIC_RELAXED)) < K) {
        ok[i] = solve_one(P + (long)i * NP, W0 + (long)i * NW, W + (long)i * NW, lim + (long)i * LIM, tol, max_iter,
                          settle, iters + i);
        done++;
    }
    return done;
}
