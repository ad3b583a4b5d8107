/* The exit sprint into the last light in C (cosim/planner/mpc_exit.py, exit_speeds with arrays=True):
 * launch_speeds_array, sprint_speeds_array, the open-green ramp and the final np.where, operation by
 * operation as in the Python (see mpc_reference.c's header: PMIN / NMIN, pow, no contraction), so the
 * profile is the same doubles. Compiled after mpc_reference.c into the same module (its helpers
 * brake_distance, dbl and NMIN are used). */

/* sprint_speeds_array's scalars: 1 with (v_c, u, t_ramp) set, 0 where the Python returns None */
static int exit_sprint_params(double t0, double x0, double t1, double x1, double v_exit, double a, double *v_c,
                              double *u, double *t_ramp) {
    double T = t1 - t0, D = x1 - x0, disc;
    if (T <= EPS || D <= 0.0 || v_exit * T <= D) return 0;
    disc = a * a * T * T - 2.0 * a * (v_exit * T - D);
    if (disc >= 0.0) {
        *u = a * T - sqrt(disc);
        *v_c = v_exit - *u;
    } else {
        *v_c = (D - 0.5 * a * T * T) / T;
        *u = a * T;
    }
    if (*v_c < 0.0) return 0;
    *t_ramp = t1 - *u / a;
    return 1;
}

static double exit_sprint_at(double tau, double v_c, double u, double t_ramp, double a) {
    return tau <= t_ramp ? v_c : NMIN(v_c + a * (tau - t_ramp), v_c + u);
}

/* exit(taus, v_ref, ta, xa, tb, xb, mode, onset, v_launch, accel, decel, step, stop_margin, v_exit, cap, v,
 *      go_accel, t) -> 1 if v_ref was rewritten (in place: v_ref[k] = profile[k] where taus[k] > ta), 0 where
 * no profile fits (v_ref untouched). mode 1: the group front's launch (launch_speeds_array with v_exit as
 * its v_max), then the plain sprint where it does not fit; mode 0: the sprint only; mode 2: the open
 * green's ramp min(cap, v + go_accel (tau - t)). accel and (mode 1) decel are non-zero (the caller's
 * check: the Python raises ZeroDivisionError there). */
/* the exit profile into vr[0..n) where taus > ta; s as py_exit's (0 ta, 1 xa, 2 tb, 3 xb, 5 onset,
 * 6 v_launch, 7 accel, 8 decel, 9 step, 10 stop margin, 11 v_exit, 12 cap, 13 v, 14 go_accel, 15 t);
 * 1 if vr was rewritten, 0 where no profile fits (vr untouched) */
static int exit_core(int n, const double *tau, double *vr, int mode, const double *s) {
    double v_c = 0.0, u = 0.0, t_ramp = 0.0, t_l = 0.0, x_l;
    int i, have = 0, launched = 0;
    if (mode == 1) {
        t_l = s[5] - s[9];
        x_l = s[3] - s[10] - brake_distance(s[6], s[8], s[9]);
        launched = have = exit_sprint_params(s[0], s[1], t_l, x_l, s[6], s[7], &v_c, &u, &t_ramp);
    }
    if (!have && mode != 2) have = exit_sprint_params(s[0], s[1], s[2], s[3], s[11], s[7], &v_c, &u, &t_ramp);
    if (mode == 2) have = 1;
    if (have) {
        for (i = 0; i < n; i++) {
            double sp;
            if (!(tau[i] > s[0])) continue;
            if (mode == 2) {
                sp = NMIN(s[12], s[13] + s[14] * (tau[i] - s[15]));
            } else {
                sp = exit_sprint_at(tau[i], v_c, u, t_ramp, s[7]);
                if (launched && !(tau[i] <= t_l)) sp = NMIN(s[11], s[6] + s[7] * (tau[i] - t_l));
            }
            vr[i] = sp;
        }
    }
    return have;
}

