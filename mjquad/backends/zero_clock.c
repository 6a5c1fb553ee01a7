// A clock that always reads 0, for MuJoCo's mjcb_time callback.
//
// Without a callback MuJoCo times every stage of mj_step with clock_gettime: with RK4 that is
// dozens of calls per step, a third of the drone's physics time. Installed while the batched
// environment steps (mjquad.backends.mujoco_cpu), it turns that timing off; mjData.timer then
// reads 0, which nothing in mjquad uses.

double mjq_zero_clock(void) {
  return 0.0;
}
