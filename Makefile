# duet: one entry point. `make sim` and `make test` work on a fresh Debian 12 machine.
#
# Layout of the build (never committed): build/lcmtypes (generated C, Java, Python),
# build/obj (objects mirroring the source tree), build/lib, build/bin, build/test,
# build/bench, build/venv (pinned Python tools).
#
# Each area adds its library objects, programs, tests and benchmarks in its own fragment
# (module.mk, listed in FRAGMENTS below), appending to BINS, BENCHES, TEST_EXTRA and
# target-specific EXTRA_LDLIBS, and says which folders its objects may include (INC).

SHELL       := /bin/bash
.DEFAULT_GOAL := all
B           := build
PREFIX      ?= /usr/local

CC          ?= cc
CXX         ?= g++
OPT         ?= -O2 -g
# Our code: C99, strict. Generated code gets its own, quieter flags (lcm-gen's
# --c-typeinfo output trips -Wcast-function-type and -Wunused-parameter).
WARN        := -Wall -Wextra -Wpedantic -Werror
DUET_CFLAGS := -std=c99 -D_POSIX_C_SOURCE=200809L $(WARN) $(OPT) -fno-strict-aliasing
DUET_CXXFLAGS := -std=c++17 $(WARN) $(OPT)
GEN_CFLAGS  := -std=gnu99 $(OPT) -w
CPPFLAGS    := -MMD -MP
# Include paths by fragment, set on the object patterns (pattern-specific INC; the
# longest match wins, so a fragment's $(B)/obj/<folder>/%.o overrides the default).
# The default, for src/ (production) and for any fragment that says nothing: src/ and
# the generated headers only, so production code cannot reach sim/, vision/ or test/
# (a quoted include still finds its own folder first: sim/ includes "world.h").
# Wider paths are granted by the fragments: vision/ adds -Ivision (its own folder, for
# vision/tools/), the benches under tools/ add the repository's root (-I.: "sim/simloop.h",
# "vision/detector.h"), test/ adds the root and -Itest (the harness as
# "harness/harness.h", the fake arm as "unit/test_kortex_arm.h"). A sim/ or vision/
# header is never found by its bare name outside its own folder (test_repo_hygiene).
GEN_INC     := -I$(B)/lcmtypes/c -I$(B)/gen
SRC_INC     := -Isrc $(GEN_INC)
$(B)/obj/%.o $(B)/debug/obj/%.o: INC = $(SRC_INC)

# pkg-config is evaluated lazily (=) so that `make deps` can install it first.
PKG_C       = $(shell pkg-config --cflags lcm libconfig libsystemd libprotobuf-c libsodium 2>/dev/null)
PKG_LIBS    = $(shell pkg-config --libs lcm libconfig libsystemd libprotobuf-c libsodium 2>/dev/null) -lm -lpthread
CMOCKA_LIBS = -lcmocka
LINKER      = $(CC)

# ---------------------------------------------------------------------------
# Top-level targets. `test`, `sim` and `bench` install dependencies first, then
# build in a sub-make so that pkg-config sees the installed packages.
.PHONY: all deps test check sim spy bench install clean help
help:
	@echo "make sim | test | bench | spy | deps | all | install | clean | eval-camera | eval-calibrate"

deps:
	@tools/deps.sh
	@$(MAKE) --no-print-directory venv camera-venv

test: deps
	@$(MAKE) --no-print-directory check

# make sim SIM_ARGS="--headless --speed 4 --random 7"
sim: deps
	@$(MAKE) --no-print-directory all
	@tools/launcher $(SIM_ARGS)

bench: deps
	@$(MAKE) --no-print-directory bench-run

spy: deps
	@$(MAKE) --no-print-directory $(B)/lcmtypes/duet_types.jar
	@tools/spy

