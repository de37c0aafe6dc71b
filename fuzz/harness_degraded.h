/*
 * harness_degraded.h: the properties of the degraded step (API(aci_step_degraded)), included by
 * harness_body.h after its helpers (mrmf_ctx, check_ok_outputs, expect_status). The rule checked is the
 * one the generated header states ("Degraded mode"): with m the number of consecutive non-OK periods and
 * h = u_hold if F > 0, else u_safe,
 *   m <= K: u = u_last;  K < m < K + Rh: u = u_last + (h - u_last) (m - K) / Rh;  K + Rh <= m <= K + Rh + H:
 *   u = h;  K + Rh + H < m < K + Rh + H + R: u = h + (u_safe - h) (m - K - Rh - H) / R;  then u = u_safe,
 * the state held and the diagnostics 0 on every non-OK status, u = 0 for a corrupted struct (K < 0,
 * Rh < 1, H < 0, R < 1, F < 0, K + Rh + H + R > 10^9, a non-finite u_last, u_hold or u_safe); on an OK step
 * u_last = u and, with F > 0, u_hold the low-pass step towards s = tau_F_hat / gear within u_max (between
 * the two; from s when u_hold was not finite), u_hold untouched with F = 0; the first valid sample
 * resuming from the held state, and bitwise the plain step while m = 0.
 *
 * Input layout of a degraded input (mode byte bit 2): one configuration byte after the parameters,
 *   bits 0-1  0, 1 the spec's configuration (degraded_init); 2 a short one, K in [0, 7], Rh in [1, 8],
 *             H in [0, 8], R in [1, 16], F in [0, 3], u_safe in [-u_max, u_max] (sometimes exactly
 *             +-u_max), so every phase is reached within the 64 steps of an input; 3 a corrupted struct
 *   bit 2     start with m anywhere in [-1, K + Rh + H + R] and u_last, u_hold in [-u_max, u_max] (a
 *             controller that was already degraded)
 * and per step one byte: bit 0 dg = NULL (ERR_NULL expected, out zeroed).
 */

/* |x| <= b for every joint's u_max of P */
static int within_u_max(const mrmf_ctx* c, const R* v)
{
    int j;
    for (j = 0; j < MRMF_N_JOINTS; ++j) {
        if (!(fabs((double)v[j]) <= (double)c->P.v[mrmf_p_u_max[j]])) {
            return 0;
        }
    }
    return 1;
}

/* the header's "corrupted struct" test: u = 0 on a non-OK status */
static int dg_corrupt(const API(degraded)* dg)
{
    long K = dg->hold_periods, Rp = dg->ramp_periods, Rh = dg->holding_ramp_periods, H = dg->holding_periods;
    return K < 0 || Rp < 1 || Rh < 1 || H < 0 || dg->holding_filter_periods < 0 || K > 1000000000L - Rp ||
           Rh > 1000000000L - (K + Rp) || H > 1000000000L - (K + Rp) - Rh || !all_finite(dg->u_last, MRMF_N_U) ||
           !all_finite(dg->u_hold, MRMF_N_U) || !all_finite(dg->u_safe, MRMF_N_U);
}

/* K + Rh + H + R: where m saturates (the safe state) */
static long dg_end(const API(degraded)* dg)
{
    return dg->hold_periods + dg->holding_ramp_periods + dg->holding_periods + dg->ramp_periods;
}

/* u_max of joint j as a value in [-u_max, u_max], exactly +-u_max for b % 8 in {0, 1} */
static R dg_torque(const mrmf_ctx* c, mrmf_reader* rd, int j)
{
    unsigned b = mrmf_u8(rd);
    double umax = (double)c->P.v[mrmf_p_u_max[j]];
    if (b % 8u < 2u) {
        return (R)((b % 8u == 0u) ? umax : -umax);
    }
    return (R)clampsym(mrmf_sym(rd, umax), umax);
}

