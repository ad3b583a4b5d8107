/* The overflowing platoon's leg profile in C (cosim/planner/mpc_overflow.py's valley_speeds), compiled
 * after mpc_reference.c into the same ``_mpc_reference`` extension (its PMIN / PMAX, dbl and floats).
 * The Python function is the reference: this repeats it operation by operation (the same bisections,
 * 48 halvings each, the same sums in the same order), so the cruise speed and every stage's speed are
 * the same doubles. Units: times absolute [s], positions [m], speeds [m/s], rates [m/s^2]. */

/* |x| inlined (the unit is compiled with -fno-builtin, for pow: a fabs there is a call through the PLT, which
 * spills every register of the bisection loops); the same double as fabs, the sign bit cleared */
#define VABS(x) __builtin_fabs(x)

/* ramps(c): the time of the two ramps of a leg cruising at c [s] */
static double valley_ramps(double c, double v0, double v1, double d, double a) {
    return (VABS(v0 - c) / (c < v0 ? d : a)) + (VABS(v1 - c) / (v1 > c ? a : d));
}

/* dist(c): the leg's distance at cruise c less the distance to cover [m] */
static double valley_dist(double c, double v0, double v1, double d, double a, double T, double D) {
    double r1 = c < v0 ? d : a, r2 = v1 > c ? a : d;
    return c * T + (v0 - c) * VABS(v0 - c) / (2 * r1) + (v1 - c) * VABS(v1 - c) / (2 * r2) - D;
}

/* _bisect of ramps(sign * c) - T (kind 0) or of dist(c) (kind 1) over [lo, hi], 48 halvings */
static double valley_bisect(int kind, double sign, double lo, double hi, double v0, double v1, double d, double a,
                            double T, double D) {
    int i;
    for (i = 0; i < 48; i++) {
        double mid = 0.5 * (lo + hi), f;
        f = kind == 0 ? valley_ramps(sign * mid, v0, v1, d, a) - T : valley_dist(mid, v0, v1, d, a, T, D);
        if (f < 0.0) lo = mid;
        else hi = mid;
    }
    return 0.5 * (lo + hi);
}

/* the two bisections of ramps(sign * c) - T of valley (sign +1 from lo_p, sign -1 from lo_n, both up to hi),
 * each valley_bisect's kind 0 operation by operation, in one loop: the two chains are independent, so the
 * one's divisions run while the other's wait */
static void valley_bisect2(double lo_p, double lo_n, double hi, double v0, double v1, double d, double a, double T,
                           double *out_p, double *out_n) {
    double lp = lo_p, hp = hi, ln = lo_n, hn = hi;
    int i;
    for (i = 0; i < 48; i++) {
        const double mp = 0.5 * (lp + hp), mn = 0.5 * (ln + hn);
        const double fp = valley_ramps(1.0 * mp, v0, v1, d, a) - T, fn = valley_ramps(-1.0 * mn, v0, v1, d, a) - T;
        if (fp < 0.0) lp = mp;
        else hp = mp;
        if (fn < 0.0) ln = mn;
        else hn = mn;
    }
    *out_p = 0.5 * (lp + hp);
    *out_n = 0.5 * (ln + hn);
}

/* valley_speeds: 1 and the cruise profile at times[0..nt) in out, or 0 where the Python returns None */
static int valley(double t0, double x0, double v0, double t1, double x1, double v1, double d, double a,
                  int nt, const double *times, double vmax, double *out) {
    double T = t1 - t0, D = x1 - x0, c_m, top, c_hi, c_lo, c, r1, r2, t_c, t_r, s1, s2, b_p, b_n;
    int k;
    if (T <= EPS || D <= 0.0) return 0;
    c_m = valley_ramps(v1, v0, v1, d, a) < valley_ramps(v0, v0, v1, d, a) ? v1 : v0;   /* min(key=ramps) */
    if (valley_ramps(c_m, v0, v1, d, a) > T + EPS) return 0;
    top = PMAX(v0, v1) + (a + d) * T;
    valley_bisect2(c_m, -c_m, top, v0, v1, d, a, T, &b_p, &b_n);
    c_hi = PMIN(vmax, b_p);
    c_lo = PMAX(0.0, -b_n);
    if (c_hi < c_lo || valley_dist(c_lo, v0, v1, d, a, T, D) > EPS || valley_dist(c_hi, v0, v1, d, a, T, D) < -EPS)
        return 0;
    c = valley_bisect(1, 1.0, c_lo, c_hi, v0, v1, d, a, T, D);
    r1 = c < v0 ? d : a;
    r2 = v1 > c ? a : d;
    t_c = t0 + VABS(v0 - c) / r1;
    t_r = t1 - VABS(v1 - c) / r2;
    s1 = (c > v0 ? 1.0 : -1.0) * r1;
    s2 = (v1 > c ? 1.0 : -1.0) * r2;
    for (k = 0; k < nt; k++) {
        double t = times[k];
        if (t <= t0) out[k] = v0;
        else if (t < t_c) out[k] = v0 + s1 * (t - t0);
        else if (t <= t_r) out[k] = c;
        else if (t <= t1) out[k] = c + s2 * (t - t_r);
        else out[k] = v1;
    }
    return 1;
}

