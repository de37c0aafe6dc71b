# Fuzz harness of the generated controller (see README.md).
#   make fuzz FUZZ_SECONDS=60     libFuzzer (clang) session over generated/c, fails on a finding
#   make ci                       the same when clang can link libFuzzer, else a notice (used by .ci/run)
#   make driver                   gcc sanitizer build of the same harness with a small main
#   make check                    driver on the seed corpus + bounded random inputs + a long run
#   make merge                    add the last session's new-coverage inputs to corpus/
GEN ?= ../generated/c
BUILD ?= build
CLANG ?= clang
CC ?= gcc
FUZZ_SECONDS ?= 60
SAN = address,undefined,float-divide-by-zero
CFLAGS_COMMON = -std=c99 -g -O1 -fno-omit-frame-pointer -fno-sanitize-recover=all -I$(GEN) -I.
HARNESS = harness_f64.c harness_f32.c mrm_fuzz_one.c
GENERATED = $(GEN)/mrm_aci.c $(GEN)/mrm_aci_f32.c
DEPS = $(HARNESS) harness_body.h harness_degraded.h harness_prepared.h harness_common.h mrm_fuzz_tables.h $(GENERATED) $(GEN)/mrm_aci.h $(GEN)/mrm_aci_f32.h

.PHONY: all fuzz ci driver merge check clean

all: $(BUILD)/mrm_fuzz_libfuzzer $(BUILD)/mrm_fuzz_driver

$(BUILD):
	mkdir -p $(BUILD)

$(BUILD)/mrm_fuzz_libfuzzer: fuzz_target.c $(DEPS) | $(BUILD)
	$(CLANG) $(CFLAGS_COMMON) -fsanitize=fuzzer,$(SAN) fuzz_target.c $(HARNESS) $(GENERATED) -lm -o $@

$(BUILD)/mrm_fuzz_driver: driver.c $(DEPS) | $(BUILD)
	$(CC) $(CFLAGS_COMMON) -fsanitize=$(SAN) driver.c $(HARNESS) $(GENERATED) -lm -o $@

driver: $(BUILD)/mrm_fuzz_driver

# libFuzzer writes new inputs to a scratch corpus (the seed corpus stays untouched) and a crash-* file
# with the input on a finding; the exit status is libFuzzer's (non-zero on a finding).
fuzz: $(BUILD)/mrm_fuzz_libfuzzer
	rm -rf $(BUILD)/corpus && mkdir -p $(BUILD)/corpus $(BUILD)/artifacts
	$(BUILD)/mrm_fuzz_libfuzzer -max_total_time=$(FUZZ_SECONDS) -max_len=4096 -timeout=10 -rss_limit_mb=2048 \
		-print_final_stats=1 -artifact_prefix=$(BUILD)/artifacts/ \
		$(BUILD)/corpus corpus

# CI: the fuzz session when clang can link libFuzzer, else a notice (an environment gap, not a finding)
ci:
	@if command -v $(CLANG) >/dev/null 2>&1 && printf 'int LLVMFuzzerTestOneInput(const unsigned char* d, unsigned long n) { (void)d; (void)n; return 0; }\n' \
		| $(CLANG) -x c -fsanitize=fuzzer,$(SAN) - -o /tmp/mrm-libfuzzer-probe-$$$$ >/dev/null 2>&1; then \
		rm -f /tmp/mrm-libfuzzer-probe-$$$$; $(MAKE) --no-print-directory fuzz FUZZ_SECONDS=$(FUZZ_SECONDS); \
	else \
		echo "fuzz: $(CLANG) cannot link -fsanitize=fuzzer (install clang and libclang-rt-dev); session skipped"; \
	fi

# fold the inputs of the last session that add coverage into the committed seed corpus
merge: $(BUILD)/mrm_fuzz_libfuzzer
	$(BUILD)/mrm_fuzz_libfuzzer -merge=1 corpus $(BUILD)/corpus

check: $(BUILD)/mrm_fuzz_driver
	$(BUILD)/mrm_fuzz_driver --random 2000 --seed 1 --long 100000 corpus

clean:
	rm -rf $(BUILD)
