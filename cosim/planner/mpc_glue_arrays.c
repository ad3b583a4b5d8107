/* The small array helpers of the ``_mpc_glue`` extension, its method table and its module init: the
 * second of its two sources (cosim/planner/mpc_glue.py compiles mpc_glue.c and this file as one unit,
 * so the macros, ``vec`` and the readers of mpc_glue.c are in scope here):
 *
 *   pairwise     np.add.reduce of a 1-D double array (tests);
 *   plan_tuples  the command's plan as two tuples of floats (mpc_glue.command: tuple(x.tolist()));
 *   over_band    FastPlanner.reference's band around an overflowing vehicle's target (np.maximum /
 *                np.minimum on the reference block's rows, in place);
 *   gate_rows    FastPlanner._gates_of's loop over the chain's rows (the Gate objects and plan gates).
 * Units: speeds [m/s]. */

/* numpy's pairwise sum of a 1-D double array (tests) */
static PyObject *py_pairwise(PyObject *self, PyObject *const *a, Py_ssize_t na) {
    vec v;
    (void)self;
    if (na != 1 || view(a[0], &v) != 1) {
        PyErr_SetString(PyExc_TypeError, "pairwise takes a 1-D double array");
        return NULL;
    }
    return PyFloat_FromDouble(0.0 + pairwise(&v, 0, v.n));
}

/* tuple(a.tolist()) of a 1-D double array (any stride): the same doubles as Python floats */
static PyObject *float_tuple(const vec *v) {
    PyObject *t = PyTuple_New(v->n), *f;
    Py_ssize_t k;
    if (t == NULL) return NULL;
    for (k = 0; k < v->n; k++) {
        f = PyFloat_FromDouble(AT(*v, k));
        if (f == NULL) { Py_DECREF(t); return NULL; }
        PyTuple_SET_ITEM(t, k, f);
    }
    return t;
}

/* plan_tuples(x, v): (tuple(x.tolist()), tuple(v.tolist())) of two 1-D double arrays (mpc_glue.command's
 * plan), or None for anything else (the caller then converts) */
static PyObject *py_plan_tuples(PyObject *self, PyObject *const *a, Py_ssize_t na) {
    vec x, v;
    PyObject *tx, *tv;
    (void)self;
    if (na != 2) { PyErr_SetString(PyExc_TypeError, "plan_tuples takes 2 arguments"); return NULL; }
    if (view(a[0], &x) != 1 || view(a[1], &v) != 1) Py_RETURN_NONE;
    tx = float_tuple(&x);
    if (tx == NULL) return NULL;
    tv = float_tuple(&v);
    if (tv == NULL) { Py_DECREF(tx); return NULL; }
    return Py_BuildValue("(NN)", tx, tv);
}

/* over_band(block, band, lo0, hi0): FastPlanner.reference's band of an overflowing platoon's vehicle on its
 * reference block (C-contiguous (6, n) doubles: stage times, v_ref, v_lo, v_hi, stop_ub, stop_env), in
 * place: v_lo = np.maximum(v_lo, v_ref - band), v_hi = np.minimum(v_hi, v_ref + band); returns
 * (max(lo0, v0 - band), min(hi0, v0 + band)) with v0 = v_ref[0] (Python's max / min) */
static PyObject *py_over_band(PyObject *self, PyObject *const *a, Py_ssize_t na) {
    PyArrayObject *B;
    double band, lo0, hi0, v0, *b, *vr, *vl, *vh;
    npy_intp n, k;
    (void)self;
    if (na != 4) { PyErr_SetString(PyExc_TypeError, "over_band takes 4 arguments"); return NULL; }
    if (!dbl(a[1], &band) || !dbl(a[2], &lo0) || !dbl(a[3], &hi0)) return NULL;
    if (!PyArray_Check(a[0])) Py_RETURN_NONE;
    B = (PyArrayObject *)a[0];
    if (PyArray_NDIM(B) != 2 || PyArray_DIM(B, 0) != 6 || PyArray_DIM(B, 1) < 1 || PyArray_TYPE(B) != NPY_DOUBLE
            || !PyArray_ISCARRAY(B) || !PyArray_ISNOTSWAPPED(B))
        Py_RETURN_NONE;
    n = PyArray_DIM(B, 1);
    b = (double *)PyArray_DATA(B);
    vr = b + n; vl = b + 2 * n; vh = b + 3 * n;
    for (k = 0; k < n; k++) {
        double lo = vr[k] - band, hi = vr[k] + band;
        vl[k] = NMAX(vl[k], lo);
        vh[k] = NMIN(vh[k], hi);
    }
    v0 = vr[0];
    return Py_BuildValue("(dd)", PMAX(lo0, v0 - band), PMIN(hi0, v0 + band));
}

