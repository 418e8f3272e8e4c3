# duet-probe: checks a config file, and echoes every duet message type (bus tests, field checks).
BINS += $(B)/bin/duet-probe
$(B)/bin/duet-probe: $(call objs_of,$(wildcard src/probe/*.c)) $(C_LIBS)
	$(link)
