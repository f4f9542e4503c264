# Convenience front end over CMake. `make demo` and `make test` are the README's two commands.
BUILD ?= build
TYPE  ?= Release
JOBS  ?= $(shell nproc)

.PHONY: all deps configure build demo test test-scalar test-sanitize ci bench clean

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

bench: build
	./$(BUILD)/bench/meso_bench

clean:
	rm -rf $(BUILD) build-scalar build-sanitize