/* gate_rows(raw, nl, cache, make) -> (gates, plan gates, fresh): FastPlanner._gates_of's loop over the
 * chain's ``nl`` rows of 6 doubles (48 bytes each of ``raw``): each row's entry (Gate, (stop line, number,
 * earliest crossing)) from ``cache`` (a dict by the row's bytes), else made (``make``: the Gate maker,
 * called with the row's six doubles as floats, the window number as int(number)); the tuple of Gates, the
 * tuple of plan gates and the dict of this call's entries by their rows' bytes. NULL with Python's error
 * where int(number) raises (NaN, inf) or ``make`` raises. */
static PyObject *py_gate_rows(PyObject *self, PyObject *const *a, Py_ssize_t na) {
    PyObject *fresh = NULL, *out = NULL, *pgs = NULL, *res = NULL;
    const char *raw;
    Py_ssize_t nl, k;
    (void)self;
    if (na != 4 || !PyBytes_Check(a[0]) || !PyDict_Check(a[2])) {
        PyErr_SetString(PyExc_TypeError, "gate_rows(raw bytes, nl, cache dict, make)");
        return NULL;
    }
    nl = PyLong_AsSsize_t(a[1]);
    if (nl == -1 && PyErr_Occurred()) return NULL;
    if (nl < 0 || PyBytes_GET_SIZE(a[0]) < 48 * nl) {
        PyErr_SetString(PyExc_ValueError, "gate_rows: raw holds fewer than nl rows");
        return NULL;
    }
    raw = PyBytes_AS_STRING(a[0]);
    if (!(fresh = PyDict_New()) || !(out = PyTuple_New(nl)) || !(pgs = PyTuple_New(nl))) goto done;
    for (k = 0; k < nl; k++) {
        PyObject *key = PyBytes_FromStringAndSize(raw + 48 * k, 48), *e;
        if (key == NULL) goto done;
        e = PyDict_GetItemWithError(a[2], key);
        if (e != NULL) {
            Py_INCREF(e);
        } else if (PyErr_Occurred()) {
            Py_DECREF(key);
            goto done;
        } else {
            double d[6];
            PyObject *f[6], *num, *g = NULL, *pg = NULL;
            int i, ok = 1;
            memcpy(d, raw + 48 * k, sizeof d);
            for (i = 0; i < 5; i++) if (!(f[i] = PyFloat_FromDouble(d[i]))) ok = 0;
            num = ok ? PyLong_FromDouble(d[5]) : NULL;
            if (num != NULL) {
                PyObject *args[6] = {f[0], f[1], f[2], f[3], f[4], num};
                g = PyObject_Vectorcall(a[3], args, 6, NULL);
                if (g != NULL) pg = PyTuple_Pack(3, f[0], num, f[1]);
            }
            e = (g != NULL && pg != NULL) ? PyTuple_Pack(2, g, pg) : NULL;
            for (i = 0; i < 5; i++) Py_XDECREF(f[i]);
            Py_XDECREF(num); Py_XDECREF(g); Py_XDECREF(pg);
            if (e == NULL) { Py_DECREF(key); goto done; }
        }
        if (PyDict_SetItem(fresh, key, e) < 0) { Py_DECREF(key); Py_DECREF(e); goto done; }
        Py_DECREF(key);
        Py_INCREF(PyTuple_GET_ITEM(e, 0));
        PyTuple_SET_ITEM(out, k, PyTuple_GET_ITEM(e, 0));
        Py_INCREF(PyTuple_GET_ITEM(e, 1));
        PyTuple_SET_ITEM(pgs, k, PyTuple_GET_ITEM(e, 1));
        Py_DECREF(e);
    }
    res = PyTuple_Pack(3, out, pgs, fresh);
done:
    Py_XDECREF(fresh); Py_XDECREF(out); Py_XDECREF(pgs);
    return res;
}

static PyMethodDef methods[] = {
    {"fill", (PyCFunction)(void (*)(void))py_fill, METH_FASTCALL, "mpc_glue.fill_py and warm_start_py"},
    {"predict", (PyCFunction)(void (*)(void))py_predict, METH_FASTCALL, "predict_leader's model branch"},
    {"safe_speed", (PyCFunction)(void (*)(void))py_safe_speed, METH_FASTCALL, "mpc_glue.safe_speed_py"},
    {"pairwise", (PyCFunction)(void (*)(void))py_pairwise, METH_FASTCALL, "np.add.reduce of a 1-D array"},
    {"plan_tuples", (PyCFunction)(void (*)(void))py_plan_tuples, METH_FASTCALL, "the command's plan tuples"},
    {"over_band", (PyCFunction)(void (*)(void))py_over_band, METH_FASTCALL, "FastPlanner.reference's overflow band"},
    {"gate_rows", (PyCFunction)(void (*)(void))py_gate_rows, METH_FASTCALL, "FastPlanner._gates_of's loop"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_mpc_glue", NULL, -1, methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__mpc_glue(void) {
    import_array();
    return PyModule_Create(&module);
}
