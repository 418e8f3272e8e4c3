# duet-kortex: the per-arm Kortex driver process (src/driver), and the Kortex latency
# benchmark (tools/bench/bench_kortex.c: ARM_TWIST published -> frame at the server).
BINS += $(B)/bin/duet-kortex
$(B)/bin/duet-kortex: $(call objs_of,$(wildcard src/driver/*.c)) $(C_LIBS)
	$(link)

# The integration tests spawn the driver.
$(patsubst test/integration/%.c,$(B)/test/%,$(wildcard test/integration/test_kortex_*.c)): | $(B)/bin/duet-kortex

BENCHES += $(B)/bench/bench_kortex
$(B)/bench/bench_kortex: $(call objs_of,test/bench/bench_kortex.c) $(HARNESS_OBJS) $(C_LIBS) | $(B)/bin/duet-kortex
	$(link)