static void dg_configure(mrmf_ctx* c, mrmf_reader* rd, API(degraded)* dg)
{
    unsigned b = mrmf_u8(rd);
    int j;
    API(degraded_init)(dg);
    if ((b & 3u) == 2u) {
        dg->hold_periods = (long)(mrmf_u8(rd) % 8u);
        dg->holding_ramp_periods = 1L + (long)(mrmf_u8(rd) % 8u);
        dg->holding_periods = (long)(mrmf_u8(rd) % 9u);
        dg->ramp_periods = 1L + (long)(mrmf_u8(rd) % 16u);
        dg->holding_filter_periods = (long)(mrmf_u8(rd) % 4u);
        for (j = 0; j < MRMF_N_JOINTS; ++j) {
            dg->u_safe[j] = dg_torque(c, rd, j);
            dg->u_last[j] = dg->u_safe[j];
            dg->u_hold[j] = dg->u_safe[j];
        }
    } else if ((b & 3u) == 3u) {
        switch (mrmf_u8(rd) % 10u) {
        case 0u: dg->hold_periods = -1L - (long)mrmf_u8(rd); break;
        case 1u: dg->ramp_periods = -(long)mrmf_u8(rd); break;
        case 2u: dg->hold_periods = 1000000000L; break;
        case 3u: dg->u_last[mrmf_u8(rd) % (unsigned)MRMF_N_U] = special_value(rd, 4u + mrmf_u8(rd) % 2u); break;
        case 4u: dg->holding_ramp_periods = -(long)mrmf_u8(rd); break;
        case 5u: dg->holding_periods = -1L - (long)mrmf_u8(rd); break;
        case 6u: dg->holding_periods = 1000000000L; break;
        case 7u: dg->holding_filter_periods = -1L - (long)mrmf_u8(rd); break;
        case 8u: dg->u_hold[mrmf_u8(rd) % (unsigned)MRMF_N_U] = special_value(rd, 4u + mrmf_u8(rd) % 2u); break;
        default: dg->u_safe[mrmf_u8(rd) % (unsigned)MRMF_N_U] = special_value(rd, 4u + mrmf_u8(rd) % 2u); break;
        }
    }
    if ((b & 4u) && !dg_corrupt(dg)) {
        dg->n_bad = (long)(mrmf_u16(rd) % (unsigned)(dg_end(dg) + 2L)) - 1L;
        for (j = 0; j < MRMF_N_JOINTS; ++j) {
            dg->u_last[j] = dg_torque(c, rd, j);
            dg->u_hold[j] = dg_torque(c, rd, j);
        }
    }
}

/* u on the line from a to b at k of n periods: within a few roundings of the real-number value and between
 * a and b (the library keeps its ramps between their end points, so |u| <= max(|a|, |b|) exactly) */
static int dg_on_ramp(double u, double a, double b, long k, long n)
{
    /* three roundings of R (difference, fraction, product-sum) on values of at most max|.| */
    double expect = a + (b - a) * ((double)k / (double)n);
    double tol = 4.0 * (double)R_EPS * fmax(fabs(a), fabs(b)) + (double)R_MIN;
    return fabs(u - expect) <= tol && u >= fmin(a, b) && u <= fmax(a, b);
}

/* The torque of the rule for m periods, checked against out (exact for the holds and the safe state; in
 * the ramps on their line and between their end points). */
