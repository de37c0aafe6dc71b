/*
 * harness_body.h: the fuzz properties of the generated controller, instantiated once per precision by
 * harness_f64.c and harness_f32.c, which define before including it:
 *   R            the real type (double, float)
 *   API(name)    the generated function/type name (mrm_##name, mrm_f32_##name)
 *   K(name)      the generated macro/enum name (MRM_##name, MRM_F32_##name)
 *   HNAME        the entry point (mrm_fuzz_f64, mrm_fuzz_f32), HLONG the long-run entry
 *   R_MAX, R_MIN the largest finite and the smallest normal value; R_SUBNORMAL_BITS mantissa bits;
 *                R_EPS the machine epsilon
 *   R_MAX_EXP10  the largest power of ten below R_MAX
 *   FMIN, FMAX   fmin/fmax of R; IS_F32 1 for the float build
 *
 * The input contract checked here is the one in the generated header and docs/reliability.md
 * (source: mrm_codegen/backends/contract.py). Every violation aborts (libFuzzer saves the input).
 *
 * Input layout (an exhausted input reads as zeros):
 *   mode byte      bits 0-1: 0 the spec's parameters, 1 parameters scaled by 2^[-2, 2], 2 parameters at
 *                  their validated single-field bounds (FLT_MIN, FLT_MAX, 0), 3 an invalid parameter;
 *                  bit 2: every step through aci_step_degraded (harness_degraded.h: its own bytes);
 *                  bits 3 and 4 both set, bit 2 clear: every step through aci_step_prepared after
 *                  aci_prepare, with parameters changed between steps (harness_prepared.h: its own bytes)
 *   steps byte     1 + b % 64 samples, the state carried from one call to the next
 *   first sample   (as below, in range) for init
 *   per sample     control byte (kind of sample, out-of-contract event, special call), coupling
 *                  bytes, values (16 bits each, mapped onto the physical range), injected value
 */
#include <math.h>

#include "harness_common.h"
#include "mrm_fuzz_tables.h"

/* the tables are for this generated code */
typedef char API(fuzz_sizes_match)[(K(N_PARAMS) == MRMF_N_PARAMS && K(N_STATE) == MRMF_N_STATE &&
                                    K(N_MEAS) == MRMF_N_MEAS && K(N_REF) == MRMF_N_REF &&
                                    K(N_U) == MRMF_N_U && K(N_OUTPUT) == MRMF_N_OUTPUT) ? 1 : -1];

/* Fixed finding (docs/reliability.md, "Findings"): in float, atanf(c_F tau_clamp) rounded up to
 * fl(pi/2) > pi/2 once c_F tau_clamp was above about 4e7, and the torque estimate (13) flipped sign. The
 * clamp limit is now capped at pi/2 - 2^-13 (symbolic.compliance.TAN_ARG_MAX) and the spec validation
 * bounds c_F tau_clamp <= 8000, so the torque-estimate properties are checked for every product; a
 * smaller value here would exempt large products again. */
#ifndef MRMF_KNOWN_F32_TAN_PRODUCT
#define MRMF_KNOWN_F32_TAN_PRODUCT 1.0e300
#endif
/* Fixed finding (docs/reliability.md): check_params accepted divisor parameters whose products
 * underflow (gear = I_m = FLT_MAX: 1/B_i with B_i = (1/gear)(1/I_m) = 0 divided by zero). check_params
 * now requires every divisor and guard parameter in [2^-40, 2^40] (backends.contract.DIVISOR_RANGE), so
 * parameters anywhere check_params accepts are fuzzed (1); 0 keeps them spec-valid. */
#ifndef MRMF_API_ONLY_PARAMS
#define MRMF_API_ONLY_PARAMS 1
#endif
/* finite component inputs are drawn in [-MRMF_BROAD, MRMF_BROAD] (the component laws do not check) */
#define MRMF_BROAD 1.0e3

typedef long long int mrmf_int;

typedef struct {
    API(params) P;
    API(state) S;
    API(meas) M;
    API(ref) Rf;
    API(output) O;
    int params_valid; /* check_params must accept P */
    int spec_valid;   /* P passes the spec validation's checks (single-field and cross-field) */
    int changed;      /* the last params element set_params changed, or -1 */
    int nominal;      /* P are the spec's values */
    int clean;        /* the state comes from init and in-range samples only */
    int long_run;     /* in-range samples only: no injections, no special calls */
    double prev_meas[MRMF_N_MEAS];
    double prev_ref[MRMF_N_REF];
} mrmf_ctx;

static int all_finite(const R* v, int n)
{
    int k;
    for (k = 0; k < n; ++k) {
        if (!isfinite(v[k])) {
            return 0;
        }
    }
    return 1;
}

static int all_zero(const R* v, int n)
{
    int k;
    for (k = 0; k < n; ++k) {
        if (v[k] != (R)0) {
            return 0;
        }
    }
    return 1;
}

static void fill(R* v, int n, R x)
{
    int k;
    for (k = 0; k < n; ++k) {
        v[k] = x;
    }
}

static double clampsym(double x, double b)
{
    return x > b ? b : (x < -b ? -b : x);
}