/* valley(t0, x0, v0, t1, x1, v1, decel, accel, times or None, vmax) -> [speeds at times] or None */
/* The stage times of a call: a C-contiguous buffer of at most 256 doubles (numpy float64 array);
 * returns their count with the buffer held (release it), or -1 with a Python error set */
static int times_buffer(PyObject *obj, Py_buffer *T) {
    if (PyObject_GetBuffer(obj, T, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return -1;
    if (T->itemsize != (Py_ssize_t)sizeof(double) || (T->format && strcmp(T->format, "d") != 0)
        || T->len / (Py_ssize_t)sizeof(double) > 256) {
        PyBuffer_Release(T);
        PyErr_SetString(PyExc_ValueError, "times: at most 256 contiguous doubles");
        return -1;
    }
    return (int)(T->len / (Py_ssize_t)sizeof(double));
}

static PyObject *py_valley(PyObject *self, PyObject *const *a, Py_ssize_t na) {
    double s[8], vmax, out[256];
    Py_buffer T;
    int i, nt = 0, ok;
    PyObject *res;
    (void)self;
    if (na != 10) { PyErr_SetString(PyExc_TypeError, "valley takes 10 arguments"); return NULL; }
    for (i = 0; i < 8; i++) if (!dbl(a[i], &s[i])) return NULL;
    if (!dbl(a[9], &vmax)) return NULL;
    if (a[8] == Py_None) {
        ok = valley(s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], 0, NULL, vmax, out);
        if (!ok) Py_RETURN_NONE;
        return PyList_New(0);
    }
    if ((nt = times_buffer(a[8], &T)) < 0) return NULL;
    ok = valley(s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], nt, (const double *)T.buf, vmax, out);
    PyBuffer_Release(&T);
    if (!ok) Py_RETURN_NONE;
    res = floats(out, nt);
    return res;
}

/* overflow_speeds's body (after the hold): the valley leg from (t0, x0, v0) to (t1, x1, v1) or its
 * average-pace fallback, then the ramp beyond t1, into sp[0..nt); 0 where the Python divides by zero */
static int over_speeds(double t0, double x0, double v0, double t1, double x1, double v1, int nt, const double *tt,
                       double v_top, double acc, double dec, double vmax, double fl, double *sp) {
    int k;
    if (!valley(t0, x0, v0, t1, x1, v1, dec, acc, nt, tt, vmax, sp)) {
        double den = PMAX(t1 - t0, fl), pace;
        if (den == 0.0) return 0;
        pace = PMIN(vmax, PMAX(0.0, (x1 - x0) / den));
        for (k = 0; k < nt; k++) sp[k] = tt[k] <= t0 ? v0 : pace;
    }
    for (k = 0; k < nt; k++)
        if (tt[k] > t1) sp[k] = PMIN(v_top, v1 + acc * (tt[k] - t1));
    return 1;
}

/* overflow_speeds(t, x, v, hold_until or None, hold_speed, t1, x1, v1, times, v_top, accel, decel, vmax,
 * step_floor) -> [speeds at times]: mpc_overflow.overflow_speeds (the hold, the valley leg or its
 * average-pace fallback, the ramp beyond t1), operation by operation */
