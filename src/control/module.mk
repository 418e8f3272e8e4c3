# duet-control: the planner process (src/control) and its benchmark.
CONTROL_OBJS := $(call objs_of,src/control/control.c src/control/operator.c)
BINS += $(B)/bin/duet-control
$(B)/bin/duet-control: $(call objs_of,src/control/main.c) $(CONTROL_OBJS) $(C_LIBS)
	$(link)

# Tests that drive control_step() directly link the planner object.
$(B)/test/test_control_process: $(CONTROL_OBJS)
$(B)/test/test_control_cycle: $(CONTROL_OBJS)
$(B)/test/test_control_inputs: $(CONTROL_OBJS)
$(B)/test/test_control_operator: $(CONTROL_OBJS)

BENCHES += $(B)/bench/bench_control
$(B)/bench/bench_control: $(call objs_of,test/bench/bench_control.c) $(CONTROL_OBJS) $(HARNESS_OBJS) $(C_LIBS)
	$(link)
# The same closed loop against the simulator's firmware arm model (pure C, in LIB_SIM).
$(B)/test/test_control_fw: $(CONTROL_OBJS) $(LIB_SIM)
$(B)/test/test_control_fw: EXTRA_LDLIBS += $(SIM_LDLIBS)
# The planner restarted in lockstep with the simulated cell (control_t + simloop).
$(B)/test/test_control_restart: $(CONTROL_OBJS) $(LIB_SIM) $(SIM_RENDER_LIB) $(call objs_of,test/harness/lockstep/lockstep.c)
$(B)/test/test_control_restart: EXTRA_LDLIBS += $(SIM_LDLIBS)
# The free lift, the wrist's turn and the descent in lockstep with the simulated cell (control_t + simloop).
LOCKSTEP_TESTS := $(B)/test/test_control_lift $(B)/test/test_control_wrist $(B)/test/test_control_descent \
                  $(B)/test/test_control_latency
$(LOCKSTEP_TESTS): $(CONTROL_OBJS) $(LIB_SIM) $(SIM_RENDER_LIB) $(call objs_of,test/harness/lockstep/lockstep.c)
$(LOCKSTEP_TESTS): EXTRA_LDLIBS += $(SIM_LDLIBS)
$(B)/test/test_control_progress: $(CONTROL_OBJS) $(LIB_SIM) $(SIM_RENDER_LIB)
$(B)/test/test_control_progress: EXTRA_LDLIBS += $(SIM_LDLIBS)