static void dg_check_rule(const mrmf_ctx* c, const API(degraded)* was, long m, const char* what)
{
    long K = was->hold_periods, Rh = was->holding_ramp_periods, H = was->holding_periods, Rp = was->ramp_periods;
    int j;
    for (j = 0; j < MRMF_N_U; ++j) {
        double u = (double)c->O.v[j], last = (double)was->u_last[j], safe = (double)was->u_safe[j];
        double hold = was->holding_filter_periods > 0 ? (double)was->u_hold[j] : safe;
        if (m <= K) {
            ++mrmf_stats.degraded_phase[0];
            MRMF_CHECK(u == last, "%s: hold (m = %ld <= K = %ld): u_%d = %g, not u_last = %g", what, m, K, j + 1,
                       u, last);
        } else if (m < K + Rh) {
            ++mrmf_stats.degraded_phase[1];
            MRMF_CHECK(dg_on_ramp(u, last, hold, m - K, Rh), "%s: ramp to the holding torque (m = %ld, K = %ld, "
                       "Rh = %ld): u_%d = %g, not on the line from u_last = %g to %g", what, m, K, Rh, j + 1, u, last,
                       hold);
        } else if (m <= K + Rh + H) {
            ++mrmf_stats.degraded_phase[2];
            MRMF_CHECK(u == hold, "%s: holding torque (m = %ld in [K + Rh, K + Rh + H] = [%ld, %ld]): u_%d = %g, "
                       "not %g", what, m, K + Rh, K + Rh + H, j + 1, u, hold);
        } else if (m < K + Rh + H + Rp) {
            ++mrmf_stats.degraded_phase[1];
            MRMF_CHECK(dg_on_ramp(u, hold, safe, m - (K + Rh + H), Rp), "%s: ramp to the safe torque (m = %ld, "
                       "K + Rh + H = %ld, R = %ld): u_%d = %g, not on the line from %g to u_safe = %g", what, m,
                       K + Rh + H, Rp, j + 1, u, hold, safe);
        } else {
            ++mrmf_stats.degraded_phase[3];
            MRMF_CHECK(u == safe, "%s: safe state (m = %ld >= K + Rh + H + R = %ld): u_%d = %g, not u_safe = %g",
                       what, m, K + Rh + H + Rp, j + 1, u, safe);
        }
    }
}

/* u_hold after an OK step: unchanged with F <= 0, else the step of the low-pass towards the sample
 * s = tau_F_hat / gear within u_max (from s when it was not finite), between the two and within u_max */
static void dg_check_holding(const mrmf_ctx* c, const API(degraded)* was, const API(degraded)* dg,
                             const char* what)
{
    long F = was->holding_filter_periods;
    int j;
    if (F <= 0) {
        MRMF_CHECK(memcmp(was->u_hold, dg->u_hold, sizeof dg->u_hold) == 0, "%s: F = %ld but u_hold changed", what,
                   F);
        return;
    }
    for (j = 0; j < MRMF_N_JOINTS; ++j) {
        double umax = (double)c->P.v[mrmf_p_u_max[j]];
        double s = (double)c->O.v[mrmf_out_tau_F_hat[j]] / (double)c->P.v[mrmf_p_gear[j]];
        double h;
        double got = (double)dg->u_hold[j];
        double expect, tol;
        s = s > umax ? umax : (s < -umax ? -umax : s);
        /* a non-finite u_hold restarts from the clamped sample (the header; found by the campaign: the check
         * restarted from the unclamped one) */
        h = all_finite(&was->u_hold[j], 1) ? (double)was->u_hold[j] : s;
        /* the sample within one rounding of R of tau/gear, then a difference, a quotient and a sum */
        expect = h + (s - h) / (double)F;
        tol = 8.0 * (double)R_EPS * fmax(fabs(h), fabs(s)) + (double)R_MIN;
        ++mrmf_stats.holding_updates;
        MRMF_CHECK(fabs(got - expect) <= tol && got >= fmin(h, s) - tol && got <= fmax(h, s) + tol &&
                   fabs(got) <= fmax(umax, fabs(h)), "%s: u_hold_%d = %g after an OK step, expected %g (from %g "
                   "towards %g, F = %ld, |u_hold| <= max(u_max = %g, |u_hold| before))", what, j + 1, got, expect, h,
                   s, F, umax);
    }
}