/* exit(taus, v_ref, ta, xa, tb, xb, mode, onset, v_launch, accel, decel, step, stop_margin, v_exit, cap, v,
 *      go_accel, t) -> 1 if v_ref was rewritten (in place: v_ref[k] = profile[k] where taus[k] > ta), 0 where
 * no profile fits (v_ref untouched). mode 1: the group front's launch (launch_speeds_array with v_exit as
 * its v_max), then the plain sprint where it does not fit; mode 0: the sprint only; mode 2: the open
 * green's ramp min(cap, v + go_accel (tau - t)). accel and (mode 1) decel are non-zero (the caller's
 * check: the Python raises ZeroDivisionError there). */
static PyObject *py_exit(PyObject *self, PyObject *const *a, Py_ssize_t na) {
    Py_buffer T, V;
    double s[16];
    int i, n, mode, have;
    (void)self;
    if (na != 18) { PyErr_SetString(PyExc_TypeError, "exit takes 18 arguments"); return NULL; }
    mode = (int)PyLong_AsLong(a[6]);
    if (mode == -1 && PyErr_Occurred()) return NULL;
    for (i = 2; i < 18; i++) {
        if (i == 6) { s[i - 2] = 0.0; continue; }
        if (!dbl(a[i], &s[i - 2])) return NULL;
    }
    if (PyObject_GetBuffer(a[0], &T, PyBUF_C_CONTIGUOUS) < 0) return NULL;
    if (PyObject_GetBuffer(a[1], &V, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) < 0) { PyBuffer_Release(&T); return NULL; }
    if (T.len != V.len || T.len % (Py_ssize_t)sizeof(double)) {
        PyBuffer_Release(&T);
        PyBuffer_Release(&V);
        PyErr_SetString(PyExc_ValueError, "exit: taus and v_ref must be doubles of the same length");
        return NULL;
    }
    n = (int)(T.len / (Py_ssize_t)sizeof(double));
    have = exit_core(n, (const double *)T.buf, (double *)V.buf, mode, s);
    PyBuffer_Release(&T);
    PyBuffer_Release(&V);
    return PyLong_FromLong(have);
}

/* mpc_schedule.settle_speed: 1 with *c set, 0 where the Python returns None */
static int settle(double v0, double T, double D, double d, double *c) {
    double disc;
    if (T <= EPS || D <= 0.0 || v0 * T <= D + EPS) return 0;
    disc = d * (d * T * T - 2.0 * v0 * T + 2.0 * D);
    if (disc < 0.0) return 0;
    *c = v0 - d * T + sqrt(disc);
    return *c >= 0.0;
}

/* plan(gates, ng, t, x, v, vmax, dt, block, mode, onset, v_launch, accel, decel, stop_margin, v_exit, cap,
 *      go_accel, heads, down, firm, up, vmin, traffic, traffic_window_s) -> (lo0, hi0, legs):
 * FastPlanner.reference from the gates to the band (no overflow) in one call, operation by operation
 * as its calls in turn: string (block rows 0 and 1), the exit sprint (mode >= 0: exit_core with these
 * parameters where the string has legs; mode -1: none), the firm slow-down of a heading vehicle
 * (settle_speed at ``down`` fails, at ``firm`` gives c: v_ref <= c up to the first leg's end and the
 * tail at ``firm``), then tail (rows 1..5, the band now). ``legs``: the string has two points or more. */
/* exit_core's s from a call's arguments 9-16, as plan and plan_over (mpc_plan_over.c) both take them:
 * 5 onset, 6 v_launch, 7 accel, 8 decel, 9 step, 10 stop margin, 11 v_exit, 12 cap, 13 v, 14 go_accel,
 * 15 t (0..3 from the string); *sm the stop margin [m]. 0 with the Python error set where one is not a
 * number. */
static int exit_s(PyObject *const *a, double t, double v, double dt, double *s, double *sm) {
    int k;
    for (k = 0; k < 16; k++) s[k] = 0.0;
    if (!dbl(a[9], &s[5]) || !dbl(a[10], &s[6]) || !dbl(a[11], &s[7]) || !dbl(a[12], &s[8])
        || !dbl(a[13], sm) || !dbl(a[14], &s[11]) || !dbl(a[15], &s[12]) || !dbl(a[16], &s[14])) return 0;
    s[9] = dt; s[10] = *sm; s[13] = v; s[15] = t;
    return 1;
}

