/* FastPlanner.reference of an overflowing platoon's vehicle from its gates to its band in one call,
 * compiled last into the reference planner's ``_mpc_reference`` extension (mpc_reference.c's string and
 * tail, mpc_exit.c's exit_core, mpc_overflow.c's over_core; its helpers and macros). It repeats the
 * separate calls FastPlanner.reference makes with ``merged = False`` (string, exit, overflow_ref, tail,
 * over_band) in their order on the same block, so every double is the same (tests/test_controller_fast_y1.py).
 * Units: times absolute [s], positions [m], speeds [m/s], rates [m/s^2]. */

/* plan_over(gates, ng, t, x, v, vmax, dt, block, mode, onset, v_launch, accel, decel, stop_margin, v_exit,
 *           cap, go_accel, down, up, vmin, traffic, traffic_window_s, band, over) -> (lo0, hi0, legs,
 *           hold until or None, v_top) or None:
 * the taut string (block rows 0 and 1), the exit sprint (mode >= 0, exit_args's parameters, where the
 * string has legs; mode -1: none), the overflow profile (``over``: over_core's 29 arguments as a tuple,
 * or None where overflow_reference keeps the taut string), the tail at ``down`` / ``up`` (rows 1..5) and
 * the band now, then the overflow band (np.maximum / np.minimum around v_ref, Python's max / min around
 * v_ref[0]) where the profile was written. None (the state untouched; the caller makes the separate
 * calls) where over_core declines. ``hold until`` / ``v_top``: planner._holds[line]'s new value. */
static PyObject *py_plan_over(PyObject *self, PyObject *const *a, Py_ssize_t na) {
    Py_buffer G, B;
    double s[16], P[2 * 65], now[2], t, x, v, vmax, dt, down, up, vmin, tw, sm, band, store = 0.0, v_top = 0.0,
        lo0, hi0, *b, *taus, *V, *VL, *VH;
    long ng;
    int n, k, np_, mode, traffic, legs, r = 0;
    (void)self;
    if (na != 24) { PyErr_SetString(PyExc_TypeError, "plan_over takes 24 arguments"); return NULL; }
    ng = PyLong_AsLong(a[1]);
    mode = (int)PyLong_AsLong(a[8]);
    traffic = PyObject_IsTrue(a[20]);
    if (PyErr_Occurred()) return NULL;
    if (a[23] != Py_None && (!PyTuple_Check(a[23]) || PyTuple_GET_SIZE(a[23]) != 29)) {
        PyErr_SetString(PyExc_TypeError, "plan_over: over is None or a tuple of 29");
        return NULL;
    }
    if (!dbl(a[2], &t) || !dbl(a[3], &x) || !dbl(a[4], &v) || !dbl(a[5], &vmax) || !dbl(a[6], &dt)) return NULL;
    if (!exit_s(a, t, v, dt, s, &sm)) return NULL;       /* exit_core's s as py_plan fills it */
    if (!dbl(a[17], &down) || !dbl(a[18], &up) || !dbl(a[19], &vmin) || !dbl(a[21], &tw) || !dbl(a[22], &band))
        return NULL;
    if (ng < 0 || ng > 64) { PyErr_SetString(PyExc_ValueError, "0 to 64 gates"); return NULL; }
    if (!buf(a[0], &G, 6 * ng)) return NULL;
    if (!buf(a[7], &B, 0)) { PyBuffer_Release(&G); return NULL; }
    n = (int)(B.len / (Py_ssize_t)sizeof(double) / 6);
    b = (double *)B.buf;
    taus = b;
    V = b + n;
    VL = b + 2 * n;
    VH = b + 3 * n;
    np_ = string_exit(&G, &B, ng, t, x, v, vmax, dt, n, taus, V, P, mode, s);
    if (np_ < 0) return NULL;
    legs = np_ > 1;
    if (a[23] != Py_None) {
        r = over_core(&PyTuple_GET_ITEM(a[23], 0), n, taus, V, &store, &v_top);
        if (r <= 0) {
            PyBuffer_Release(&G); PyBuffer_Release(&B);
            if (r < 0) return NULL;
            Py_RETURN_NONE;
        }
    }
    ref_tail(n, (int)ng, (const double *)G.buf, t, x, v, dt, down, up, vmin, vmax, traffic, tw, sm, b, V,
             b + 2 * n, b + 3 * n, b + 4 * n, b + 5 * n);
    band_now((int)ng, (const double *)G.buf, t, x, vmin, vmax, traffic, tw, n > 0 ? V[0] : NAN, now);
    lo0 = now[0];
    hi0 = now[1];
    if (r == 1 && n > 0) {                      /* mpc_glue_arrays.c's over_band */
        double v0 = V[0];
        for (k = 0; k < n; k++) {
            double lo = V[k] - band, hi = V[k] + band;
            VL[k] = NMAX(VL[k], lo);
            VH[k] = NMIN(VH[k], hi);
        }
        lo0 = PMAX(lo0, v0 - band);
        hi0 = PMIN(hi0, v0 + band);
    }
    PyBuffer_Release(&G); PyBuffer_Release(&B);
    if (r == 1) return Py_BuildValue("(ddidd)", lo0, hi0, legs, store, v_top);
    return Py_BuildValue("(ddiOd)", lo0, hi0, legs, Py_None, 0.0);
}
