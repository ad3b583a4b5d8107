/* The hot loops of the MPC's reference planner in C (cosim/planner/mpc_reference_fast.py): the gate
 * chain (mpc_schedule.chain_gates), the taut string and its leg speeds (taut_string, leg_speeds) and
 * the per-stage tail of Planner.reference (rate limit, reference positions, eq. 4 bands, stop-line
 * bounds). Each function is its Python twin line by line, in the same order of floating-point
 * operations, so that the results are the same doubles: Python's min(a, b) / max(a, b) are PMIN / PMAX
 * (first argument unless the second is strictly smaller / larger), numpy's minimum / maximum are NMIN
 * / NMAX, and x ** 2 is pow(x, 2.0) (compiled with -fno-builtin so that the C library's pow, the one
 * CPython calls, is used; no contraction into fused multiply-adds).
 *
 * mpc_overflow.c (the overflowing platoon's leg profile), mpc_leader.c (the leader alignment), mpc_clip.c and
 * mpc_exit.c (the exit sprint) are compiled after this file into the same module.
 *
 * The functions are a CPython extension (``_mpc_reference``; METH_FASTCALL: a ctypes call cost ~0.7 us
 * per argument here, more than the work). Buffers come as objects with the buffer protocol (ctypes or
 * numpy arrays, contiguous doubles).
 *
 * Layouts (doubles, row-major):
 *   lights  [nl][5]: stop line [m], offset [s], red [s], usable green [s], cycle [s]
 *   kin     [12]: v_max, a_max, decel, step, stop margin, onset floor, end margin, flex, t_hw,
 *                 spacing [m], nominal headway [s], follow lag [s]
 *   aligned [nl][4]: given (0/1), window number, lo given (0/1), lo [s]
 *   gates   [nl][6]: stop line, lo, hi, onset, end [s], window number
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#define EPS 1e-6
#define PMIN(a, b) ((b) < (a) ? (b) : (a))
#define PMAX(a, b) ((b) > (a) ? (b) : (a))
#define NMIN(a, b) (((a) <= (b) || isnan(a)) ? (a) : (b))
#define NMAX(a, b) (((a) >= (b) || isnan(a)) ? (a) : (b))

static double brake_distance(double v, double decel, double dt) {
    return pow(v - 0.5 * decel * dt, 2.0) / (2.0 * decel);
}

static double onset_delay(double speed, double decel, double step, double stop_m, double floor_s) {
    double v = PMAX(speed, 1.0);
    return PMAX(floor_s, (brake_distance(v, decel, step) + stop_m) / v - step);
}

static double room_after(const double *K, double room, double lo, double tc, double line, double xc,
                         double vc) {
    double leg = lo - tc, v_leg, h;
    v_leg = leg > EPS ? PMIN(K[0], (line - xc) / leg) : vc;
    h = K[8] + K[9] / PMAX(v_leg, 1.0);
    return room * PMIN(h + K[11], K[10]);
}

static int ref_chain(int nl, const double *L, const double *K, int n_al, const double *AL, double t_s, double x_m,
              double v_mps, int behind, int committed, double before_s, int has_keep, double keep,
              double keep_margin_s, int strict, int has_front, double front_delay_s, double *G) {
    const double vmax = K[0], amax = K[1], dec = K[2], step = K[3], stop_m = K[4], floor_s = K[5];
    double tc = t_s, xc = x_m, vc = v_mps;
    int j, it, r;
    for (j = 0; j < nl; j++) {
        const double *lp = L + 5 * j, *al = (j < n_al && AL[4 * j] != 0.0) ? AL + 4 * j : 0;
        const double line = lp[0], base = lp[1] + lp[2], cycle = lp[4], green = lp[3];
        double d_m = PMAX(line - xc, 0.0), dt, v_arr, arrive, n, margin, room, a = 0.0, b = 0.0, lo = 0.0;
        double need, after, hi, delay, left, v_est;
        if (d_m <= 0) {
            dt = 0.0;
            v_arr = vc;
        } else {
            double v0 = PMIN(vc, vmax), d_acc;
            if (amax == 0.0) return -1;          /* where Python raises ZeroDivisionError */
            d_acc = (pow(vmax, 2.0) - pow(v0, 2.0)) / (2 * amax);
            if (d_m >= d_acc && vmax == 0.0) return -1;
            if (d_m >= d_acc) {
                dt = (vmax - v0) / amax + (d_m - d_acc) / vmax;
                v_arr = vmax;
            } else {
                v_arr = sqrt(pow(v0, 2.0) + 2 * amax * d_m);
                dt = (v_arr - v0) / amax;
            }
        }
        arrive = tc + dt;
        n = floor((arrive - lp[1] - lp[2] - green) / cycle) + 1;
        if (al) n = PMAX(n, al[1]);
        if (committed && j == 0) {
            margin = 0.0;
            room = 0.0;
        } else {
            margin = K[6];
            room = (double)behind;
        }
        for (it = 0; it < 1000; it++) {
            a = base + n * cycle;
            b = a + green;
            if (al && n == al[1] && al[2] != 0.0) {
                lo = PMAX(arrive, al[3]);
            } else {
                if (has_front) {
                    delay = front_delay_s;
                } else {
                    delay = floor_s;
                    for (r = 0; r < (j == 0 ? 3 : 2); r++) {
                        left = a + delay - tc;
                        v_est = left > EPS ? PMIN(vmax, (line - xc) / left) : vc;
                        delay = onset_delay(v_est, dec, step, stop_m, floor_s);
                    }
                }
                lo = PMAX(arrive, a + delay + before_s);
            }
            need = strict ? room_after(K, room, lo, tc, line, xc, vc) : 0.0;
            if (b - margin >= lo + need - EPS) break;
            if (j == 0 && has_keep && keep == n && b - keep_margin_s >= lo - EPS) {
                margin = keep_margin_s;
                break;
            }
            n += 1;
        }
        after = room_after(K, room, lo, tc, line, xc, vc);
        hi = PMAX(lo, PMIN(b - margin - after, lo + K[7]));
        G[6 * j] = line;
        G[6 * j + 1] = lo;
        G[6 * j + 2] = hi;
        G[6 * j + 3] = a;
        G[6 * j + 4] = b - margin;
        G[6 * j + 5] = n;
        tc = lo;
        xc = line;
        vc = lo <= arrive + EPS ? v_arr : vmax;
    }
    return nl;
}

