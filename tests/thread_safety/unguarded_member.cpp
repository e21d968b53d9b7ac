// Must not compile: a member its mutex guards, written without holding the mutex.
#include "qbeam/core/thread_safety.hpp"

namespace thread_safety_case {

struct Counter {
  qbeam::Mutex mutex;
  int count QBEAM_GUARDED_BY(mutex) = 0;
};

}  // namespace thread_safety_case

void count_without_the_lock(thread_safety_case::Counter& counter) { ++counter.count; }
