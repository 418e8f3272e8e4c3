# Cell-level tools: the iAPF versus classic APF benchmark (`make bench-cell`).
# Reads CONTROL_OBJS, LIB_SIM and SIM_LDLIBS from the control and sim fragments.
BENCH_CELL := $(B)/bench/bench_cell
$(BENCH_CELL): $(call objs_of,tools/bench/bench_cell.c) $(CONTROL_OBJS) $(LIB_SIM) $(B)/lib/libduet_render.a $(C_LIBS)
	$(link)
$(BENCH_CELL): EXTRA_LDLIBS += $(SIM_LDLIBS)

BENCH_CELL_ARGS ?= --runs 50
.PHONY: bench-cell
bench-cell: deps
	@$(MAKE) --no-print-directory $(BENCH_CELL)
	@$(BENCH_CELL) $(BENCH_CELL_ARGS)

# The bus's message authentication cost (BENCH bus), part of `make bench`.
BENCHES += $(B)/bench/bench_auth
$(B)/bench/bench_auth: $(call objs_of,tools/bench/bench_auth.c) $(C_LIBS)
	$(link)