static PyObject *py_overflow_speeds(PyObject *self, PyObject *const *a, Py_ssize_t na) {
    double t, x, v, hu = 0.0, hv = 0.0, t1, x1, v1, v_top, acc, dec, vmax, fl, t0, x0, v0, sp[256];
    Py_buffer T;
    int nt, ok;
    (void)self;
    if (na != 14) { PyErr_SetString(PyExc_TypeError, "overflow_speeds takes 14 arguments"); return NULL; }
    if (!dbl(a[0], &t) || !dbl(a[1], &x) || !dbl(a[2], &v) || !dbl(a[5], &t1) || !dbl(a[6], &x1)
        || !dbl(a[7], &v1) || !dbl(a[9], &v_top) || !dbl(a[10], &acc) || !dbl(a[11], &dec) || !dbl(a[12], &vmax)
        || !dbl(a[13], &fl)) return NULL;
    t0 = t; x0 = x; v0 = v;
    if (a[3] != Py_None) {
        if (!dbl(a[3], &hu) || !dbl(a[4], &hv)) return NULL;
        if (hu > t) {
            t0 = hu; v0 = hv;
            x0 = x + v0 * (t0 - t);
        }
    }
    if ((nt = times_buffer(a[8], &T)) < 0) return NULL;
    ok = over_speeds(t0, x0, v0, t1, x1, v1, nt, (const double *)T.buf, v_top, acc, dec, vmax, fl, sp);
    PyBuffer_Release(&T);
    if (!ok) {
        PyErr_SetString(PyExc_ZeroDivisionError, "float division by zero");
        return NULL;
    }
    return floats(sp, nt);
}

/* hold_end(tc, behind) of mpc_overflow.overflow_reference: the tail's crossing, or with the wave the
 * wave hold (wave_hold_s) less the green's slack behind the tail [s] */
static double over_hold_end(double tc, double behind, int wave, double hh, double dt, double end_s) {
    double tail = tc + behind * hh;
    if (!wave) return tail;
    return tc + PMAX(behind * PMAX(hh - dt, 0.0) - PMAX(end_s - tail, 0.0), 0.0);
}

/* over_core: mpc_overflow.overflow_reference from the hold on (the caller has taken ``last``'s early None
 * and the hold past the light just crossed), operation by operation, on the 29 arguments a[0..29) = (t, x,
 * v, dt, hold_until or None, hold_speed, heads, last, behind, rank, line, onset, lo, end, next (0/1),
 * next_line, next_onset, next_last, vmax, exit_share, v_fast, exit_launch, launch_mps, decel, stop_margin,
 * front_delay, hard_headway, firm, ramp): v_top / v_launch (top_and_launch_mps), the leg's target (a
 * front's launch point or a follower's slot), the wave (tail_hold_fits, the valley leg without times),
 * the hold past this line (hold_end, from the front's own crossing where it is late), the leg's speeds
 * (overflow_speeds) and beyond the crossing the hold and the firm slow-down (np.where / np.maximum),
 * written into V[0..n) (which holds v_ref, read at the same stage first) at the stage times taus.
 * 1 with *store (planner._holds[line]'s hold until [s]) and *v_top set; 0 (nothing written) where the
 * Python raises or may raise (a zero headway, rate or step floor, a non-finite floor); -1 with a
 * Python error set (an argument that is no number, more than 256 stages). */
