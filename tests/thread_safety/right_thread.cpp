// Compiles: the control case of the thread-safety tests. The loop's period and the plant's
// real-time side called as the loop's thread does, a guarded member under its mutex. If this
// stops compiling, the failures of the other cases below prove nothing.
#include "loop/control_loop.hpp"
#include "plant/plant.hpp"
#include "qbeam/core/thread_safety.hpp"

namespace thread_safety_case {

struct Counter {
  qbeam::Mutex mutex;
  int count QBEAM_GUARDED_BY(mutex) = 0;
};

}  // namespace thread_safety_case

void step_as_the_loop(qbeam::daemon::ControlLoop& loop, qbeam::daemon::Plant& plant) {
  const qbeam::OnThread on_loop(qbeam::rt::loop_thread);
  loop.step();
  (void)plant.read();
}

void count_under_the_lock(thread_safety_case::Counter& counter) {
  const qbeam::MutexLock lock(counter.mutex);
  ++counter.count;
}
