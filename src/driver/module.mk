# duet-kortex: the per-arm Kortex driver process (src/driver): the pure core
# (drv_core.c, every decision) and its I/O shell (duet_kortex.c); and the Kortex latency
# benchmark (test/bench/bench_kortex.c: ARM_TWIST published -> frame at the server).
DRIVER_CORE_OBJS := $(call objs_of,src/driver/drv_core.c)
BINS += $(B)/bin/duet-kortex
$(B)/bin/duet-kortex: $(call objs_of,src/driver/duet_kortex.c) $(DRIVER_CORE_OBJS) $(C_LIBS)
	$(link)

# Unit tests of the core link it directly (test/unit/test_driver_*.c).
$(patsubst test/unit/%.c,$(B)/test/%,$(wildcard test/unit/test_driver_*.c)): $(DRIVER_CORE_OBJS)

# The integration tests spawn the driver.
$(patsubst test/integration/%.c,$(B)/test/%,$(wildcard test/integration/test_kortex_*.c)): | $(B)/bin/duet-kortex

BENCHES += $(B)/bench/bench_kortex
$(B)/bench/bench_kortex: $(call objs_of,test/bench/bench_kortex.c) $(HARNESS_OBJS) $(C_LIBS) | $(B)/bin/duet-kortex
	$(link)
