/* SUMO's safe speed over the MPC's plan in C (mpc_traffic.net_clip's stage loop, issue 29 S1), compiled
 * after mpc_leader.c into the same ``_mpc_reference`` extension (its PMIN / PMAX and dbl). Operation by
 * operation the Python of mpc_traffic.net_clip / turn_cap_mps and of cosim/sim/sumo_cf.py
 * (free_speed_mps, idm_speed_mps, idm_free_mps, idm_free_speed_mps): the same order of floating-point
 * operations, Python's min(a, b) / max(a, b) as PMIN / PMAX, x ** 4.0 as the C library's pow (the
 * module is built with -fno-builtin -ffp-contract=off), so the clipped plan is the same doubles
 * (tests/test_net_clip_fast.py). Speeds [m/s], distances and gaps [m], accelerations [m/s^2], times [s]. */

#define CLIP_IDM_EPS 1e-6           /* sumo_cf._EPS */
#define CLIP_IDM_STEPPING_S 0.25    /* sumo_cf.IDM_STEPPING_S */
#define CLIP_IDM_DELTA 4.0          /* sumo_cf.IDM_DELTA */

/* sumo_cf.idm_speed_mps: MSCFModel_IDM::_v with respectMinGap */
static double cf_idm_speed(double v_mps, double gap_m, double v_leader_mps, double v0_mps, double accel,
                           double decel, double tau_s, double min_gap_m, double dt_s) {
    int it = (int)(dt_s / CLIP_IDM_STEPPING_S + 0.5), i;
    double two_sqrt_ab, v = v_mps, gap = gap_m, s, acc;
    if (it < 1) it = 1;
    two_sqrt_ab = 2.0 * sqrt(accel * decel);
    for (i = 0; i < it; i++) {
        s = PMAX(0.0, v * tau_s + v * (v - v_leader_mps) / two_sqrt_ab) + min_gap_m;
        gap = PMAX(CLIP_IDM_EPS, gap);
        acc = accel * (1.0 - pow(v / PMAX(CLIP_IDM_EPS, v0_mps), CLIP_IDM_DELTA) - (s * s) / (gap * gap));
        v = PMAX(0.0, v + acc * dt_s / (double)it);
        gap -= PMAX(0.0, (v - v_leader_mps) * dt_s / (double)it);
    }
    return PMAX(0.0, v);
}

/* sumo_cf.idm_free_mps */
static double cf_idm_free(double v_mps, double v0_mps, double accel, double decel, double tau_s, double dt_s) {
    if (v_mps > v0_mps) return v0_mps;
    return cf_idm_speed(v_mps, 1.0e6, v0_mps, v0_mps, accel, decel, tau_s, 0.0, dt_s);
}

static int clip_bad;                /* set where Python's math.floor would raise (y infinite) */

/* sumo_cf.free_speed_mps: MSCFModel::freeSpeed (y_full is Python's int: exact in a double here) */
static double cf_free_speed(double dist_m, double target_mps, double decel, double dt_s) {
    double v = target_mps * dt_s, b, y, y_full, exact_gap;
    if (dist_m < v) return target_mps;
    b = decel * dt_s * dt_s;
    y = PMAX(0.0, ((sqrt((b + 2.0 * v) * (b + 2.0 * v) + 8.0 * b * dist_m) - b) * 0.5 - v) / b);
    if (!isfinite(y)) clip_bad = 1;
    y_full = floor(y);
    exact_gap = (y_full * y_full + y_full) * 0.5 * b + y_full * v + (y > y_full ? v : 0.0);
    return PMAX(0.0, dist_m - exact_gap) / (y_full + 1.0) / dt_s + y_full * decel * dt_s + target_mps;
}

/* sumo_cf.idm_free_speed_mps: MSCFModel_IDM::freeSpeed */
static double cf_idm_free_speed(double v_mps, double dist_m, double target_mps, double v0_mps, double accel,
                                double decel, double tau_s, double dt_s) {
    double sec_gap = PMAX(0.0, target_mps * tau_s + target_mps * target_mps / (2.0 * sqrt(accel * decel))), v;
    if (v_mps <= target_mps)
        v = cf_idm_speed(v_mps, 1.0e6, target_mps, v0_mps, accel, decel, tau_s, 0.0, dt_s);
    else
        v = cf_idm_speed(v_mps, PMAX(dist_m, sec_gap), 0.0, v0_mps, accel, decel, tau_s, 0.0, dt_s);
    return dist_m < sec_gap ? PMIN(v, target_mps) : v;
}

/* the stage loop of net_clip; v (n speeds, stride sv bytes), lead (leader_s, >= n entries, stride sl,
 * or NULL: no leader or no IDM). P: idm, turn, dt, a, b, v0, tau, min gap, length, v start, leader
 * speed, next link, next lane length, next lane speed, after lane speed. Under Krauss first
 * net_clip's exact early exit (0, nothing written). Else writes s_out, v_out; returns
 * bit 0 = an IDM cut, bit 1 = a turn cut (Python's by_idm, by_turn), or -1 where the Python raises
 * (the caller then runs it). Callers pass dt > 0, b > 0 and, with IDM, a > 0 (Python divides by them). */
