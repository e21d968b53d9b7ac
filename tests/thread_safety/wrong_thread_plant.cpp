// Must not compile: the plant's real-time read from a thread that is not the loop's, as an HTTP
// handler would if it asked the plant for a reading itself instead of the loop's status.
#include "plant/plant.hpp"

double read_from_another_thread(qbeam::daemon::Plant& plant) { return plant.read().position_m; }
