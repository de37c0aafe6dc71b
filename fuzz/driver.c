/*
 * driver.c: runs the fuzz harness without libFuzzer (gcc or clang sanitizer builds, valgrind), on
 * corpus files and on a bounded number of pseudo-random inputs; used by tests/test_fuzz_corpus.py.
 *
 *   mrm_fuzz_driver [--random N] [--seed S] [--max-len L] [--long STEPS] [FILE|DIR]...
 *
 * FILE/DIR: every regular file is one input (a libFuzzer corpus reads the same way). --random N adds
 * N inputs of 1..L bytes from a xorshift generator seeded with S. --long STEPS runs STEPS in-range
 * samples with the spec's parameters in both precisions (MRM_OK expected at every step). Prints the
 * number of executions and the rate; a violated property aborts (exit status != 0).
 */
#define _POSIX_C_SOURCE 200809L

#include <dirent.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "harness_common.h"

static unsigned long executions;

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void run_file(const char* path)
{
    FILE* f = fopen(path, "rb");
    uint8_t* buf;
    long n;
    if (f == NULL) {
        fprintf(stderr, "mrm-fuzz: cannot open %s\n", path);
        exit(2);
    }
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    buf = (uint8_t*)malloc((size_t)(n > 0 ? n : 1));
    if (buf == NULL || (n > 0 && fread(buf, 1, (size_t)n, f) != (size_t)n)) {
        fprintf(stderr, "mrm-fuzz: cannot read %s\n", path);
        exit(2);
    }
    fclose(f);
    (void)mrm_fuzz_one(buf, (size_t)n);
    ++executions;
    free(buf);
}

static void run_path(const char* path)
{
    struct stat st;
    if (stat(path, &st) != 0) {
        fprintf(stderr, "mrm-fuzz: no such file or directory: %s\n", path);
        exit(2);
    }
    if (S_ISDIR(st.st_mode)) {
        DIR* d = opendir(path);
        struct dirent* e;
        if (d == NULL) {
            fprintf(stderr, "mrm-fuzz: cannot list %s\n", path);
            exit(2);
        }
        while ((e = readdir(d)) != NULL) {
            char full[4096];
            struct stat fst;
            if (e->d_name[0] == '.') {
                continue;
            }
            snprintf(full, sizeof full, "%s/%s", path, e->d_name);
            if (stat(full, &fst) == 0 && S_ISREG(fst.st_mode)) {
                run_file(full);
            }
        }
        closedir(d);
    } else {
        run_file(path);
    }
}

static uint64_t rng_state;

static uint64_t next(void)
{
    uint64_t x = rng_state;
    x ^= x >> 12;
    x ^= x << 25;
    x ^= x >> 27;
    rng_state = x;
    return x * 2685821657736338717ULL;
}

static void fill_random(uint8_t* buf, size_t n)
{
    size_t k;
    for (k = 0; k < n; ++k) {
        buf[k] = (uint8_t)(next() >> 56);
    }
}

int main(int argc, char** argv)
{
    unsigned long random_n = 0, seed = 1, max_len = 2048, long_steps = 0;
    double t0 = now(), dt;
    int k;
    for (k = 1; k < argc; ++k) {
        if (strcmp(argv[k], "--random") == 0 && k + 1 < argc) {
            random_n = strtoul(argv[++k], NULL, 10);
        } else if (strcmp(argv[k], "--seed") == 0 && k + 1 < argc) {
            seed = strtoul(argv[++k], NULL, 10);
        } else if (strcmp(argv[k], "--max-len") == 0 && k + 1 < argc) {
            max_len = strtoul(argv[++k], NULL, 10);
        } else if (strcmp(argv[k], "--long") == 0 && k + 1 < argc) {
            long_steps = strtoul(argv[++k], NULL, 10);
        } else if (argv[k][0] == '-') {
            fprintf(stderr, "usage: %s [--random N] [--seed S] [--max-len L] [--long STEPS] [FILE|DIR]...\n",
                    argv[0]);
            return 2;
        } else {
            run_path(argv[k]);
        }
    }
    rng_state = 0x9E3779B97F4A7C15ULL ^ (uint64_t)seed;
    if (random_n > 0) {
        uint8_t* buf = (uint8_t*)malloc(max_len > 0 ? max_len : 1);
        unsigned long n;
        if (buf == NULL) {
            return 2;
        }
        for (n = 0; n < random_n; ++n) {
            size_t len = 1 + (size_t)(next() % (max_len > 0 ? max_len : 1));
            fill_random(buf, len);
            (void)mrm_fuzz_one(buf, len);
            ++executions;
        }
        free(buf);
    }
    if (long_steps > 0) {
        size_t len = 40u * (size_t)long_steps + 64u;
        uint8_t* buf = (uint8_t*)malloc(len);
        if (buf == NULL) {
            return 2;
        }
        fill_random(buf, len);
        (void)mrm_fuzz_long_f64(buf, len, (unsigned)long_steps);
        (void)mrm_fuzz_long_f32(buf, len, (unsigned)long_steps);
        executions += 2;
        free(buf);
        printf("long run: %lu in-range steps per precision: all MRM_OK\n", long_steps);
    }
    dt = now() - t0;
    printf("executions: %lu, seconds: %.3f, exec/s: %.0f\n", executions, dt, dt > 0 ? (double)executions / dt : 0.0);
    printf("steps by status: OK %lu, ERR_NULL %lu, ERR_PARAMS %lu, ERR_INPUT %lu, ERR_STATE %lu, ERR_RESULT %lu, ERR_STALE_PREPARED %lu, other %lu\n",
           mrmf_stats.step_status[0], mrmf_stats.step_status[1], mrmf_stats.step_status[2], mrmf_stats.step_status[3],
           mrmf_stats.step_status[4], mrmf_stats.step_status[5], mrmf_stats.step_status[6], mrmf_stats.step_status[7]);
    printf("in-contract steps (MRM_OK required): %lu; inits: %lu; NULL-pointer calls: %lu; CasADi-ABI calls: %lu; "
           "torque-estimate sign checks: %lu\n", mrmf_stats.in_contract, mrmf_stats.inits, mrmf_stats.null_calls,
           mrmf_stats.abi_calls, mrmf_stats.sign_checks);
    mrmf_print_steps(stdout);
    return 0;
}
