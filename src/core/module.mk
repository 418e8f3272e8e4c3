# Core geometry (src/core/*.c into $(LIB_CORE)) and the segment-distance benchmark
# against FCL and libccd (`make bench`; never part of `make check`).
$(LIB_CORE): $(call objs_of,$(wildcard src/core/*.c))

# FCL 0.7 (libfcl-dev) pulls in Eigen (header-only, included as a system header so that
# our -Werror flags do not apply to it), octomap and libccd (pkg-config fcl).
BENCHES += $(B)/bench/bench_segdist
$(B)/obj/tools/bench/bench_segdist.o: EXTRA_CXXFLAGS += -isystem /usr/include/eigen3
$(B)/bench/bench_segdist: LINKER = $(CXX)
$(B)/bench/bench_segdist: EXTRA_LDLIBS += $(shell pkg-config --libs fcl ccd 2>/dev/null || echo -lfcl -lccd)
$(B)/bench/bench_segdist: $(call objs_of,tools/bench/bench_segdist.cpp) $(C_LIBS)
	$(link)

# segdist/armdist never read errno or FP exception flags: sqrt() compiles to the bare
# instruction, and segdist_polylines()'s branch-free lane loop is vectorised (SSE2 on
# baseline x86-64; the flags change no result: no reassociation, no contraction).
$(B)/obj/src/core/segdist.o $(B)/obj/src/core/armdist.o: EXTRA_CFLAGS += -fno-math-errno -fno-trapping-math
$(B)/obj/src/core/segdist.o: EXTRA_CFLAGS += -ftree-loop-vectorize -fvect-cost-model=dynamic

# `make check` also runs the segment-distance tests under UBSan (signed overflow, shifts,
# conversions are fatal): the fixed-point no-overflow claim and the extreme-input paths
# are checked on every run, not only argued. About 5 s.
TEST_EXTRA += core-ubsan
.PHONY: core-ubsan
CORE_UBSAN_SRCS := src/core/segdist.c src/core/math3d.c test/unit/test_core_segdist.c test/harness/test_main.c
$(B)/test-ubsan/test_core_segdist: $(CORE_UBSAN_SRCS) src/core/segdist.h src/core/math3d.h test/harness/test_main.h
	@mkdir -p $(@D)
	$(CC) -std=c99 -D_POSIX_C_SOURCE=200809L $(WARN) -O1 -g -fsanitize=undefined -fno-sanitize-recover=all \
		-fno-math-errno -fno-trapping-math -Isrc -Itest $(CORE_UBSAN_SRCS) -lcmocka -lm -o $@
core-ubsan: $(B)/test-ubsan/test_core_segdist
	@$< >$(B)/test-ubsan/test_core_segdist.log 2>&1 || { cat $(B)/test-ubsan/test_core_segdist.log; exit 1; }
	@echo "core-ubsan: test_core_segdist passed under -fsanitize=undefined"