/* taut_string and leg_speeds: the breakpoints (t, x) into P [(ng + 1) * 2] (their count is returned),
 * the leg speed at each of the n stage labels taus into V, and the speed after the last point
 * (min(last leg's speed or v, v_max)) as leg_speeds' after_mps. -1 where the Python divides by zero
 * (v_max = 0, two gates on one line), -2 for more than 64 gates. */
static int ref_string(int ng, const double *G, double t_s, double x_m, double v_mps, double vmax_mps, int n,
               const double *taus, double *P, double *V) {
    double lo[64], hi[64], p[64];
    double t0 = t_s, x0 = x_m, pace_min, last, after;
    int np_ = 1, k0 = 0, j, k, jj;
    P[0] = t_s;
    P[1] = x_m;
    if (ng > 64) return -2;
    if (ng > 0 && vmax_mps == 0.0) return -1;
    pace_min = 1.0 / vmax_mps;
    if (ng > 0) {
        for (j = 0; j < ng; j++) {
            p[j] = G[6 * j];
            lo[j] = G[6 * j + 1];
            hi[j] = G[6 * j + 2];
        }
        hi[ng - 1] = lo[ng - 1];
        for (j = ng - 2; j >= 0; j--) hi[j] = PMAX(lo[j], PMIN(hi[j], hi[j + 1] - (p[j + 1] - p[j]) / vmax_mps));
    }
    while (k0 < ng) {
        double smin = pace_min, smax = INFINITY, pace, t1;
        int jmin = -1, jmax = -1, found = 0, jn = 0;
        if (p[k0] - x0 <= EPS) {
            if (t0 < lo[k0]) {
                t0 = lo[k0];
                P[2 * np_] = t0;
                P[2 * np_ + 1] = x0;
                np_++;
            }
            k0++;
            continue;
        }
        for (j = k0; j < ng; j++) {
            double d = p[j] - x0, l_j, u_j;
            if (d == 0.0) return -1;             /* two gates on one line: Python raises ZeroDivisionError */
            l_j = (lo[j] - t0) / d;
            u_j = (hi[j] - t0) / d;
            if (l_j > smax + 1e-12) {
                jn = jmax; pace = smax; found = 1;
                break;
            }
            if (u_j < smin - 1e-12) {
                jn = jmin >= 0 ? jmin : j; pace = smin; found = 1;
                break;
            }
            if (l_j > smin) { smin = l_j; jmin = j; }
            if (u_j < smax) { smax = u_j; jmax = j; }
        }
        if (!found) { jn = ng - 1; pace = smin; }
        t1 = t0 + pace * (p[jn] - x0);
        P[2 * np_] = t1;
        P[2 * np_ + 1] = p[jn];
        np_++;
        t0 = t1;
        x0 = p[jn];
        k0 = jn + 1;
    }
    if (np_ > 1) {
        double dtl = P[2 * (np_ - 1)] - P[2 * (np_ - 2)];
        last = (P[2 * (np_ - 1) + 1] - P[2 * (np_ - 2) + 1]) / PMAX(dtl, EPS);
    } else {
        last = v_mps;
    }
    after = PMIN(last, vmax_mps);
    jj = 0;
    for (k = 0; k < n; k++) {
        double ta, xa, tb, xb;
        while (jj + 1 < np_ && taus[k] > P[2 * (jj + 1)]) jj++;
        if (jj + 1 >= np_) {
            V[k] = after;
            continue;
        }
        ta = P[2 * jj]; xa = P[2 * jj + 1]; tb = P[2 * (jj + 1)]; xb = P[2 * (jj + 1) + 1];
        V[k] = tb - ta > EPS ? PMIN((xb - xa) / (tb - ta), vmax_mps) : 0.0;
    }
    return np_;
}

