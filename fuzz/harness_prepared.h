/*
 * harness_prepared.h: the properties of the prepared step (API(aci_prepare), API(aci_step_prepared)),
 * included by harness_body.h after its helpers (mrmf_ctx, check_ok_outputs, expect_status, spec_valid).
 * What the generated header states ("the prepared step", docs/embedded.md):
 *   - aci_prepare runs check_params: OK exactly when check_params accepts the params;
 *   - aci_step_prepared refuses with ERR_STALE_PREPARED, before anything else, a prepared that was not
 *     made by an OK aci_prepare from params bitwise equal to the ones it is given; the state is then
 *     bitwise unchanged and out zeroed;
 *   - otherwise it is aci_step: status, out and the next state bitwise those of aci_step on a copy (so
 *     never a NaN or inf output with status OK: check_ok_outputs).
 *
 * Input layout of a prepared input (mode byte bits 3 and 4 both set, bit 2 clear): per step one byte
 * before the sample's bytes:
 *   bit 0      change one parameter without preparing again: u16 index, then one byte: 0-3 flip one bit of
 *              its IEEE representation (the next byte: which bit), 4-5 scale by 2^[-2, 2], 6 restore the
 *              value prepare read (the params are then equal again: not stale), 7 one ulp up
 *   bit 1      prepare again (after the change of bit 0), from the current params
 *   bit 2      a NULL prepared (ERR_NULL, out zeroed, state unchanged)
 */

/* the header's refusal of the prepared step, checked against out and the state */
static void prepared_refused(const mrmf_ctx* c, const API(state)* before, int status, const char* what)
{
    MRMF_CHECK(memcmp(before, &c->S, sizeof *before) == 0, "%s: status %d changed the state", what, status);
    MRMF_CHECK(all_zero(c->O.v, MRMF_N_OUTPUT), "%s: status %d did not zero out", what, status);
}

/* aci_prepare from the current params; records what it read */
static void checked_prepare(mrmf_ctx* c, API(prepared)* prep, API(params)* read_from, int* prepared_ok)
{
    int accepted = API(check_params)(&c->P) == K(OK);
    int status = API(aci_prepare)(&c->P, prep);
    ++mrmf_stats.prepares;
    MRMF_CHECK(status == (accepted ? K(OK) : K(ERR_PARAMS)), "prepare: status %d, check_params %s the params",
               status, accepted ? "accepts" : "refuses");
    *read_from = c->P;
    *prepared_ok = (status == K(OK));
}

/* one parameter changed as bit 0 of the step byte says (params_valid and the context follow the change) */
static void change_param(mrmf_ctx* c, mrmf_reader* rd, const API(params)* read_from)
{
    int k = (int)(mrmf_u16(rd) % (unsigned)MRMF_N_PARAMS);
    unsigned how = mrmf_u8(rd) % 8u;
    if (how < 4u) {
        union { R value; unsigned char bytes[sizeof(R)]; } w;
        unsigned bit = mrmf_u8(rd) % (unsigned)(8u * sizeof(R));
        w.value = c->P.v[k];
        w.bytes[bit / 8u] = (unsigned char)(w.bytes[bit / 8u] ^ (1u << (bit % 8u)));
        c->P.v[k] = w.value;
    } else if (how < 6u) {
        c->P.v[k] = (R)((double)c->P.v[k] * pow(2.0, 4.0 * mrmf_unit(rd) - 2.0));
    } else if (how == 6u) {
        c->P.v[k] = read_from->v[k];
    } else {
        c->P.v[k] = IS_F32 ? (R)nextafterf((float)c->P.v[k], INFINITY) : (R)nextafter((double)c->P.v[k], INFINITY);
    }
    c->changed = k;
    c->params_valid = API(check_params)(&c->P) == K(OK);
    c->spec_valid = spec_valid(c);
    c->nominal = 0;
    c->clean = 0;
}

/* One prepared step with the header's expectations; returns the status. */
static int checked_prepared_step(mrmf_ctx* c, API(prepared)* prep, API(params)* read_from, int* prepared_ok,
                                 unsigned ctl, int in_rng)
{
    const char* what = "step_prepared";
    API(state) before = c->S;
    API(state) plain_S = c->S;
    API(output) plain_O;
    int stale;
    int status;
    int plain_status;
    if (ctl & 4u) {
        fill(c->O.v, MRMF_N_OUTPUT, (R)7);
        status = API(aci_step_prepared)(&c->P, NULL, &c->S, &c->M, &c->Rf, &c->O);
        ++mrmf_stats.null_calls;
        MRMF_CHECK(status == K(ERR_NULL), "%s: NULL prepared gave status %d", what, status);
        prepared_refused(c, &before, status, what);
    }
    stale = !*prepared_ok || (memcmp(read_from, &c->P, sizeof c->P) != 0 && mrmf_selftest() != 3);
    fill(c->O.v, MRMF_N_OUTPUT, (R)7);
    status = API(aci_step_prepared)(&c->P, prep, &c->S, &c->M, &c->Rf, &c->O);
    ++mrmf_stats.step_status[(status >= 0 && status < 7) ? status : 7];
    ++mrmf_stats.prepared_steps[IS_F32];
    if (stale) {
        ++mrmf_stats.stale_refused[IS_F32];
        MRMF_CHECK(status == K(ERR_STALE_PREPARED), "%s: params changed since prepare (element %s), status %d",
                   what, c->changed >= 0 ? mrmf_param_name[c->changed] : "-", status);
        prepared_refused(c, &before, status, what);
        return status;
    }
    plain_status = API(aci_step)(&c->P, &plain_S, &c->M, &c->Rf, &plain_O);
    expect_status(c, status, all_finite(c->M.v, MRMF_N_MEAS) && all_finite(c->Rf.v, MRMF_N_REF),
                  all_finite(before.v, MRMF_N_STATE), in_rng, 0, what);
    MRMF_CHECK(status == plain_status, "%s: status %d, aci_step's %d", what, status, plain_status);
    if (status == K(OK)) {
        check_ok_outputs(c, what);
        MRMF_CHECK(memcmp(&plain_S, &c->S, sizeof plain_S) == 0 && memcmp(&plain_O, &c->O, sizeof plain_O) == 0,
                   "%s: OK, but the state or out differ from aci_step's", what);
        if (!in_rng) {
            c->clean = 0;
        }
    } else {
        prepared_refused(c, &before, status, what);
    }
    return status;
}