# ---------------------------------------------------------------------------
# LCM types -> C (build/lcmtypes/c), Java jar (lcm-spy), Python (tools).
# lcm-gen exits 0 even when it fails, so the recipe checks every expected file.
LCM_FILES   := $(sort $(wildcard lcmtypes/*.lcm))
LCM_NAMES   := $(patsubst lcmtypes/%.lcm,%,$(LCM_FILES))
LCM_C_SRCS  := $(patsubst %,$(B)/lcmtypes/c/duet_%.c,$(LCM_NAMES))
LCM_C_HDRS  := $(patsubst %,$(B)/lcmtypes/c/duet_%.h,$(LCM_NAMES))
LCM_STAMP   := $(B)/lcmtypes/.stamp

$(LCM_STAMP): $(LCM_FILES) tools/lcmgen
	@tools/lcmgen $(B)/lcmtypes $(LCM_FILES)
	@touch $@

# Headers too: objects that include them (found by -MMD) rebuild in the same run.
$(LCM_C_SRCS) $(LCM_C_HDRS): $(LCM_STAMP) ;

$(B)/obj/lcmtypes/%.o: $(B)/lcmtypes/c/%.c $(LCM_STAMP)
	@mkdir -p $(@D)
	$(CC) $(GEN_CFLAGS) -I$(B)/lcmtypes/c $(PKG_C) -c $< -o $@

LIB_LCMTYPES := $(B)/lib/libduet_lcmtypes.a
$(LIB_LCMTYPES): $(patsubst $(B)/lcmtypes/c/%.c,$(B)/obj/lcmtypes/%.o,$(LCM_C_SRCS))

$(B)/lcmtypes/duet_types.jar: $(LCM_STAMP)
	@mkdir -p $(B)/lcmtypes/classes
	javac -nowarn -d $(B)/lcmtypes/classes -cp /usr/share/java/lcm.jar $$(find $(B)/lcmtypes/java -name '*.java')
	jar cf $@ -C $(B)/lcmtypes/classes .

objs_of = $(patsubst %.c,$(B)/obj/%.o,$(patsubst %.cpp,$(B)/obj/%.o,$(1)))

# Libraries by area: pure maths, planning, Kortex protocol, process plumbing. Named
# here, as every program links them; each is filled by its own fragment.
LIB_CORE    := $(B)/lib/libduet_core.a
LIB_PLAN    := $(B)/lib/libduet_plan.a
LIB_KORTEX  := $(B)/lib/libduet_kortex.a
LIB_COMMON  := $(B)/lib/libduet_common.a
C_LIBS      := $(LIB_CORE) $(LIB_PLAN) $(LIB_KORTEX) $(LIB_COMMON) $(LIB_LCMTYPES)

# Link: objects, then every static library in one group (order-free), then system libs.
define link
	@mkdir -p $(@D)
	$(LINKER) $(LDFLAGS) -o $@ $(filter %.o,$^) -Wl,--start-group $(filter %.a,$^) -Wl,--end-group $(EXTRA_LDLIBS) $(PKG_LIBS)
endef

# The process harness and fixtures (test/harness), linked by tests, benches and drills;
# the CMocka binaries also link the main() they share (test/harness/test_main.h).
TEST_MAIN_OBJ := $(call objs_of,test/harness/test_main.c)
HARNESS_OBJS := $(filter-out $(TEST_MAIN_OBJ),$(call objs_of,$(wildcard test/harness/*.c)))
GEN_STAMPS  := $(LCM_STAMP)
BINS        :=
BENCHES     :=
TEST_EXTRA  :=

# Area fragments, in dependency order: a fragment may use the variables of those before
# it (render before sim, sim before control, which links LIB_SIM; tools and test last).
# A new folder gets a module.mk and a line here.
FRAGMENTS   := src/core src/plan src/common src/kortex src/render sim src/control \
               src/driver src/ctl src/probe src/configtool src/camera vision tools test
include $(patsubst %,%/module.mk,$(FRAGMENTS))

# ---------------------------------------------------------------------------
# Our objects. Everything generated is made before anything is compiled.
$(B)/obj/%.o: %.c | $(GEN_STAMPS)
	@mkdir -p $(@D)
	$(CC) $(INC) $(CPPFLAGS) $(DUET_CFLAGS) $(PKG_C) $(EXTRA_CFLAGS) -c $< -o $@

$(B)/obj/%.o: %.cpp | $(GEN_STAMPS)
	@mkdir -p $(@D)
	$(CXX) $(INC) $(CPPFLAGS) $(DUET_CXXFLAGS) $(PKG_C) $(EXTRA_CXXFLAGS) -c $< -o $@

$(B)/lib/%.a:
	@mkdir -p $(@D)
	@rm -f $@
	ar rcs $@ $^

# ---------------------------------------------------------------------------
# Tests. Every test/unit/test_*.c is a CMocka binary; every test/integration/test_*.c
# is one too, run inside a private network namespace by test/run.
UNIT_TESTS  := $(patsubst test/unit/%.c,$(B)/test/%,$(wildcard test/unit/test_*.c))
INTEG_TESTS := $(patsubst test/integration/%.c,$(B)/test/%,$(wildcard test/integration/test_*.c))
# Script tests (tools, units, plots): executables under test/scripts, run in the namespace.
SCRIPT_TESTS := $(wildcard test/scripts/test_*)

$(B)/test/%: $(B)/obj/test/unit/%.o $(TEST_MAIN_OBJ) $(HARNESS_OBJS) $(C_LIBS)
	$(link) $(CMOCKA_LIBS)
$(B)/test/%: $(B)/obj/test/integration/%.o $(TEST_MAIN_OBJ) $(HARNESS_OBJS) $(C_LIBS)
	$(link) $(CMOCKA_LIBS)


# Asserts. Debug builds check the invariants that the headers of src/core and src/plan
# state (non-NULL pointers, ranges, units; never untrusted input, which is validated).
# Release builds (OPT = -O2 -g) keep them too, as they always have (NDEBUG is never
# defined): they are a few compares per call, and a violated invariant is a programming
# error in a process that steers arms; aborting it is the safe failure (the driver's
# deadman zeroes the twist and sends Stop within 100 ms, and the launcher or systemd
# restarts the planner), where going on would compute a twist from garbage. Building
# with OPT='-O2 -DNDEBUG' drops them; check-debug below still runs the core and plan unit
# tests with them on (-UNDEBUG) and under UBSan, whatever OPT says. test_core_segdist is
# left to core-ubsan (src/core/module.mk), which builds it the same way.
DEBUG_CFLAGS := -std=c99 -D_POSIX_C_SOURCE=200809L $(WARN) -O1 -g -UNDEBUG -fno-strict-aliasing \
                -fsanitize=undefined -fno-sanitize-recover=all
DEBUG_SRCS   := $(wildcard src/core/*.c src/plan/*.c)
DEBUG_OBJS   := $(patsubst %.c,$(B)/debug/obj/%.o,$(DEBUG_SRCS))
DEBUG_TESTS  := $(patsubst test/unit/%.c,$(B)/debug/test/%,$(filter-out test/unit/test_core_segdist.c,\
                $(wildcard test/unit/test_core_*.c test/unit/test_plan_*.c test/unit/test_math3d.c)))
$(B)/debug/obj/%.o: %.c | $(GEN_STAMPS)
	@mkdir -p $(@D)
	$(CC) $(INC) $(CPPFLAGS) $(DEBUG_CFLAGS) $(PKG_C) -c $< -o $@
# The debug core and plan objects come first, so the linker takes no member of
# libduet_core.a or libduet_plan.a; the other libraries are the release ones. The tests'
# main() is the harness's (test/harness/test_main.h).
$(B)/debug/test/%: $(B)/debug/obj/test/unit/%.o $(patsubst $(B)/%,$(B)/debug/%,$(TEST_MAIN_OBJ)) $(DEBUG_OBJS) $(C_LIBS)
	@mkdir -p $(@D)
	$(CC) -fsanitize=undefined -o $@ $(filter %.o,$^) -Wl,--start-group $(filter %.a,$^) -Wl,--end-group \
		$(PKG_LIBS) $(CMOCKA_LIBS)
.PHONY: check-debug
check-debug: $(DEBUG_TESTS)
	@set -e; for t in $^; do $$t >$$t.log 2>&1 || { cat $$t.log; echo "check-debug: $$t failed"; exit 1; }; done
	@echo "check-debug: $(words $^) core and plan unit tests passed with asserts on, under -fsanitize=undefined"
TEST_EXTRA += check-debug

all: $(BINS) $(UNIT_TESTS) $(INTEG_TESTS) $(B)/lcmtypes/duet_types.jar $(B)/run/bus.key

# The simulated cell's bus key (config/sim.conf bus.key_file; src/common/auth.h): made
# once per checkout, never committed. The real cell's is made by `make install`.
$(B)/run/bus.key:
	@mkdir -p $(@D)
	@umask 077 && head -c 32 /dev/urandom > $@

check: all $(TEST_EXTRA)
	@test/run $(UNIT_TESTS) -- $(INTEG_TESTS) $(SCRIPT_TESTS)

bench-run: $(BENCHES) $(BINS)
	@set -e; for b in $(BENCHES); do echo "== $$b"; $$b; done

# ---------------------------------------------------------------------------
# Python tools venv (pinned): plots and log analysis.
# Debian's interpreter (python3-venv from deps) so the venv does not depend on a
# user-installed Python.
PYTHON ?= $(firstword $(wildcard /usr/bin/python3) python3)
VENV := $(B)/venv
venv: $(VENV)/.stamp
$(VENV)/.stamp: tools/requirements.txt
	@$(PYTHON) -m venv $(VENV)
	@$(VENV)/bin/pip install -q --disable-pip-version-check -r tools/requirements.txt
	@touch $@
.PHONY: venv

install: all
	tools/install.sh "$(PREFIX)"

clean:
	rm -rf $(B)

.SECONDARY:

-include $(shell find $(B)/obj $(B)/debug/obj -name '*.d' 2>/dev/null)
