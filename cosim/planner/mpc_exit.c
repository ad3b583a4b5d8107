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
static PyObject *py_exit(PyObject *self, PyObject *const *a, Py_ssize_t na) {
    Py_buffer T, V;
    double s[16], v_c = 0.0, u = 0.0, t_ramp = 0.0, t_l = 0.0, x_l;
    const double *tau;
    double *vr;
    int i, n, mode, have = 0, launched = 0;
    (void)self;
    if (na != 18) { PyErr_SetString(PyExc_TypeError, "exit takes 18 arguments"); return NULL; }
    mode = (int)PyLong_AsLong(a[6]);
    if (mode == -1 && PyErr_Occurred()) return NULL;
    for (i = 2; i < 18; i++) {
        if (i == 6) { s[i - 2] = 0.0; continue; }
        if (!dbl(a[i], &s[i - 2])) return NULL;
    }
    /* s: 0 ta, 1 xa, 2 tb, 3 xb, 5 onset, 6 v_launch, 7 accel, 8 decel, 9 step, 10 stop margin, 11 v_exit,
     * 12 cap, 13 v, 14 go_accel, 15 t */
    if (PyObject_GetBuffer(a[0], &T, PyBUF_C_CONTIGUOUS) < 0) return NULL;
    if (PyObject_GetBuffer(a[1], &V, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) < 0) { PyBuffer_Release(&T); return NULL; }
    if (T.len != V.len || T.len % (Py_ssize_t)sizeof(double)) {
        PyBuffer_Release(&T);
        PyBuffer_Release(&V);
        PyErr_SetString(PyExc_ValueError, "exit: taus and v_ref must be doubles of the same length");
        return NULL;
    }
    n = (int)(T.len / (Py_ssize_t)sizeof(double));
    tau = (const double *)T.buf;
    vr = (double *)V.buf;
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
    PyBuffer_Release(&T);
    PyBuffer_Release(&V);
    return PyLong_FromLong(have);
}
