/* fuzz_target.c: libFuzzer entry (clang -fsanitize=fuzzer,address,undefined,float-divide-by-zero). */
#include <stdlib.h>

#include "harness_common.h"

int LLVMFuzzerInitialize(int* argc, char*** argv);
int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

/* libFuzzer leaves through exit() at the end of a session (-runs, -max_total_time): the step counters
 * are printed then, to stderr beside libFuzzer's final statistics */
static void print_steps(void)
{
    mrmf_print_steps(stderr);
}

int LLVMFuzzerInitialize(int* argc, char*** argv)
{
    (void)argc;
    (void)argv;
    (void)atexit(print_steps);
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size)
{
    return mrm_fuzz_one(data, size);
}
