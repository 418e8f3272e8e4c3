/* control: the closed-loop pick-and-place of test_control_cycle.c, with the arms driven
 * by the simulator's firmware model (sim/arm_fw: DLS IK with limit handling, pose
 * reference, acceleration limits) instead of the test's own kinematic integration. */
#define CYCLE_USE_FW 1
#include "integration/test_control_cycle.c"
