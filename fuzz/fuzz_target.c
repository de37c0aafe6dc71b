/* fuzz_target.c: libFuzzer entry (clang -fsanitize=fuzzer,address,undefined,float-divide-by-zero). */
#include "harness_common.h"

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size)
{
    return mrm_fuzz_one(data, size);
}
