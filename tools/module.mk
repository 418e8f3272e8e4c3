# Cell-level tools: the iAPF versus classic APF benchmark (`make bench-cell`; its source
# is test/bench/bench_cell.c, as it runs the lockstep harness of test/harness, which code
# outside test/ may not include: test_repo_hygiene).
# Reads CONTROL_OBJS, LIB_SIM, SIM_LDLIBS and LIB_RENDER from the control, sim and
# render fragments.

# The benchmarks under tools/bench/ drive the simulated cell and the detector: they see
# src/, and sim/ and vision/ by qualified names ("sim/simloop.h", from the repository's
# root), never test/ (the shared fake arm and harness are test code: test_repo_hygiene).
$(B)/obj/tools/%.o: INC = -Isrc -I. $(GEN_INC)
BENCH_CELL := $(B)/bench/bench_cell
$(BENCH_CELL): $(call objs_of,test/bench/bench_cell.c test/bench/osc_count.c tools/bench/cell_bound.c \
                              test/harness/lockstep/lockstep.c) \
               $(CONTROL_OBJS) $(LIB_SIM) $(LIB_RENDER) $(C_LIBS)
	$(link)
$(BENCH_CELL): EXTRA_LDLIBS += $(SIM_LDLIBS)

# The bound bench_cell's efficiency divides by (tools/bench/cell_bound.h), unit-tested.
$(B)/test/test_cell_bound: $(call objs_of,tools/bench/cell_bound.c)
# Its oscillation count (test/bench/osc_count.h), unit-tested.
$(B)/test/test_osc_count: $(call objs_of,test/bench/osc_count.c)

BENCH_CELL_ARGS ?= --runs 50
.PHONY: bench-cell
bench-cell: deps
	@$(MAKE) --no-print-directory $(BENCH_CELL)
	@$(BENCH_CELL) $(BENCH_CELL_ARGS)

# The bus's message authentication cost (BENCH bus), part of `make bench`.
BENCHES += $(B)/bench/bench_auth
$(B)/bench/bench_auth: $(call objs_of,tools/bench/bench_auth.c) $(C_LIBS)
	$(link)
