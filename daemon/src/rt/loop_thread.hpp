#pragma once
/// @file The control loop's thread as a role the compiler checks: the loop's period and the
/// plant's real-time side (read, write and what the loop asks of it each period) say
/// QBEAM_REQUIRES(rt::loop_thread), and only the thread that runs the loop takes it
/// (ControlLoop::run, the identify command's recording thread, and a test that plays the loop).

#include "qbeam/core/thread_safety.hpp"

namespace qbeam::rt {

/// Held by the thread that runs the control loop, for as long as it runs it.
inline ThreadRole loop_thread;

}  // namespace qbeam::rt
