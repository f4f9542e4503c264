# Convenience front end over CMake. `make demo` and `make test` are the README's two commands.
BUILD ?= build
TYPE  ?= Release
JOBS  ?= $(shell nproc)

.PHONY: all deps configure build demo test test-scalar test-sanitize ci bench fuzz fuzz-run clean

all: build

deps:
	@bash scripts/install-deps.sh

configure: deps
	@cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=$(TYPE) >/dev/null

build: configure
	@cmake --build $(BUILD) -j $(JOBS)

demo: build
	./$(BUILD)/meso render -o meso.png

test: build
	MESO_REQUIRE_GL=1 ctest --test-dir $(BUILD) --output-on-failure -j $(JOBS)

# The same suite on the scalar paths (no -march=native: no AVX2 packets) and under ASan + UBSan,
# each in a build folder of its own; CI runs both after `make test`.
test-scalar: deps
	@cmake -S . -B build-scalar -G Ninja -DCMAKE_BUILD_TYPE=Release -DMESO_NATIVE=OFF -DMESO_BUILD_BENCH=OFF -DMESO_MODEL_SWEEP=OFF >/dev/null
	@cmake --build build-scalar -j $(JOBS)
	MESO_REQUIRE_GL=1 ctest --test-dir build-scalar --output-on-failure -j $(JOBS)

test-sanitize: deps
	@cmake -S . -B build-sanitize -G Ninja -DCMAKE_BUILD_TYPE=Release -DMESO_SANITIZE=ON -DMESO_BUILD_BENCH=OFF -DMESO_MODEL_SWEEP=OFF >/dev/null
	@cmake --build build-sanitize -j $(JOBS)
	ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 LSAN_OPTIONS=suppressions=$(CURDIR)/tests/lsan.supp \
	  UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 MESO_REQUIRE_GL=1 \
	  ctest --test-dir build-sanitize --output-on-failure -j $(JOBS)

ci: test test-scalar test-sanitize

# libFuzzer targets (clang), one per reader of ours; `make fuzz-run` runs each FUZZ_SECONDS on its corpus
# in fuzz/corpus/ (new inputs it finds are kept there).
FUZZ_SECONDS ?= 600
FUZZERS = fuzz_ply fuzz_nrrd fuzz_slices fuzz_scene fuzz_spec
fuzz: deps
	@cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ -DMESO_FUZZ=ON \
	  -DMESO_GL=OFF -DMESO_BUILD_TESTS=OFF -DMESO_BUILD_BENCH=OFF -DMESO_NATIVE=OFF >/dev/null
	@cmake --build build-fuzz -j $(JOBS) --target $(FUZZERS)

fuzz-run: fuzz
	@for f in $(FUZZERS); do mkdir -p fuzz/corpus/$${f#fuzz_}; \
	  ASAN_OPTIONS=detect_leaks=0 ./build-fuzz/$$f fuzz/corpus/$${f#fuzz_} -max_total_time=$(FUZZ_SECONDS) \
	    -rss_limit_mb=4096 -max_len=65536 -print_final_stats=1 2>&1 | tail -3 || exit 1; done

bench: build
	./$(BUILD)/bench/meso_bench

clean:
	rm -rf $(BUILD) build-scalar build-sanitize build-fuzz
