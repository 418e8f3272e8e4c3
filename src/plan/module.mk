# Planning cores of duet-control (src/plan/*.c into $(LIB_PLAN), which is in C_LIBS):
# the priority FSM, task allocation, iAPF, PD and the safety layer. Pure C99 on top of
# src/core (math3d, kin): no bus, no I/O, no allocation; durations in seconds.
$(LIB_PLAN): $(call objs_of,$(wildcard src/plan/*.c))