/* The tail of Planner.reference: V (the target) clipped to the rate limits from v, then the eq. 4
 * band at each (tau_k, x_ref(tau_k)) widened to contain it (Planner._bands), and the stop-line bound.
 * Out: V in place, LO, HI, UB (INFINITY = none), ENV. ``traffic``: the window closes traffic_window_s
 * after the gate's hi instead of at the green's end. */
static void ref_tail(int n, int ng, const double *G, double t_s, double x_m, double v_mps, double dt, double down,
              double up, double vmin, double vmax, int traffic, double traffic_window_s, double stop_margin_m,
              const double *taus, double *V, double *LO, double *HI, double *UB, double *ENV) {
    double cum = 0.0;
    int k, j;
    for (k = 0; k < n; k++) {
        double el = taus[k] - t_s, lo_r = v_mps - down * el, hi_r = v_mps + up * el;
        double x, d, left_on, left_end, hi, lo, end;
        int jj = 0, first = -1;
        V[k] = NMIN(NMAX(V[k], lo_r), hi_r);
        cum += V[k];
        x = x_m + cum * dt;
        while (jj < ng && G[6 * jj] <= x + EPS) jj++;
        if (jj >= ng) {
            lo = vmin;
            hi = vmax;
        } else {
            d = G[6 * jj] - x;
            end = G[6 * jj + 4];
            if (traffic) end = NMIN(end, G[6 * jj + 2] + traffic_window_s);
            left_on = G[6 * jj + 3] - taus[k];
            left_end = end - taus[k];
            hi = left_on > EPS ? d / left_on : vmax;
            hi = NMIN(NMAX(hi, vmin), vmax);
            lo = left_end > EPS ? d / left_end : hi;
            lo = NMIN(NMAX(lo, vmin), hi);
        }
        LO[k] = NMIN(lo, V[k]);
        HI[k] = NMAX(hi, V[k]);
        for (j = 0; j < ng; j++) {
            if (G[6 * j + 3] > taus[k] + EPS) {
                first = j;
                break;
            }
        }
        UB[k] = first >= 0 ? G[6 * first] - stop_margin_m : INFINITY;
        ENV[k] = first >= 0 ? 1.0 : 0.0;
    }
}

/* Planner._band_now (the eq. 4 band at the current state, for the log), widened to contain v0:
 * out[0], out[1] = min(lo, v0), max(hi, v0). */