/* One degraded step with the header's expectations; returns the status. */
static int checked_degraded_step(mrmf_ctx* c, API(degraded)* dg, mrmf_reader* rd, int in_rng)
{
    const char* what = "step_degraded";
    API(state) before = c->S;
    API(state) plain_S = c->S;
    API(output) plain_O;
    API(degraded) was = *dg;
    int finite_in = all_finite(c->M.v, MRMF_N_MEAS) && all_finite(c->Rf.v, MRMF_N_REF);
    int finite_state = all_finite(c->S.v, MRMF_N_STATE);
    int resume = (dg->n_bad != 0);
    int plain_status = 0;
    int status;
    if (mrmf_u8(rd) & 1u) {
        fill(c->O.v, MRMF_N_OUTPUT, (R)7);
        status = API(aci_step_degraded)(&c->P, &c->S, &c->M, &c->Rf, NULL, &c->O);
        ++mrmf_stats.null_calls;
        MRMF_CHECK(status == K(ERR_NULL) && all_zero(c->O.v, MRMF_N_OUTPUT), "%s: dg NULL gave status %d", what,
                   status);
        MRMF_CHECK(memcmp(&before, &c->S, sizeof before) == 0 && memcmp(&was, dg, sizeof was) == 0,
                   "%s: dg NULL changed the state or the degraded struct", what);
    }
    if (!resume) { /* m = 0: the plain step on a copy is the reference */
        plain_status = API(aci_step)(&c->P, &plain_S, &c->M, &c->Rf, &plain_O);
    }
    fill(c->O.v, MRMF_N_OUTPUT, (R)7);
    status = API(aci_step_degraded)(&c->P, &c->S, &c->M, &c->Rf, dg, &c->O);
    ++mrmf_stats.step_status[(status >= 0 && status < 7) ? status : 7];
    ++mrmf_stats.degraded_steps[IS_F32];
    expect_status(c, status, finite_in, finite_state, in_rng, resume, what);
    if (!resume) {
        MRMF_CHECK(status == plain_status, "%s: m = 0 but status %d, the plain step's %d", what, status,
                   plain_status);
    }
    if (status == K(OK)) {
        check_ok_outputs(c, what);
        MRMF_CHECK(dg->n_bad == 0 && memcmp(dg->u_last, c->O.v, sizeof dg->u_last) == 0,
                   "%s: OK did not reset m (%ld) or record u_last", what, dg->n_bad);
        dg_check_holding(c, &was, dg, what);
        if (!resume) {
            MRMF_CHECK(memcmp(&plain_S, &c->S, sizeof plain_S) == 0 && memcmp(&plain_O, &c->O, sizeof plain_O) == 0,
                       "%s: m = 0 and OK, but the state or out differ from the plain step's", what);
        }
        if (!in_rng) {
            c->clean = 0;
        }
        return status;
    }
    MRMF_CHECK(memcmp(&before, &c->S, sizeof before) == 0, "%s: status %d changed the state", what, status);
    MRMF_CHECK(all_finite(c->O.v, MRMF_N_U), "%s: status %d gave a non-finite u", what, status);
    MRMF_CHECK(all_zero(c->O.v + MRMF_N_U, MRMF_N_OUTPUT - MRMF_N_U), "%s: status %d: diagnostics not 0", what,
               status);
    if (dg_corrupt(&was)) {
        ++mrmf_stats.degraded_phase[4];
        MRMF_CHECK(all_zero(c->O.v, MRMF_N_U) && memcmp(&was, dg, sizeof was) == 0,
                   "%s: corrupted degraded struct: u not 0 or the struct changed", what);
    } else {
        long end = dg_end(&was);
        long m = was.n_bad < 0 ? 1L : (was.n_bad < end ? was.n_bad + 1L : end);
        MRMF_CHECK(dg->n_bad == m, "%s: m = %ld after m = %ld (K + Rh + H + R = %ld)", what, dg->n_bad, was.n_bad,
                   end);
        MRMF_CHECK(memcmp(was.u_hold, dg->u_hold, sizeof dg->u_hold) == 0, "%s: status %d changed u_hold", what,
                   status);
        dg_check_rule(c, &was, m, what);
        if (within_u_max(c, was.u_last) && within_u_max(c, was.u_hold) && within_u_max(c, was.u_safe)) {
            MRMF_CHECK(within_u_max(c, c->O.v), "%s: |u| > u_max with u_last, u_hold and u_safe within u_max",
                       what);
        }
    }
    return status;
}