static double param(const mrmf_ctx* c, int k)
{
    return (double)c->P.v[k];
}

static double bound(const mrmf_ctx* c, const double* scale, const int* per, int k)
{
    return scale[k] * (per[k] < 0 ? 1.0 : fabs(param(c, per[k])));
}

/* |x| <= bound, allowing the rounding of a value at the bound to the precision R */
static int in_range(const mrmf_ctx* c)
{
    const double tol = 1.0 + 4.0 * (double)R_EPS;
    int k;
    for (k = 0; k < MRMF_N_MEAS; ++k) {
        if (!(fabs((double)c->M.v[k]) <= tol * bound(c, mrmf_meas_scale, mrmf_meas_per, k))) {
            return 0;
        }
    }
    for (k = 0; k < MRMF_N_REF; ++k) {
        if (!(fabs((double)c->Rf.v[k]) <= tol * bound(c, mrmf_ref_scale, mrmf_ref_per, k))) {
            return 0;
        }
    }
    return 1;
}

/* the torsion range where the tan of (13) is not clamped, at most 1 rad */
static double torsion_scale(const mrmf_ctx* c, int j)
{
    double cf = param(c, mrmf_p_c_F[j]);
    double den = cf * param(c, mrmf_p_e_F10[j]);
    double t = (den > 0.0) ? 2.0 * atan(cf * param(c, mrmf_p_tau_clamp[j])) / den : 1.0;
    return (t > 0.0 && t < 1.0) ? t : 1.0;
}

static int in_flt_range(double x)
{
    return x >= 1.17549435e-38 && x <= 3.40282347e+38;
}

/* The spec validation's checks on the values that reach the params struct (mrm_codegen/spec/loader.py):
 * sign class, float32 magnitude range, and the products and the Nyquist bound of _check_physics. */
static int spec_valid(const mrmf_ctx* c)
{
    int k, j;
    double T = param(c, 0);
    for (k = 0; k < MRMF_N_PARAMS; ++k) {
        double v = param(c, k);
        if (!isfinite(v) || (v != 0.0 && !in_flt_range(fabs(v)))) {
            return 0;
        }
        if ((mrmf_param_kind[k] == 2u && !(v > 0.0)) || (mrmf_param_kind[k] == 1u && !(v >= 0.0))) {
            return 0;
        }
    }
    for (j = 0; j < MRMF_N_JOINTS; ++j) {
        double g = param(c, mrmf_p_gamma_p[j]);
        if (!in_flt_range(param(c, mrmf_p_motor_inertia[j]) * param(c, mrmf_p_gear[j])) ||
            !in_flt_range(param(c, mrmf_p_c_F[j]) * param(c, mrmf_p_e_F10[j])) ||
            !in_flt_range(param(c, mrmf_p_c_W[j]) * param(c, mrmf_p_e_W10[j])) || !in_flt_range(2.0 * g * g) ||
            !(param(c, mrmf_p_velocity_filter_hz[j]) < 0.5 / T) || !(param(c, mrmf_p_ldot_filter_hz[j]) < 0.5 / T)) {
            return 0;
        }
    }
    return 1;
}

/* kind 1: uniform in the range; 0, 2: a small move from the previous sample; 3: up to 1000 x the range */
static void sample(mrmf_ctx* c, mrmf_reader* rd, unsigned kind, int first)
{
    int j, f;
    for (j = 0; j < MRMF_N_JOINTS; ++j) {
        for (f = 0; f < 3; ++f) {
            int k = 3 * j + f;
            double b = bound(c, mrmf_ref_scale, mrmf_ref_per, k);
            double x;
            if (kind == 3u) {
                x = mrmf_sym(rd, 1.0e3 * b);
            } else if (kind == 1u || first) {
                x = mrmf_sym(rd, b);
            } else {
                x = clampsym(c->prev_ref[k] + mrmf_sym(rd, 0.02 * b), b);
            }
            c->prev_ref[k] = x;
            c->Rf.v[k] = (R)x;
        }
    }
    for (j = 0; j < MRMF_N_JOINTS; ++j) {
        unsigned cpl = mrmf_u8(rd);
        for (f = 0; f < 3; ++f) {
            int k = 3 * j + f;
            double b = bound(c, mrmf_meas_scale, mrmf_meas_per, k);
            double x;
            if (kind == 3u) {
                x = mrmf_sym(rd, 1.0e3 * b);
            } else if (kind == 1u || first) {
                x = mrmf_sym(rd, b);
            } else {
                x = clampsym(c->prev_meas[k] + mrmf_sym(rd, 0.02 * b), b);
            }
            if (kind != 3u && f == 0 && (cpl & 1u)) { /* tracking: q_link near q_d */
                x = clampsym((double)c->Rf.v[3 * j] + mrmf_sym(rd, 0.05), b);
            }
            if (kind != 3u && f == 1 && (cpl & 2u)) { /* encoders consistent with a small torsion */
                x = clampsym(param(c, mrmf_p_gear[j]) * ((double)c->M.v[3 * j] + mrmf_sym(rd, torsion_scale(c, j))), b);
            }
            c->prev_meas[k] = x;
            c->M.v[k] = (R)x;
        }
    }
}

