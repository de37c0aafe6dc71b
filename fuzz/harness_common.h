/*
 * harness_common.h: byte reader, failure report and self-test switch shared by the two precision
 * instances of the fuzz harness (harness_f64.c, harness_f32.c). See fuzz/README.md.
 */
#ifndef MRM_FUZZ_HARNESS_COMMON_H
#define MRM_FUZZ_HARNESS_COMMON_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Reads the fuzz input front to back; an exhausted input reads as zeros (so every input is valid). */
typedef struct {
    const uint8_t* p;
    size_t n;
    size_t i;
} mrmf_reader;

static unsigned mrmf_u8(mrmf_reader* r)
{
    return (r->i < r->n) ? (unsigned)r->p[r->i++] : 0u;
}

static unsigned mrmf_u16(mrmf_reader* r)
{
    unsigned lo = mrmf_u8(r);
    return lo | (mrmf_u8(r) << 8);
}

/* uniform in [0, 1] */
static double mrmf_unit(mrmf_reader* r)
{
    return (double)mrmf_u16(r) / 65535.0;
}

/* uniform in [-b, b]; 0x8000 maps to (almost) 0 */
static double mrmf_sym(mrmf_reader* r, double b)
{
    return b * (2.0 * mrmf_unit(r) - 1.0);
}

/* 0: off; 1: check |u| <= u_max / 2 (a property that must fail); 2: divide by a zero at run time
 * (UBSan float-divide-by-zero must abort); 3: expect the prepared step to run on params changed since
 * prepare (must fail: it refuses them). From the environment variable MRM_FUZZ_SELFTEST
 * ("saturation", "ubsan", "prepared"), read once; used by tests/test_fuzz_corpus.py to show the harness can fail. */
static int mrmf_selftest(void)
{
    static int mode = -1;
    if (mode < 0) {
        const char* s = getenv("MRM_FUZZ_SELFTEST");
        mode = 0;
        if (s != NULL && strcmp(s, "saturation") == 0) {
            mode = 1;
        } else if (s != NULL && strcmp(s, "ubsan") == 0) {
            mode = 2;
        } else if (s != NULL && strcmp(s, "prepared") == 0) {
            mode = 3;
        }
    }
    return mode;
}

#define MRMF_FAIL(...)                                                                   \
    do {                                                                                 \
        fprintf(stderr, "mrm-fuzz: property violated (%s:%d): ", __FILE__, __LINE__);    \
        fprintf(stderr, __VA_ARGS__);                                                    \
        fprintf(stderr, "\n");                                                           \
        abort();                                                                         \
    } while (0)

#define MRMF_CHECK(cond, ...)         \
    do {                              \
        if (!(cond)) {                \
            MRMF_FAIL(__VA_ARGS__);   \
        }                             \
    } while (0)

int mrm_fuzz_f64(const uint8_t* data, size_t size);
int mrm_fuzz_f32(const uint8_t* data, size_t size);
int mrm_fuzz_long_f64(const uint8_t* data, size_t size, unsigned steps);
int mrm_fuzz_long_f32(const uint8_t* data, size_t size, unsigned steps);

/* What the harness exercised (mrm_fuzz_one.c; printed by the driver). */
typedef struct {
    unsigned long step_status[8]; /* flat-API steps by returned status (7: other) */
    unsigned long in_contract;    /* steps where MRM_OK was required */
    unsigned long inits;
    unsigned long null_calls;
    unsigned long abi_calls;      /* CasADi-ABI calls (step and component laws) */
    unsigned long sign_checks;    /* torque-estimate sign/magnitude checks */
    unsigned long plain_steps[2];    /* aci_step calls checked, by precision (0 double, 1 float) */
    unsigned long degraded_steps[2]; /* aci_step_degraded calls checked, by precision */
    unsigned long degraded_phase[5]; /* non-OK degraded torques checked: hold, ramp, holding, safe, corrupted */
    unsigned long holding_updates;   /* u_hold checked after an OK degraded step with F > 0 */
    unsigned long prepares;          /* aci_prepare calls checked */
    unsigned long prepared_steps[2]; /* aci_step_prepared calls checked, by precision */
    unsigned long stale_refused[2];  /* of them: a stale prepared, refused as required */
} mrmf_stats_t;
extern mrmf_stats_t mrmf_stats;

/* Prints the step counters (the campaign's unit, docs/reliability.md) to f; mrm_fuzz_one.c. */
void mrmf_print_steps(FILE* f);

/* The fuzz entry (mrm_fuzz_one.c): byte 0 bit 0 selects the precision, the rest is the scenario. */
int mrm_fuzz_one(const uint8_t* data, size_t size);

#endif /* MRM_FUZZ_HARNESS_COMMON_H */