static void band_now(int ng, const double *G, double t_s, double x_m, double vmin, double vmax, int traffic,
                     double traffic_window_s, double v0, double *out) {
    double lo = vmin, hi = vmax;
    int j;
    for (j = 0; j < ng; j++) {
        const double *g = G + 6 * j, d = g[0] - x_m;
        double end;
        if (d <= EPS) continue;
        hi = g[3] > t_s + EPS ? PMIN(PMAX(d / (g[3] - t_s), vmin), vmax) : vmax;
        end = traffic ? PMIN(g[4], g[2] + traffic_window_s) : g[4];
        lo = end > t_s + EPS ? d / (end - t_s) : hi;
        lo = PMIN(PMAX(lo, vmin), hi);
        break;
    }
    out[0] = PMIN(lo, v0);
    out[1] = PMAX(hi, v0);
}

/* ---- CPython wrappers ------------------------------------------------------------------------- */

static int dbl(PyObject *o, double *out) {
    *out = PyFloat_AsDouble(o);
    return !(*out == -1.0 && PyErr_Occurred());
}

static int buf(PyObject *o, Py_buffer *v, Py_ssize_t need_doubles) {
    if (PyObject_GetBuffer(o, v, PyBUF_WRITABLE) < 0) return 0;
    if (v->len < need_doubles * (Py_ssize_t)sizeof(double)) {
        PyBuffer_Release(v);
        PyErr_SetString(PyExc_ValueError, "buffer too small");
        return 0;
    }
    return 1;
}

static PyObject *floats(const double *x, int k) {
    PyObject *out = PyList_New(k);
    int i;
    if (!out) return NULL;
    for (i = 0; i < k; i++) {
        PyObject *f = PyFloat_FromDouble(x[i]);
        if (!f) { Py_DECREF(out); return NULL; }
        PyList_SET_ITEM(out, i, f);
    }
    return out;
}

/* chain(lights, first, nl, kin, aligned, t, x, v, behind, committed, before_s, keep, keep_margin_s,
 *       front_delay_s, gates[, rows]) -> [6 * nl floats]; lights[first:first + nl] rows are used, aligned is
 * None, a sequence of None / (number, lo or None) or a buffer of nl rows (align's), keep and front_delay_s may be None; the gates
 * are written to the buffer ``gates`` too. With ``rows`` false: None (the gates only in the buffer). */
static PyObject *py_chain(PyObject *self, PyObject *const *a, Py_ssize_t na) {
    Py_buffer L, K, G;
    double AL[4 * 64], t, x, v, before, keep = 0.0, keep_margin, front = 0.0;
    long first, nl, behind;
    int committed, n_al = 0, has_keep, has_front, i, rows = 1;
    PyObject *res;
    (void)self;
    if (na != 15 && na != 16) { PyErr_SetString(PyExc_TypeError, "chain takes 15 or 16 arguments"); return NULL; }
    if (na == 16 && (rows = PyObject_IsTrue(a[15])) < 0) return NULL;
    first = PyLong_AsLong(a[1]); nl = PyLong_AsLong(a[2]); behind = PyLong_AsLong(a[8]);
    committed = PyObject_IsTrue(a[9]);
    if (PyErr_Occurred() || !dbl(a[5], &t) || !dbl(a[6], &x) || !dbl(a[7], &v) || !dbl(a[10], &before)
        || !dbl(a[12], &keep_margin)) return NULL;
    if (nl < 0 || nl > 64) { PyErr_SetString(PyExc_ValueError, "0 to 64 lights"); return NULL; }
    has_keep = a[11] != Py_None;
    if (has_keep && !dbl(a[11], &keep)) return NULL;
    has_front = a[13] != Py_None;
    if (has_front && !dbl(a[13], &front)) return NULL;
    if (a[4] != Py_None && PyObject_CheckBuffer(a[4])) {      /* rows written by align */
        Py_buffer A;
        if (!buf(a[4], &A, 4 * nl)) return NULL;
        memcpy(AL, A.buf, 4 * (size_t)nl * sizeof(double));
        n_al = (int)nl;
        PyBuffer_Release(&A);
    } else if (a[4] != Py_None) {
        PyObject *seq = PySequence_Fast(a[4], "aligned: a sequence");
        if (!seq) return NULL;
        n_al = (int)PySequence_Fast_GET_SIZE(seq);
        if (n_al > nl) n_al = (int)nl;
        for (i = 0; i < n_al; i++) {
            PyObject *it = PySequence_Fast_GET_ITEM(seq, i);
            AL[4 * i] = AL[4 * i + 1] = AL[4 * i + 2] = AL[4 * i + 3] = 0.0;
            if (it == Py_None) continue;
            if (!PyTuple_Check(it) || PyTuple_GET_SIZE(it) != 2) {
                Py_DECREF(seq);
                PyErr_SetString(PyExc_TypeError, "aligned: (number, lo or None)");
                return NULL;
            }
            AL[4 * i] = 1.0;
            if (!dbl(PyTuple_GET_ITEM(it, 0), &AL[4 * i + 1])) { Py_DECREF(seq); return NULL; }
            if (PyTuple_GET_ITEM(it, 1) != Py_None) {
                AL[4 * i + 2] = 1.0;
                if (!dbl(PyTuple_GET_ITEM(it, 1), &AL[4 * i + 3])) { Py_DECREF(seq); return NULL; }
            }
        }
        Py_DECREF(seq);
    }
    if (!buf(a[0], &L, 5 * (first + nl))) return NULL;
    if (!buf(a[3], &K, 12)) { PyBuffer_Release(&L); return NULL; }
    if (!buf(a[14], &G, 6 * nl)) { PyBuffer_Release(&L); PyBuffer_Release(&K); return NULL; }
    if (ref_chain((int)nl, (const double *)L.buf + 5 * first, (const double *)K.buf, n_al, AL, t, x, v,
                  (int)behind, committed, before, has_keep, keep, keep_margin, 0, has_front, front,
                  (double *)G.buf) < 0) {
        PyErr_SetString(PyExc_ZeroDivisionError, "float division by zero");
        res = NULL;
    } else if (rows) {
        res = floats((const double *)G.buf, 6 * (int)nl);
    } else {
        res = Py_None;
        Py_INCREF(res);
    }
    PyBuffer_Release(&L); PyBuffer_Release(&K); PyBuffer_Release(&G);
    return res;
}