/* NaN, +-inf, huge or subnormal value for injection kind 4..7 */
static R special_value(mrmf_reader* rd, unsigned inj)
{
    unsigned b = mrmf_u8(rd);
    R sign = (b & 1u) ? (R)-1 : (R)1;
    switch (inj) {
    case 4u: return (R)NAN;
    case 5u: return sign * (R)INFINITY;
    case 6u:
        if (b & 2u) {
            return sign * (R)((double)R_MAX * (0.5 + 0.5 * mrmf_unit(rd)));
        }
        return sign * (R)pow(10.0, (double)(mrmf_u8(rd) % (unsigned)(R_MAX_EXP10 + 1)));
    default: return sign * (R)ldexp((double)R_MIN, -(int)(1u + mrmf_u8(rd) % (unsigned)R_SUBNORMAL_BITS));
    }
}

static void check_ok_outputs(const mrmf_ctx* c, const char* what)
{
    int j;
    double frac = (mrmf_selftest() == 1) ? 0.5 : 1.0;
    MRMF_CHECK(all_finite(c->O.v, MRMF_N_OUTPUT), "%s: OK with a non-finite output", what);
    MRMF_CHECK(all_finite(c->S.v, MRMF_N_STATE), "%s: OK with a non-finite state", what);
    for (j = 0; j < MRMF_N_JOINTS; ++j) {
        R umax = c->P.v[mrmf_p_u_max[j]];
        R u = c->O.v[j];
        R unsat = c->O.v[mrmf_out_u_unsat[j]];
        double tau = (double)c->O.v[mrmf_out_tau_F_hat[j]];
        double clampv = param(c, mrmf_p_tau_clamp[j]);
        MRMF_CHECK(fabs((double)u) <= frac * (double)umax, "%s: |u_%d| = |%g| > %su_max = %g", what, j + 1,
                   (double)u, frac < 1.0 ? "(self-test) 0.5 " : "", frac * (double)umax);
        MRMF_CHECK(u == FMIN(umax, FMAX(unsat, -umax)), "%s: u_%d = %g is not the saturation of u_unsat = %g",
                   what, j + 1, (double)u, (double)unsat);
        if (c->spec_valid && (!IS_F32 || param(c, mrmf_p_c_F[j]) * clampv <= MRMF_KNOWN_F32_TAN_PRODUCT)) {
            MRMF_CHECK(fabs(tau) <= 2.0 * clampv, "%s: |tau_F_hat_%d| = %g > 2 tau_clamp = %g", what, j + 1, tau,
                       2.0 * clampv);
        }
    }
}

/* The status the contract expects, by priority: ERR_PARAMS, ERR_INPUT, ERR_STATE; OK for an in-contract
 * sample (the spec's parameters, a clean history, in range); OK or ERR_RESULT otherwise. resume: the
 * degraded step re-seeds part of a non-finite state, so ERR_STATE, OK and ERR_RESULT are all possible. */
static void expect_status(const mrmf_ctx* c, int status, int finite_in, int finite_state, int in_rng, int resume,
                          const char* what)
{
    if (!c->params_valid) {
        MRMF_CHECK(status == K(ERR_PARAMS), "%s: invalid params gave status %d", what, status);
    } else if (!finite_in) {
        MRMF_CHECK(status == K(ERR_INPUT), "%s: non-finite meas/ref gave status %d", what, status);
    } else if (!finite_state && resume) {
        MRMF_CHECK(status == K(ERR_STATE) || status == K(OK) || status == K(ERR_RESULT),
                   "%s: resuming from a non-finite state gave status %d", what, status);
    } else if (!finite_state) {
        MRMF_CHECK(status == K(ERR_STATE), "%s: non-finite state gave status %d", what, status);
    } else if (c->nominal && c->clean && in_rng) {
        ++mrmf_stats.in_contract;
        MRMF_CHECK(status == K(OK), "%s: in-contract sample gave status %d", what, status);
    } else {
        MRMF_CHECK(status == K(OK) || status == K(ERR_RESULT), "%s: finite sample gave status %d", what, status);
    }
}

/* One flat-API step with the contract's expectations; returns the status. */
static int checked_step(mrmf_ctx* c, const char* what, int in_rng)
{
    API(state) before = c->S;
    int finite_in = all_finite(c->M.v, MRMF_N_MEAS) && all_finite(c->Rf.v, MRMF_N_REF);
    int finite_state = all_finite(c->S.v, MRMF_N_STATE);
    int status;
    fill(c->O.v, MRMF_N_OUTPUT, (R)7);
    status = API(aci_step)(&c->P, &c->S, &c->M, &c->Rf, &c->O);
    ++mrmf_stats.step_status[(status >= 0 && status < 7) ? status : 7];
    ++mrmf_stats.plain_steps[IS_F32];
    expect_status(c, status, finite_in, finite_state, in_rng, 0, what);
    if (status != K(OK)) {
        MRMF_CHECK(memcmp(&before, &c->S, sizeof before) == 0, "%s: status %d changed the state", what, status);
        MRMF_CHECK(all_zero(c->O.v, MRMF_N_OUTPUT), "%s: status %d did not zero out", what, status);
    } else {
        check_ok_outputs(c, what);
        if (!in_rng) {
            c->clean = 0;
        }
    }
    return status;
}

