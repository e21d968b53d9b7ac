#include "rt/thread.hpp"

#include <sched.h>
#include <sys/mman.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace qbeam::rt {
namespace {

/// Touches the first kPrefaultBytes of the calling thread's stack, so that its first periods do
/// not page-fault.
void prefault_stack() {
  std::array<char, kPrefaultBytes> stack;
  std::memset(stack.data(), 0, stack.size());
  asm volatile("" : : "r"(stack.data()) : "memory");  // keep the writes
}

}  // namespace

FifoThread::FifoThread(const FifoThreadOptions& options, std::function<void()> body)
    : body_(std::move(body)), name_(options.name.substr(0, 15)) {
  pthread_attr_t attr;
  pthread_attr_init(&attr);
  pthread_attr_setstacksize(&attr,
                            std::max(options.stack_bytes, 2 * kPrefaultBytes) + kStackTlsReserve);
  pthread_attr_setinheritsched(&attr, PTHREAD_EXPLICIT_SCHED);
  pthread_attr_setschedpolicy(&attr, SCHED_FIFO);
  sched_param sp{};
  sp.sched_priority = options.priority;
  pthread_attr_setschedparam(&attr, &sp);
  if (options.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(static_cast<std::size_t>(options.cpu), &set);
    pthread_attr_setaffinity_np(&attr, sizeof set, &set);
  }
  int rc = 0;
  if (options.priority > 0) {
    rc = pthread_create(&thread_, &attr, &FifoThread::main, this);
    realtime_ = rc == 0;
    if (!realtime_) {
      warning_ = std::string("no SCHED_FIFO for the ") + options.role + " thread (" +
                 std::strerror(rc) + "); running it on SCHED_OTHER";
    }
  }
  if (!realtime_) {  // SCHED_OTHER: asked for (priority 0) or all that is allowed
    pthread_attr_setinheritsched(&attr, PTHREAD_INHERIT_SCHED);
    rc = pthread_create(&thread_, &attr, &FifoThread::main, this);
  }
  pthread_attr_destroy(&attr);
  if (rc != 0) {
    throw std::runtime_error("cannot start the " + options.role + " thread: " + std::strerror(rc));
  }
  joinable_ = true;
}

FifoThread::~FifoThread() { join(); }

std::string keep_off_cpu(int cpu) {
  if (cpu < 0) {
    return {};
  }
  cpu_set_t set;
  CPU_ZERO(&set);
  if (const int rc = pthread_getaffinity_np(pthread_self(), sizeof set, &set); rc != 0) {
    return std::string("cannot read the CPUs: ") + std::strerror(rc);
  }
  CPU_CLR(static_cast<std::size_t>(cpu), &set);
  if (CPU_COUNT(&set) == 0) {
    return "CPU " + std::to_string(cpu) + " is the only one the process may use";
  }
  if (const int rc = pthread_setaffinity_np(pthread_self(), sizeof set, &set); rc != 0) {
    return std::string("cannot set the CPUs: ") + std::strerror(rc);
  }
  return {};
}

void FifoThread::join() {
  if (joinable_) {
    pthread_join(thread_, nullptr);
    joinable_ = false;
  }
}

void* FifoThread::main(void* self) {
  auto* thread = static_cast<FifoThread*>(self);
  // Named by itself, before its body runs (named from outside, a short body may finish first).
  pthread_setname_np(pthread_self(), thread->name_.c_str());
  prefault_stack();
  thread->body_();
  return nullptr;
}

std::string lock_memory() {
  // Locking future mappings whole (MCL_FUTURE without MCL_ONFAULT) would populate each new
  // thread's stack inside pthread_create: a burst of new connections then cost the loop periods.
  if (mlockall(MCL_CURRENT) != 0 || mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT) != 0) {
    return std::strerror(errno);
  }
  return {};
}

void set_default_stack_size(std::size_t bytes) {
  pthread_attr_t defaults;
  pthread_attr_init(&defaults);
  pthread_attr_setstacksize(&defaults, bytes + kStackTlsReserve);
  pthread_setattr_default_np(&defaults);
  pthread_attr_destroy(&defaults);
}

}  // namespace qbeam::rt