/* string(gates, ng, t, x, v, vmax, dt, block) -> [t0, x0, t1, x1, ...]: the taut string's points;
 * block (6, n) C-contiguous: row 0 gets the stage labels t + (k + 1) dt, row 1 the leg speeds. */
static PyObject *py_string(PyObject *self, PyObject *const *a, Py_ssize_t na) {
    Py_buffer G, B;
    double t, x, v, vmax, dt, P[2 * 65], *taus;
    long ng;
    int n, k, np_;
    (void)self;
    if (na != 8) { PyErr_SetString(PyExc_TypeError, "string takes 8 arguments"); return NULL; }
    ng = PyLong_AsLong(a[1]);
    if (PyErr_Occurred() || !dbl(a[2], &t) || !dbl(a[3], &x) || !dbl(a[4], &v) || !dbl(a[5], &vmax)
        || !dbl(a[6], &dt)) return NULL;
    if (ng < 0 || ng > 64) { PyErr_SetString(PyExc_ValueError, "0 to 64 gates"); return NULL; }
    if (!buf(a[0], &G, 6 * ng)) return NULL;
    if (!buf(a[7], &B, 0)) { PyBuffer_Release(&G); return NULL; }
    n = (int)(B.len / (Py_ssize_t)sizeof(double) / 6);
    taus = (double *)B.buf;
    for (k = 0; k < n; k++) taus[k] = t + dt * (double)(k + 1);
    np_ = ref_string((int)ng, (const double *)G.buf, t, x, v, vmax, n, taus, P, taus + n);
    PyBuffer_Release(&G); PyBuffer_Release(&B);
    if (np_ < 0) {
        PyErr_SetString(PyExc_ZeroDivisionError, "float division by zero");
        return NULL;
    }
    return floats(P, 2 * np_);
}

/* tail(gates, ng, t, x, v, dt, down, up, vmin, vmax, traffic, traffic_window_s, stop_margin_m, block)
 * -> (lo0, hi0): block rows 1..5 (v_ref in, then v_ref, v_lo, v_hi, stop_ub, stop_env out) from row 0's
 * labels, and the band now widened to contain v_ref[0]. */