/* init with the contract's expectations; on OK the new state replaces c->S */
static int checked_init(mrmf_ctx* c, int in_rng)
{
    API(state) s;
    API(state) sentinel;
    int finite_in = all_finite(c->M.v, MRMF_N_MEAS) && all_finite(c->Rf.v, MRMF_N_REF);
    int status;
    fill(s.v, MRMF_N_STATE, (R)7);
    sentinel = s;
    status = API(aci_init)(&c->P, &c->M, &c->Rf, &s);
    ++mrmf_stats.inits;
    if (!c->params_valid) {
        MRMF_CHECK(status == K(ERR_PARAMS), "init: invalid params gave status %d", status);
    } else if (!finite_in) {
        MRMF_CHECK(status == K(ERR_INPUT), "init: non-finite meas/ref gave status %d", status);
    } else if (c->nominal && in_rng) {
        MRMF_CHECK(status == K(OK), "init: in-contract sample gave status %d", status);
    } else {
        MRMF_CHECK(status == K(OK) || status == K(ERR_RESULT), "init: finite sample gave status %d", status);
    }
    if (status == K(OK)) {
        MRMF_CHECK(all_finite(s.v, MRMF_N_STATE), "init: OK with a non-finite state");
        c->S = s;
        c->clean = c->nominal && in_rng;
    } else {
        MRMF_CHECK(memcmp(&s, &sentinel, sizeof s) == 0, "init: status %d wrote the state", status);
    }
    return status;
}

static void null_pointers(mrmf_ctx* c, mrmf_reader* rd)
{
    API(state) before = c->S;
    unsigned which = mrmf_u8(rd) % 6u;
    int status;
    fill(c->O.v, MRMF_N_OUTPUT, (R)7);
    switch (which) {
    case 0u: status = API(aci_step)(NULL, &c->S, &c->M, &c->Rf, &c->O); break;
    case 1u: status = API(aci_step)(&c->P, NULL, &c->M, &c->Rf, &c->O); break;
    case 2u: status = API(aci_step)(&c->P, &c->S, NULL, &c->Rf, &c->O); break;
    case 3u: status = API(aci_step)(&c->P, &c->S, &c->M, NULL, &c->O); break;
    case 4u: status = API(aci_step)(&c->P, &c->S, &c->M, &c->Rf, NULL); break;
    default: status = API(aci_init)(&c->P, &c->M, &c->Rf, NULL); break;
    }
    ++mrmf_stats.null_calls;
    MRMF_CHECK(status == K(ERR_NULL), "NULL pointer %u gave status %d", which, status);
    MRMF_CHECK(memcmp(&before, &c->S, sizeof before) == 0, "NULL pointer %u changed the state", which);
    if (which <= 3u) {
        MRMF_CHECK(all_zero(c->O.v, MRMF_N_OUTPUT), "NULL pointer %u did not zero out", which);
    }
}

static R* alloc_r(mrmf_int n)
{
    R* p = (R*)malloc((size_t)(n > 0 ? n : 1) * sizeof(R));
    if (p == NULL) {
        abort();
    }
    return p;
}

static mrmf_int port_size(const mrmf_int* sp)
{
    return sp[0] * sp[1];
}

/* A CasADi-ABI function and its metadata. casadi_real is double in both libraries (CasADi passes
 * double); the float library rounds to float inside. */
typedef struct {
    const char* name;
    mrmf_int (*n_in)(void);
    mrmf_int (*n_out)(void);
    const char* (*name_in)(mrmf_int);
    const mrmf_int* (*sp_in)(mrmf_int);
    const mrmf_int* (*sp_out)(mrmf_int);
    int (*work)(mrmf_int*, mrmf_int*, mrmf_int*, mrmf_int*);
    int (*fn)(const double**, double**, mrmf_int*, double*, int);
} mrmf_abi;

#define MRMF_MAX_PORTS 8

static double* alloc_d(mrmf_int n)
{
    double* p = (double*)malloc((size_t)(n > 0 ? n : 1) * sizeof(double));
    if (p == NULL) {
        abort();
    }
    return p;
}

/* Calls f with the R arrays arg/res (NULL entries passed as NULL) copied into double heap blocks of
 * exactly the port sizes, as CasADi passes them; the results are copied back to R, which must be exact
 * (the float library returns float values widened to double). */
