# duet-ctl: the operator's command line (enable, pause, resume, stop, home, clear-faults, speed, status).
BINS += $(B)/bin/duet-ctl
$(B)/bin/duet-ctl: $(call objs_of,$(wildcard src/ctl/*.c)) $(C_LIBS)
	$(link)

# `duet-ctl stop` to a halt on the Kortex wire (BENCH ctl), part of `make bench`.
BENCHES += $(B)/bench/bench_ctl
$(B)/bench/bench_ctl: $(call objs_of,test/bench/bench_ctl.c) $(HARNESS_OBJS) $(C_LIBS) | $(B)/bin/duet-ctl $(B)/bin/duet-kortex $(B)/bin/duet-control
	$(link)
