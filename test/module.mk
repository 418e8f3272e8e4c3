# test/: the fault drills of `make faults` (test/faults/faults.c, issue 16). The unit,
# integration and script tests are found by the top-level Makefile's wildcards.
# Test code (unit, integration, the harness, the benches under test/bench, the drills)
# sees everything it tests, by qualified names ("sim/simloop.h", "vision/detector.h",
# "tools/bench/cell_bound.h": the repository's root), and test/ itself:
# "harness/harness.h", "unit/test_kortex_arm.h". No -Isim or -Ivision: a bare sim/ or
# vision/ name does not resolve here (test_repo_hygiene checks).
$(B)/obj/test/%.o $(B)/debug/obj/test/%.o: INC = -Isrc -I. -Itest $(GEN_INC)
FAULTS_BIN := $(B)/faults/duet-faults
$(FAULTS_BIN): $(call objs_of,test/faults/faults.c) $(HARNESS_OBJS) $(C_LIBS)
	$(link)
all: $(FAULTS_BIN)

# make faults: every drill against the whole simulated cell, in the private network
# namespace (a few minutes); ends with one `EVAL faults ...` line. `make test` runs the
# short subset (test/scripts/test_faults_quick).
.PHONY: faults faults-run
faults: deps
	@$(MAKE) --no-print-directory faults-run
faults-run: all
	@test/netns $(FAULTS_BIN)