static void abi_eval(const mrmf_abi* f, const R* const* arg, R* const* res, mrmf_int sz_w, mrmf_int sz_iw)
{
    double* w = alloc_d(sz_w);
    mrmf_int* iw = (mrmf_int*)malloc((size_t)(sz_iw > 0 ? sz_iw : 1) * sizeof(mrmf_int));
    double* din[MRMF_MAX_PORTS];
    double* dout[MRMF_MAX_PORTS];
    const double* darg[MRMF_MAX_PORTS];
    mrmf_int n_in = f->n_in(), n_out = f->n_out(), k, e;
    if (iw == NULL) {
        abort();
    }
    for (k = 0; k < n_in; ++k) {
        din[k] = NULL;
        if (arg[k] != NULL) {
            mrmf_int n = port_size(f->sp_in(k));
            din[k] = alloc_d(n);
            for (e = 0; e < n; ++e) {
                din[k][e] = (double)arg[k][e];
            }
        }
        darg[k] = din[k];
    }
    for (k = 0; k < n_out; ++k) {
        dout[k] = (res[k] != NULL) ? alloc_d(port_size(f->sp_out(k))) : NULL;
    }
    ++mrmf_stats.abi_calls;
    MRMF_CHECK(f->fn(darg, dout, iw, w, 0) == 0, "%s: CasADi entry returned non-zero", f->name);
    for (k = 0; k < n_out; ++k) {
        if (res[k] != NULL) {
            mrmf_int n = port_size(f->sp_out(k));
            for (e = 0; e < n; ++e) {
                double x = dout[k][e];
                res[k][e] = (R)x;
                MRMF_CHECK(x != x || (double)res[k][e] == x, "%s: result %lld[%lld] = %.17g is not a value of the "
                           "library's precision", f->name, k, e, x);
            }
            free(dout[k]);
        }
    }
    for (k = 0; k < n_in; ++k) {
        free(din[k]);
    }
    free(iw);
    free(w);
}

/* Calls a CasADi-ABI function on `in` into `out`, then again with the arguments and results selected
 * by null_mask (bit k: argument k, bit 4 + k: result k) passed as NULL: a NULL argument must read as
 * zeros (compared with a third call on explicit zeros), a NULL result must not be written (at most to
 * w), and the other results must not change. w and iw are heap blocks of exactly the sizes _work
 * reports, so AddressSanitizer sees any overrun. */
static void abi_call_twice(const mrmf_abi* f, R* const* in, R* const* out, unsigned null_mask)
{
    mrmf_int sz_arg, sz_res, sz_iw, sz_w, k;
    mrmf_int n_in = f->n_in(), n_out = f->n_out();
    const R* arg[MRMF_MAX_PORTS];
    const R* arg0[MRMF_MAX_PORTS];
    R* res[MRMF_MAX_PORTS];
    R* out2[MRMF_MAX_PORTS];
    R* out3[MRMF_MAX_PORTS];
    R* zeros[MRMF_MAX_PORTS];
    MRMF_CHECK(n_in <= 4 && n_out <= 4, "%s: more ports than the NULL mask covers", f->name);
    MRMF_CHECK(f->work(&sz_arg, &sz_res, &sz_iw, &sz_w) == 0, "%s_work failed", f->name);
    MRMF_CHECK(sz_arg == n_in && sz_res == n_out, "%s_work: sz_arg/sz_res disagree with n_in/n_out", f->name);
    for (k = 0; k < n_in; ++k) {
        arg[k] = in[k];
        zeros[k] = NULL;
    }
    for (k = 0; k < n_out; ++k) {
        res[k] = out[k];
    }
    abi_eval(f, arg, res, sz_w, sz_iw);
    for (k = 0; k < n_in; ++k) { /* NULL parameters would read zero divisors: unchecked by design */
        const char* name = f->name_in(k);
        if (strcmp(name, "params") == 0 || strcmp(name, "jparams") == 0) {
            null_mask &= ~(1u << k);
        }
    }
    for (k = 0; k < n_in; ++k) {
        arg0[k] = in[k];
        if (null_mask & (1u << k)) {
            mrmf_int n = port_size(f->sp_in(k)), e;
            zeros[k] = alloc_r(n);
            for (e = 0; e < n; ++e) {
                zeros[k][e] = (R)0;
            }
            arg[k] = NULL;
            arg0[k] = zeros[k];
        }
    }
    for (k = 0; k < n_out; ++k) {
        out2[k] = alloc_r(port_size(f->sp_out(k)));
        out3[k] = alloc_r(port_size(f->sp_out(k)));
        res[k] = (null_mask & (1u << (k + 4))) ? NULL : out2[k];
    }
    abi_eval(f, arg, res, sz_w, sz_iw);
    for (k = 0; k < n_out; ++k) {
        res[k] = out3[k];
    }
    abi_eval(f, arg0, res, sz_w, sz_iw);
    for (k = 0; k < n_out; ++k) {
        if ((null_mask & (1u << (k + 4))) == 0u) {
            MRMF_CHECK(memcmp(out2[k], out3[k], (size_t)port_size(f->sp_out(k)) * sizeof(R)) == 0,
                       "%s: output %lld with NULL arguments (mask 0x%x) differs from explicit zeros", f->name, k,
                       null_mask);
        }
        if ((null_mask & 0xFu) == 0u) {
            MRMF_CHECK(memcmp(out3[k], out[k], (size_t)port_size(f->sp_out(k)) * sizeof(R)) == 0,
                       "%s: output %lld differs between two calls on the same inputs", f->name, k);
        }
        free(out2[k]);
        free(out3[k]);
    }
    for (k = 0; k < n_in; ++k) {
        free(zeros[k]);
    }
}

