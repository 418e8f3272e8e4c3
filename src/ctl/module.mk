# duet-ctl: the operator's command line (enable, pause, resume, stop, home, clear-faults, speed, status).
BINS += $(B)/bin/duet-ctl
$(B)/bin/duet-ctl: $(call objs_of,$(wildcard src/ctl/*.c)) $(C_LIBS)
	$(link)