static PyObject *py_tail(PyObject *self, PyObject *const *a, Py_ssize_t na) {
    Py_buffer G, B;
    double s[10], now[2], *b;
    long ng;
    int n, i, traffic;
    (void)self;
    if (na != 14) { PyErr_SetString(PyExc_TypeError, "tail takes 14 arguments"); return NULL; }
    ng = PyLong_AsLong(a[1]);
    traffic = PyObject_IsTrue(a[10]);
    if (PyErr_Occurred()) return NULL;
    for (i = 0; i < 8; i++) if (!dbl(a[2 + i], &s[i])) return NULL;
    if (!dbl(a[11], &s[8]) || !dbl(a[12], &s[9])) return NULL;
    if (ng < 0 || ng > 64) { PyErr_SetString(PyExc_ValueError, "0 to 64 gates"); return NULL; }
    if (!buf(a[0], &G, 6 * ng)) return NULL;
    if (!buf(a[13], &B, 0)) { PyBuffer_Release(&G); return NULL; }
    n = (int)(B.len / (Py_ssize_t)sizeof(double) / 6);
    b = (double *)B.buf;
    ref_tail(n, (int)ng, (const double *)G.buf, s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], traffic, s[8],
             s[9], b, b + n, b + 2 * n, b + 3 * n, b + 4 * n, b + 5 * n);
    band_now((int)ng, (const double *)G.buf, s[0], s[1], s[6], s[7], traffic, s[8], n > 0 ? b[n] : NAN, now);
    PyBuffer_Release(&G); PyBuffer_Release(&B);
    return Py_BuildValue("(dd)", now[0], now[1]);
}

static PyObject *py_valley(PyObject *self, PyObject *const *a, Py_ssize_t na);   /* mpc_overflow.c */
static PyObject *py_overflow_speeds(PyObject *self, PyObject *const *a, Py_ssize_t na);   /* mpc_overflow.c */
static PyObject *py_overflow_ref(PyObject *self, PyObject *const *a, Py_ssize_t na);   /* mpc_overflow.c */
static PyObject *py_plan_over(PyObject *self, PyObject *const *a, Py_ssize_t na);   /* mpc_plan_over.c */
static PyObject *py_align(PyObject *self, PyObject *const *a, Py_ssize_t na);    /* mpc_leader.c */
static PyObject *py_leader(PyObject *self, PyObject *const *a, Py_ssize_t na);   /* mpc_leader.c */
static PyObject *py_net_clip(PyObject *self, PyObject *const *a, Py_ssize_t na);   /* mpc_clip.c */
static PyObject *py_exit(PyObject *self, PyObject *const *a, Py_ssize_t na);   /* mpc_exit.c */
static PyObject *py_plan(PyObject *self, PyObject *const *a, Py_ssize_t na);   /* mpc_exit.c */

static PyMethodDef methods[] = {
    {"chain", (PyCFunction)(void (*)(void))py_chain, METH_FASTCALL, "the gate chain (mpc_schedule.chain_gates)"},
    {"string", (PyCFunction)(void (*)(void))py_string, METH_FASTCALL, "taut string and leg speeds"},
    {"tail", (PyCFunction)(void (*)(void))py_tail, METH_FASTCALL, "rate limit, eq. 4 bands, stop bounds"},
    {"valley", (PyCFunction)(void (*)(void))py_valley, METH_FASTCALL, "mpc_overflow.valley_speeds"},
    {"overflow_speeds", (PyCFunction)(void (*)(void))py_overflow_speeds, METH_FASTCALL, "mpc_overflow.overflow_speeds"},
    {"overflow_ref", (PyCFunction)(void (*)(void))py_overflow_ref, METH_FASTCALL, "mpc_overflow.overflow_reference"},
    {"plan_over", (PyCFunction)(void (*)(void))py_plan_over, METH_FASTCALL, "string, exit, overflow, tail, band"},
    {"align", (PyCFunction)(void (*)(void))py_align, METH_FASTCALL, "Planner._aligned's loop"},
    {"leader", (PyCFunction)(void (*)(void))py_leader, METH_FASTCALL, "predict_leader's plan branch"},
    {"net_clip", (PyCFunction)(void (*)(void))py_net_clip, METH_FASTCALL, "mpc_traffic.net_clip's stage loop"},
    {"exit", (PyCFunction)(void (*)(void))py_exit, METH_FASTCALL, "mpc_exit.exit_speeds's profiles"},
    {"plan", (PyCFunction)(void (*)(void))py_plan, METH_FASTCALL, "string, exit sprint, firm slow-down, tail"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_mpc_reference", NULL, -1, methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__mpc_reference(void) { return PyModule_Create(&module); }