static const mrmf_abi mrmf_components[] = {
#define MRMF_ABI_ENTRY(f) {#f, API(f##_n_in), API(f##_n_out), API(f##_name_in), API(f##_sparsity_in), \
                           API(f##_sparsity_out), API(f##_work), API(f)},
    MRMF_COMPONENTS(MRMF_ABI_ENTRY)
#undef MRMF_ABI_ENTRY
};

/* The component laws through the CasADi ABI: valid jparams of one joint, in-range meas/ref, other
 * inputs in [-1e3, 1e3], sometimes one NaN/inf/huge/subnormal value. No sanitizer finding; finite
 * outputs for finite inputs and the spec's parameters; the torque estimate (13) has the sign of the
 * torsion and |tau_F_hat| <= 2 tau_clamp. */
static void components(mrmf_ctx* c, mrmf_reader* rd)
{
    static const API(params) defaults = K(PARAMS_DEFAULT_INIT);
    const API(params)* P = c->params_valid ? &c->P : &defaults;
    int j = (int)(mrmf_u8(rd) % (unsigned)MRMF_N_JOINTS);
    int check_finite = c->params_valid ? c->nominal : 1;
    size_t m;
    for (m = 0; m < sizeof mrmf_components / sizeof mrmf_components[0]; ++m) {
        const mrmf_abi* f = &mrmf_components[m];
        mrmf_int n_in = f->n_in(), n_out = f->n_out(), k, e;
        R* in[MRMF_MAX_PORTS];
        R* out[MRMF_MAX_PORTS];
        unsigned inj = mrmf_u8(rd);
        int injected = 0;
        for (k = 0; k < n_in; ++k) {
            mrmf_int n = port_size(f->sp_in(k));
            const char* name = f->name_in(k);
            in[k] = alloc_r(n);
            for (e = 0; e < n; ++e) {
                double x;
                if (strcmp(name, "jparams") == 0) {
                    x = (double)P->v[mrmf_jparams[j][e]];
                } else if (strcmp(name, "meas") == 0) {
                    int idx = 3 * j + (int)e;
                    x = mrmf_sym(rd, mrmf_meas_scale[idx] *
                                         (mrmf_meas_per[idx] < 0 ? 1.0 : fabs((double)P->v[mrmf_meas_per[idx]])));
                } else if (strcmp(name, "ref") == 0) {
                    x = mrmf_sym(rd, mrmf_ref_scale[3 * j + (int)e]);
                } else {
                    x = mrmf_sym(rd, MRMF_BROAD);
                }
                in[k][e] = (R)x;
            }
            if ((inj & 0xC0u) == 0xC0u && strcmp(name, "jparams") != 0 && n > 0) {
                in[k][(mrmf_int)(mrmf_u8(rd) % (unsigned)n)] = special_value(rd, 4u + (inj & 3u));
                injected = 1;
            }
        }
        for (k = 0; k < n_out; ++k) {
            out[k] = alloc_r(port_size(f->sp_out(k)));
        }
        abi_call_twice(f, in, out, mrmf_u8(rd));
        if (check_finite && !injected) {
            for (k = 0; k < n_out; ++k) {
                MRMF_CHECK(all_finite(out[k], (int)port_size(f->sp_out(k))),
                           "%s: non-finite output %lld for finite inputs", f->name, k);
            }
        }
        if (strcmp(f->name, "torque_estimate") == 0) {
            /* q_link = 0, tau_motor = 0: the torsion is theta_motor / gear, so tau_F_hat has its sign */
            double cf = (double)P->v[mrmf_p_c_F[j]];
            double clampv = (double)P->v[mrmf_p_tau_clamp[j]];
            double theta = (double)in[0][1];
            double tau;
            in[0][0] = (R)0;
            in[0][2] = (R)0;
            abi_call_twice(f, in, out, 0u);
            tau = (double)out[0][0];
            if (!injected && (P == &defaults || c->spec_valid) &&
                (!IS_F32 || cf * clampv <= MRMF_KNOWN_F32_TAN_PRODUCT)) {
                ++mrmf_stats.sign_checks;
                MRMF_CHECK(tau * theta >= 0.0, "torque_estimate: tau_F_hat = %g has the wrong sign for "
                           "theta_motor = %g (c_F tau_clamp = %g)", tau, theta, cf * clampv);
                MRMF_CHECK(fabs(tau) <= 2.0 * clampv, "torque_estimate: |tau_F_hat| = %g > 2 tau_clamp = %g",
                           tau, 2.0 * clampv);
            }
        }
        for (k = 0; k < n_in; ++k) {
            free(in[k]);
        }
        for (k = 0; k < n_out; ++k) {
            free(out[k]);
        }
    }
}

/* The step through the CasADi ABI agrees bitwise with the flat API's step_eval. */
static void step_abi(mrmf_ctx* c, mrmf_reader* rd)
{
    static const mrmf_abi step = {"step", API(step_n_in), API(step_n_out), API(step_name_in),
                                  API(step_sparsity_in), API(step_sparsity_out), API(step_work), API(step)};
    R* in[4];
    R* out[3];
    int k;
    if (!c->params_valid) { /* the CasADi entry does not check: invalid params would divide by 0 */
        return;
    }
    in[0] = c->S.v;
    in[1] = c->M.v;
    in[2] = c->Rf.v;
    in[3] = c->P.v;
    for (k = 0; k < 3; ++k) {
        out[k] = alloc_r(port_size(step.sp_out(k)));
    }
    abi_call_twice(&step, in, out, mrmf_u8(rd));
    {
        R u[MRMF_N_U];
        R nxt[MRMF_N_STATE];
        R diag[MRMF_N_OUTPUT - MRMF_N_U];
        API(step_eval)(c->S.v, c->M.v, c->Rf.v, c->P.v, u, nxt, diag);
        MRMF_CHECK(memcmp(u, out[0], sizeof u) == 0 && memcmp(nxt, out[1], sizeof nxt) == 0 &&
                   memcmp(diag, out[2], sizeof diag) == 0, "step: CasADi entry differs from step_eval");
    }
    for (k = 0; k < 3; ++k) {
        free(out[k]);
    }
}

/* 1 when params element k is a divisor or guard parameter (check_params holds it to [2^-40, 2^40]) */
static int is_divisor(int k)
{
    int n;
    for (n = 0; n < MRMF_N_POSITIVE; ++n) {
        if (mrmf_positive[n] == k) {
            return 1;
        }
    }
    return 0;
}

static void set_params(mrmf_ctx* c, mrmf_reader* rd, unsigned mode)
{
    /* the run-time contract of check_params (backends.contract.DIVISOR_RANGE) */
    static const double bounds_div[] = {9.094947017729282e-13, 1.099511627776e+12};
    static const double bounds_pos[] = {1.17549435e-38, 3.40282347e+38};
    static const double bounds_nonneg[] = {0.0, 1.17549435e-38, 3.40282347e+38};
    static const double bounds_any[] = {-3.40282347e+38, -1.17549435e-38, 0.0, 1.17549435e-38, 3.40282347e+38};
    unsigned count, n;
    API(default_params)(&c->P);
    c->changed = -1;
    c->params_valid = 1;
    c->nominal = (mode == 0u);
    if (mode == 1u) { /* scaled by 2^[-2, 2]: sign class kept */
        count = 1u + mrmf_u8(rd) % 8u;
        for (n = 0; n < count; ++n) {
            int k = (int)(mrmf_u16(rd) % (unsigned)MRMF_N_PARAMS);
            c->P.v[k] = (R)((double)c->P.v[k] * pow(2.0, 4.0 * mrmf_unit(rd) - 2.0));
        }
    } else if (mode == 2u) { /* bounds: divisors/guards at check_params' range, others at the spec
                                 validation's single-field bounds (float32 range) */
        count = 1u + mrmf_u8(rd) % 4u;
        for (n = 0; n < count; ++n) {
            int k = (int)(mrmf_u16(rd) % (unsigned)MRMF_N_PARAMS);
            unsigned b = mrmf_u8(rd);
            R old = c->P.v[k];
            switch (is_divisor(k) ? 3u : mrmf_param_kind[k]) {
            case 3u: c->P.v[k] = (R)bounds_div[b % 2u]; break;
            case 2u: c->P.v[k] = (R)bounds_pos[b % 2u]; break;
            case 1u: c->P.v[k] = (R)bounds_nonneg[b % 3u]; break;
            default: c->P.v[k] = (R)bounds_any[b % 5u]; break;
            }
            if (!MRMF_API_ONLY_PARAMS && !spec_valid(c)) {
                c->P.v[k] = old; /* keep the set spec-valid (the cross-field products): known finding */
            }
        }
    } else if (mode == 3u) { /* one invalid parameter */
        unsigned b = mrmf_u8(rd);
        if (b & 1u) {
            int k = mrmf_positive[mrmf_u16(rd) % (unsigned)MRMF_N_POSITIVE];
            static const double bad[] = {0.0, -0.0, -1.0, -1.17549435e-38};
            c->P.v[k] = (b & 2u) ? (R)bad[(b >> 2) % 4u] : (R)(-(double)c->P.v[k]);
            c->changed = k;
        } else {
            int k = (int)(mrmf_u16(rd) % (unsigned)MRMF_N_PARAMS);
            c->P.v[k] = special_value(rd, 4u + ((b >> 1) & 1u));
            c->changed = k;
        }
        c->params_valid = 0;
    }
    c->spec_valid = spec_valid(c);
    MRMF_CHECK(API(check_params)(&c->P) == (c->params_valid ? K(OK) : K(ERR_PARAMS)),
               "check_params: status %d for %s params (%s = %g)", API(check_params)(&c->P),
               c->params_valid ? "valid" : "invalid", c->changed >= 0 ? mrmf_param_name[c->changed] : "-",
               c->changed >= 0 ? (double)c->P.v[c->changed] : 0.0);
}

#include "harness_degraded.h"
#include "harness_prepared.h"

static int run(const uint8_t* data, size_t size, unsigned max_steps, int long_run)
{
    mrmf_reader rd;
    mrmf_ctx c;
    API(degraded) dg;
    API(prepared) prep;
    API(params) read_from;
    int prepared_ok = 0;
    unsigned mode, steps, k;
    int degraded;
    int prepared;
    rd.p = data;
    rd.n = size;
    rd.i = 0;
    memset(&c, 0, sizeof c);
    memset(&dg, 0, sizeof dg);
    memset(&prep, 0, sizeof prep);
    memset(&read_from, 0, sizeof read_from);
    c.long_run = long_run;
    if (mrmf_selftest() == 2) {
        volatile double zero = 0.0;
        volatile double boom = 1.0 / zero;
        (void)boom;
    }
    mode = long_run ? 0u : mrmf_u8(&rd);
    degraded = (mode & 4u) != 0u; /* every step through aci_step_degraded (harness_degraded.h) */
    prepared = !degraded && (mode & 0x18u) == 0x18u; /* through aci_step_prepared (harness_prepared.h) */
    steps = long_run ? max_steps : 1u + mrmf_u8(&rd) % max_steps;
    set_params(&c, &rd, mode % 4u);
    if (degraded) {
        dg_configure(&c, &rd, &dg);
    }
    sample(&c, &rd, 1u, 1);
    if (checked_init(&c, in_range(&c)) != K(OK)) {
        /* no state from these params: step from the spec's initial state (the expectations still apply) */
        API(params) p = c.P;
        API(default_params)(&c.P);
        sample(&c, &rd, 1u, 1);
        MRMF_CHECK(API(aci_init)(&c.P, &c.M, &c.Rf, &c.S) == K(OK), "init with the spec's params failed");
        c.P = p;
        c.clean = 0;
    }
    if (prepared) {
        checked_prepare(&c, &prep, &read_from, &prepared_ok);
    }
    for (k = 0; k < steps; ++k) {
        unsigned pctl = prepared ? mrmf_u8(&rd) : 0u;
        /* control byte: bits 0-1 kind of sample; bit 6 an out-of-contract event: kind 3 beyond the
         * range, bits 2-4 = 4..7 inject NaN, +-inf, huge, subnormal, bit 5 into the state; bit 7 a
         * special call (NULL pointers, CasADi ABI, component laws, re-init) */
        unsigned ctl = mrmf_u8(&rd);
        int event = !long_run && (ctl & 0x40u);
        unsigned kind = ctl & 3u;
        unsigned inj = event ? (ctl >> 2) & 7u : 0u;
        int to_state = event && (ctl & 0x20u) && inj >= 4u;
        int saved_k = -1;
        R saved = (R)0;
        if (kind == 3u && !event) {
            kind = 1u;
        }
        if (pctl & 1u) {
            change_param(&c, &rd, &read_from);
        }
        if (pctl & 2u) {
            checked_prepare(&c, &prep, &read_from, &prepared_ok);
        }
        sample(&c, &rd, kind, 0);
        if (inj >= 4u) {
            R v = special_value(&rd, inj);
            if (to_state) {
                saved_k = (int)(mrmf_u8(&rd) % (unsigned)MRMF_N_STATE);
                saved = c.S.v[saved_k];
                c.S.v[saved_k] = v;
                if (inj == 6u) {
                    c.clean = 0;
                }
            } else {
                unsigned t = mrmf_u8(&rd) % (unsigned)(MRMF_N_MEAS + MRMF_N_REF);
                if (t < (unsigned)MRMF_N_MEAS) {
                    c.M.v[t] = v;
                } else {
                    c.Rf.v[t - (unsigned)MRMF_N_MEAS] = v;
                }
            }
        }
        if (!long_run && (ctl & 0x80u)) {
            switch (mrmf_u8(&rd) % 4u) {
            case 0u: null_pointers(&c, &rd); break;
            case 1u: step_abi(&c, &rd); break;
            case 2u: components(&c, &rd); break;
            default: (void)checked_init(&c, in_range(&c)); break;
            }
        }
        {
            int rng_ok = in_range(&c);
            int status = degraded ? checked_degraded_step(&c, &dg, &rd, rng_ok)
                         : prepared ? checked_prepared_step(&c, &prep, &read_from, &prepared_ok, pctl, rng_ok)
                                    : checked_step(&c, "step", rng_ok);
            if (long_run) {
                MRMF_CHECK(status == K(OK) && rng_ok && c.clean, "long run: step %u: status %d, in range %d",
                           k, status, rng_ok);
            }
            if (status != K(OK) && saved_k >= 0 && !isfinite(c.S.v[saved_k])) {
                c.S.v[saved_k] = saved; /* the rejected state is held; restore the element and go on */
            }
        }
    }
    return 0;
}

int HNAME(const uint8_t* data, size_t size)
{
    return run(data, size, 64u, 0);
}

/* Long run: the spec's parameters and `steps` in-range samples (the input must hold about 32 bytes a step). */
int HLONG(const uint8_t* data, size_t size, unsigned steps)
{
    return run(data, size, steps, 1);
}