static int clip_stages(int n, const char *v, Py_ssize_t sv, const char *lead, Py_ssize_t sl, const double *P,
                       double *s_out, double *v_out) {
    const int idm = P[0] != 0.0, turn = P[1] != 0.0;
    const double dt = P[2], a = P[3], b = P[4], v0 = P[5], tau = P[6], mg = P[7], len = P[8];
    const double v_lead0 = P[10], link = P[11], lane_len = P[12], lane_mps = P[13], after_mps = P[14];
    double s_prev = 0.0, v_prev = P[9];
    int k, j, by_idm = 0, by_turn = 0;
    clip_bad = 0;
    if (!idm && dt > 0.0 && b >= 0.0) {
        /* net_clip's early exit: no speed above the slower lane's (np.max: a NaN never exits) */
        double top = -INFINITY;
        for (k = 0; k < n; k++) {
            const double vk = *(const double *)(v + k * sv);
            if (isnan(vk)) { top = NAN; break; }
            if (vk > top) top = vk;
        }
        if (top <= PMIN(lane_mps, after_mps)) return 0;
    }
    for (k = 0; k < n; k++) {
        const double vk = *(const double *)(v + k * sv);
        double cap = INFINITY, v_new;
        if (idm) {
            cap = cf_idm_free(v_prev, v0, a, b, tau, dt);
            if (lead) {
                const double lk = *(const double *)(lead + k * sl);
                const double gap = lk - len - s_prev;
                const double v_l = k == 0 ? v_lead0 : (lk - *(const double *)(lead + (k - 1) * sl)) / dt;
                cap = PMIN(cap, cf_idm_speed(v_prev, gap, PMAX(v_l, 0.0), v0, a, b, tau, mg, dt));
            }
            by_idm = by_idm || vk > PMAX(cap, v_prev - b * dt) + 1e-9;
        }
        if (turn) {
            const double d_m = link - s_prev, d_after_m = d_m + lane_len;
            double cap_t = INFINITY, dist[2], lanes[2];
            int m;
            if (d_after_m <= 0.0) {
                m = 1; dist[0] = d_after_m; lanes[0] = after_mps;
            } else {
                m = 2; dist[0] = d_m; lanes[0] = lane_mps; dist[1] = d_after_m; lanes[1] = after_mps;
            }
            for (j = 0; j < m; j++) {
                double c;
                if (!(isfinite(lanes[j]) && isfinite(dist[j]))) continue;
                if (idm)
                    c = dist[j] <= 0.0 ? lanes[j] : cf_idm_free_speed(v_prev, dist[j], lanes[j], v0, a, b, tau, dt);
                else
                    c = dist[j] <= 0.0 ? lanes[j] : cf_free_speed(dist[j], lanes[j], b, dt);
                cap_t = PMIN(cap_t, c);
            }
            by_turn = by_turn || vk > PMAX(cap_t, v_prev - b * dt) + 1e-9;
            cap = PMIN(cap, cap_t);
        }
        v_new = PMIN(vk, PMAX(cap, v_prev - b * dt));
        s_prev = s_prev + v_new * dt;
        v_prev = v_new;
        s_out[k] = s_prev;
        v_out[k] = v_new;
    }
    return clip_bad ? -1 : by_idm | (by_turn << 1);
}

/* a 1-D buffer of doubles, any stride, read only */
static int dvec(PyObject *o, Py_buffer *v) {
    if (PyObject_GetBuffer(o, v, PyBUF_RECORDS_RO) < 0) return 0;
    if (v->ndim != 1 || v->itemsize != (Py_ssize_t)sizeof(double) || !v->format || strcmp(v->format, "d") != 0) {
        PyBuffer_Release(v);
        PyErr_SetString(PyExc_ValueError, "a 1-D array of doubles");
        return 0;
    }
    return 1;
}

/* net_clip(v, lead_or_None, idm, turn, dt, a, b, v0, tau, min_gap, length, v_start, v_leader, next_link,
 *          next_lane_length, next_lane_speed, after_lane_speed, out) -> flags (bit 0 IDM, bit 1 turn; -1:
 *          run the Python):
 * ``out`` (>= 2 n doubles, contiguous) gets the clipped positions [0, n) and speeds [n, 2 n). */
static PyObject *py_net_clip(PyObject *self, PyObject *const *a, Py_ssize_t na) {
    Py_buffer V, LD, O;
    double P[15];
    int j, n, flags, has_lead;
    (void)self;
    if (na != 18) { PyErr_SetString(PyExc_TypeError, "net_clip takes 18 arguments"); return NULL; }
    P[0] = (double)PyObject_IsTrue(a[2]);
    P[1] = (double)PyObject_IsTrue(a[3]);
    if (PyErr_Occurred()) return NULL;
    for (j = 2; j < 15; j++) if (!dbl(a[j + 2], &P[j])) return NULL;
    if (!dvec(a[0], &V)) return NULL;
    n = (int)V.shape[0];
    has_lead = a[1] != Py_None;
    if (has_lead) {
        if (!dvec(a[1], &LD)) { PyBuffer_Release(&V); return NULL; }
        if (LD.shape[0] < n) {
            PyBuffer_Release(&V); PyBuffer_Release(&LD);
            PyErr_SetString(PyExc_ValueError, "leader positions shorter than the plan");
            return NULL;
        }
    }
    if (!buf(a[17], &O, 2 * (Py_ssize_t)n)) {
        PyBuffer_Release(&V);
        if (has_lead) PyBuffer_Release(&LD);
        return NULL;
    }
    flags = clip_stages(n, (const char *)V.buf, V.strides[0], has_lead ? (const char *)LD.buf : NULL,
                        has_lead ? LD.strides[0] : 0, P, (double *)O.buf, (double *)O.buf + n);
    PyBuffer_Release(&V);
    if (has_lead) PyBuffer_Release(&LD);
    PyBuffer_Release(&O);
    return PyLong_FromLong(flags);
}
