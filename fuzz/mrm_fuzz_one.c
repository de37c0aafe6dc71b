/* mrm_fuzz_one.c: the fuzz entry shared by the libFuzzer target and the corpus driver. */
#include "harness_common.h"

mrmf_stats_t mrmf_stats;

int mrm_fuzz_one(const uint8_t* data, size_t size)
{
    if (size == 0) {
        return 0;
    }
    return (data[0] & 1u) ? mrm_fuzz_f32(data + 1, size - 1) : mrm_fuzz_f64(data + 1, size - 1);
}

/* One line per precision, parsed by fuzz/campaign.py: a flat-API step is one aci_step or
 * aci_step_degraded call whose properties were checked. */
void mrmf_print_steps(FILE* f)
{
    static const char* const name[2] = {"double", "float32"};
    int p;
    for (p = 0; p < 2; ++p) {
        fprintf(f, "mrm-fuzz steps %s: %lu (aci_step %lu, aci_step_degraded %lu)\n", name[p],
                mrmf_stats.plain_steps[p] + mrmf_stats.degraded_steps[p], mrmf_stats.plain_steps[p],
                mrmf_stats.degraded_steps[p]);
    }
    fprintf(f, "mrm-fuzz degraded torques checked: hold %lu, ramp %lu, holding %lu, safe %lu, corrupted struct %lu; "
            "holding-torque updates %lu\n", mrmf_stats.degraded_phase[0], mrmf_stats.degraded_phase[1],
            mrmf_stats.degraded_phase[2], mrmf_stats.degraded_phase[3], mrmf_stats.degraded_phase[4],
            mrmf_stats.holding_updates);
    for (p = 0; p < 2; ++p) {
        fprintf(f, "mrm-fuzz prepared steps %s: %lu (stale refused %lu)\n", name[p], mrmf_stats.prepared_steps[p],
                mrmf_stats.stale_refused[p]);
    }
}