/* plan's and plan_over's first part: the block's labels taus = t + dt k, the taut string into V, and past
 * the last gate the exit sprint (exit_core with s, mode >= 0) from the string's last leg. The string's
 * point count, or -1 with ZeroDivisionError set and both buffers released where the string divides by
 * zero. */
static int string_exit(Py_buffer *G, Py_buffer *B, long ng, double t, double x, double v, double vmax, double dt,
                       int n, double *taus, double *V, double *P, int mode, double *s) {
    int k, np_;
    for (k = 0; k < n; k++) taus[k] = t + dt * (double)(k + 1);
    np_ = ref_string((int)ng, (const double *)G->buf, t, x, v, vmax, n, taus, P, V);
    if (np_ < 0) {
        PyBuffer_Release(G); PyBuffer_Release(B);
        PyErr_SetString(PyExc_ZeroDivisionError, "float division by zero");
        return -1;
    }
    if (mode >= 0 && np_ > 1) {
        s[0] = P[2 * np_ - 4]; s[1] = P[2 * np_ - 3]; s[2] = P[2 * np_ - 2]; s[3] = P[2 * np_ - 1];
        exit_core(n, taus, V, mode, s);
    }
    return np_;
}

static PyObject *py_plan(PyObject *self, PyObject *const *a, Py_ssize_t na) {
    Py_buffer G, B;
    double s[16], P[2 * 65], now[2], t, x, v, vmax, dt, down, firm, up, vmin, tw, sm, *b, *taus, *V;
    long ng;
    int n, k, np_, mode, heads, traffic, legs;
    (void)self;
    if (na != 24) { PyErr_SetString(PyExc_TypeError, "plan takes 24 arguments"); return NULL; }
    ng = PyLong_AsLong(a[1]);
    mode = (int)PyLong_AsLong(a[8]);
    heads = PyObject_IsTrue(a[17]);
    traffic = PyObject_IsTrue(a[22]);
    if (PyErr_Occurred()) return NULL;
    if (!dbl(a[2], &t) || !dbl(a[3], &x) || !dbl(a[4], &v) || !dbl(a[5], &vmax) || !dbl(a[6], &dt)) return NULL;
    if (!exit_s(a, t, v, dt, s, &sm)) return NULL;
    if (!dbl(a[18], &down) || !dbl(a[19], &firm) || !dbl(a[20], &up) || !dbl(a[21], &vmin) || !dbl(a[23], &tw))
        return NULL;
    if (ng < 0 || ng > 64) { PyErr_SetString(PyExc_ValueError, "0 to 64 gates"); return NULL; }
    if (!buf(a[0], &G, 6 * ng)) return NULL;
    if (!buf(a[7], &B, 0)) { PyBuffer_Release(&G); return NULL; }
    n = (int)(B.len / (Py_ssize_t)sizeof(double) / 6);
    b = (double *)B.buf;
    taus = b;
    V = b + n;
    np_ = string_exit(&G, &B, ng, t, x, v, vmax, dt, n, taus, V, P, mode, s);
    if (np_ < 0) return NULL;
    legs = np_ > 1;
    {
        const double leg_t = heads && legs ? P[2] - t : 0.0, leg_x = heads && legs ? P[3] - x : 0.0;
        double c;
        if (leg_t > EPS && v * leg_t > leg_x + EPS && !settle(v, leg_t, leg_x, down, &c)
                && settle(v, leg_t, leg_x, firm, &c)) {
            down = firm;
            for (k = 0; k < n; k++) if (taus[k] <= P[2] + EPS) V[k] = NMIN(V[k], c);
        }
    }
    ref_tail(n, (int)ng, (const double *)G.buf, t, x, v, dt, down, up, vmin, vmax, traffic, tw, sm, b, V,
             b + 2 * n, b + 3 * n, b + 4 * n, b + 5 * n);
    band_now((int)ng, (const double *)G.buf, t, x, vmin, vmax, traffic, tw, n > 0 ? V[0] : NAN, now);
    PyBuffer_Release(&G); PyBuffer_Release(&B);
    return Py_BuildValue("(ddi)", now[0], now[1], legs);
}