static int over_core(PyObject *const *a, int n, const double *taus, double *V, double *store_out,
                     double *v_top_out) {
    double s[29], sp[256], t, x, v, dt, hu, hv, line, onset, lo, end_s, vmax, share, v_fast, ex_launch, launch,
        decel, sm, fd, hh, firm, ramp, behind, rank, v_top, v_launch, t1, x1, v1, t_cross, end, t_real, store,
        t0, x0, v0;
    int k, heads, last, has_next, next_last, wave, hold;
    hold = a[4] != Py_None;
    for (k = 0; k < 29; k++) {
        if (k == 6 || k == 7 || k == 14 || k == 17 || (k == 4 && !hold) || (k == 5 && !hold)) { s[k] = 0.0; continue; }
        if (!dbl(a[k], &s[k])) return -1;
    }
    heads = PyObject_IsTrue(a[6]);
    last = PyObject_IsTrue(a[7]);
    has_next = PyObject_IsTrue(a[14]);
    next_last = PyObject_IsTrue(a[17]);
    if (heads < 0 || last < 0 || has_next < 0 || next_last < 0) return -1;
    if (n > 256) { PyErr_SetString(PyExc_ValueError, "at most 256 stages"); return -1; }
    t = s[0]; x = s[1]; v = s[2]; dt = s[3]; hu = s[4]; hv = s[5]; behind = s[8]; rank = s[9];
    line = s[10]; onset = s[11]; lo = s[12]; end_s = s[13];
    vmax = s[18]; share = s[19]; v_fast = s[20]; ex_launch = s[21]; launch = s[22]; decel = s[23]; sm = s[24];
    fd = s[25]; hh = s[26]; firm = s[27]; ramp = s[28];
    if (hh == 0.0 || decel == 0.0 || firm == 0.0 || ramp == 0.0) return 0;   /* the Python divides */
    v_top = last ? share * vmax : v_fast;
    v_launch = PMIN(last ? ex_launch : launch, v_top);
    if (heads) {                               /* launch on the stop envelope at onset - dt */
        v1 = v_launch;
        t1 = onset - dt;
        x1 = line - sm - brake_distance(v1, decel, dt);
        t_cross = onset + fd;
        if (t1 <= t + EPS || x1 <= x + EPS) {
            t1 = t; x1 = x; v1 = PMIN(PMAX(v, v1), v_top);
        }
    } else {
        t_cross = t1 = lo;
        x1 = line; v1 = v_top;
    }
    wave = 0;
    if (!last && has_next) {                   /* not tail_hold_fits(...) */
        double size = rank + behind + 1.0, tf0, xf0, v1n, t1n, x1n;
        tf0 = onset + fd + (size - 1.0) * hh;
        xf0 = line + v_top * (tf0 - onset - fd);
        v1n = PMIN(next_last ? ex_launch : launch, next_last ? share * vmax : v_fast);
        t1n = s[16] - dt;
        x1n = s[15] - sm - brake_distance(v1n, decel, dt);
        wave = !valley(tf0, xf0, v_top, t1n, x1n, v1n, firm, ramp, 0, NULL, vmax, NULL);
    }
    end = over_hold_end(t_cross, behind, wave, hh, dt, end_s);
    t_real = heads ? PMAX(t_cross, t + PMAX(line - x, 0.0) / PMAX(v, 1.0)) : t_cross;
    if (t_real > t_cross) {
        double q = PMAX(end_s - t_real, 0.0) / hh + EPS, fit;
        if (!isfinite(q)) return 0;            /* math.floor raises */
        fit = floor(q);
        store = over_hold_end(t_real, PMIN(behind, fit), wave, hh, dt, end_s);
    } else {
        store = end;
    }
    t0 = t; x0 = x; v0 = v;                    /* overflow_speeds: the hold first */
    if (hold && hu > t) {
        t0 = hu; v0 = hv;
        x0 = x + v0 * (t0 - t);
    }
    if (!over_speeds(t0, x0, v0, t1, x1, v1, n, taus, v_top, ramp, firm, vmax, dt, sp)) return 0;
    for (k = 0; k < n; k++)
        V[k] = (!last && taus[k] > end) ? NMAX(V[k], v_top - firm * (taus[k] - end)) : sp[k];
    *store_out = store;
    *v_top_out = v_top;
    return 1;
}

/* overflow_ref(block, t, x, v, ..., ramp) -> (hold until, v_top) or None: over_core on a (6, n) block's
 * rows 0 (stage times) and 1 (v_ref in, the profile out); None where over_core declines (nothing
 * written: the caller runs the Python). */
static PyObject *py_overflow_ref(PyObject *self, PyObject *const *a, Py_ssize_t na) {
    Py_buffer B;
    double store = 0.0, v_top = 0.0, *b;
    int n, r;
    (void)self;
    if (na != 30) { PyErr_SetString(PyExc_TypeError, "overflow_ref takes 30 arguments"); return NULL; }
    if (!buf(a[0], &B, 0)) return NULL;
    n = (int)(B.len / (Py_ssize_t)sizeof(double) / 6);
    b = (double *)B.buf;
    r = over_core(a + 1, n, b, b + n, &store, &v_top);
    PyBuffer_Release(&B);
    if (r < 0) return NULL;
    if (r == 0) Py_RETURN_NONE;
    return Py_BuildValue("(dd)", store, v_top);
}
