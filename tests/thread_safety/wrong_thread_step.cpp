// Must not compile: ControlLoop::step() from a thread that is not the loop's (it has not taken
// rt::loop_thread). tests/CMakeLists.txt expects clang's error naming step and loop_thread.
#include "loop/control_loop.hpp"

void step_from_another_thread(qbeam::daemon::ControlLoop& loop) { loop.step(); }
