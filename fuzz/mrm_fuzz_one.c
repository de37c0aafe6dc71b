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
