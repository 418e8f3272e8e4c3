# Kortex protocol library: our .proto subset compiled by protoc-c into build/gen,
# the codec, the non-blocking client and the server core (all in $(LIB_KORTEX)).
# Also: the libFuzzer target (`make fuzz`, and a bounded run in `make check`).

KORTEX_PROTO   := src/kortex/proto/kortex.proto
KORTEX_GEN_DIR := $(B)/gen/kortex/proto
KORTEX_PB_C    := $(KORTEX_GEN_DIR)/kortex.pb-c.c
KORTEX_STAMP   := $(B)/gen/.kortex.stamp

# protoc-c writes build/gen/kortex/proto/kortex.pb-c.{c,h}; included as
# "kortex/proto/kortex.pb-c.h" (-I$(B)/gen is in CPPFLAGS).
$(KORTEX_STAMP): $(KORTEX_PROTO)
	@mkdir -p $(B)/gen
	protoc-c --proto_path=src --c_out=$(B)/gen $(KORTEX_PROTO)
	@test -s $(KORTEX_PB_C) && test -s $(KORTEX_GEN_DIR)/kortex.pb-c.h
	@touch $@
$(KORTEX_PB_C): $(KORTEX_STAMP) ;
GEN_STAMPS += $(KORTEX_STAMP)

# Generated code: relaxed flags, like the LCM types.
KORTEX_PB_O := $(B)/obj/gen/kortex/kortex.pb-c.o
$(KORTEX_PB_O): $(KORTEX_PB_C) $(KORTEX_STAMP)
	@mkdir -p $(@D)
	$(CC) $(GEN_CFLAGS) -I$(B)/gen $(PKG_C) -c $< -o $@
$(LIB_KORTEX): $(KORTEX_PB_O)

# ---------------------------------------------------------------------------
# libFuzzer target: frame parser, stream reassembly and every payload decoder,
# built with clang, ASan and UBSan from the same sources (own objects).
FUZZ_CC       ?= clang
FUZZ_FLAGS    := -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined
FUZZ_BIN      := $(B)/fuzz/fuzz_kortex
FUZZ_CORPUS   := $(B)/fuzz/corpus_kortex
FUZZ_SRCS     := test/fuzz/fuzz_kortex.c src/kortex/kortex_codec.c
$(FUZZ_BIN): $(FUZZ_SRCS) $(KORTEX_PB_C) $(KORTEX_STAMP) src/kortex/kortex_codec.h
	@mkdir -p $(@D)
	$(FUZZ_CC) $(FUZZ_FLAGS) -std=c99 -D_POSIX_C_SOURCE=200809L -Wall -Wextra -Isrc -I$(B)/gen \
	  $(PKG_C) $(FUZZ_SRCS) $(KORTEX_PB_C) -o $@ $(shell pkg-config --libs libprotobuf-c)

# Seeds are generated (valid frames of every message) by the target itself.
FUZZ_SEED_CMD = mkdir -p $(FUZZ_CORPUS) && \
	FUZZ_KORTEX_WRITE_SEEDS=$(FUZZ_CORPUS) $(FUZZ_BIN) -runs=0 >/dev/null 2>&1 || true
# Crash reproducers go to build/fuzz/, never into the source tree.
FUZZ_RUN_FLAGS := -max_len=4096 -rss_limit_mb=1024 -artifact_prefix=$(B)/fuzz/

.PHONY: fuzz fuzz-check
# Long run: FUZZ_TIME seconds (default 1 h).
FUZZ_TIME ?= 3600
fuzz: $(FUZZ_BIN)
	@$(FUZZ_SEED_CMD)
	$(FUZZ_BIN) -max_total_time=$(FUZZ_TIME) $(FUZZ_RUN_FLAGS) $(FUZZ_CORPUS)

# Bounded run for `make check` (about 60 s).
FUZZ_CHECK_TIME ?= 60
fuzz-check: $(FUZZ_BIN)
	@$(FUZZ_SEED_CMD)
	@echo "=== fuzz_kortex ($(FUZZ_CHECK_TIME) s)"
	@$(FUZZ_BIN) -max_total_time=$(FUZZ_CHECK_TIME) $(FUZZ_RUN_FLAGS) -print_final_stats=1 $(FUZZ_CORPUS) 2>&1 | grep -E 'Done|stat::number_of_executed_units|ERROR|SUMMARY|crash' ; \
	  test $${PIPESTATUS[0]} -eq 0
TEST_EXTRA += fuzz-check
