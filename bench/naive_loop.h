// A naive closed-form CLP simulation, the yardstick for what a whole point
// through the engine costs: each step takes std::cos and std::sin of every
// absolute angle and of the reference phase from libm, builds J and J J^T,
// and applies J^T (J J^T)^-1 to the error, with nothing kept but q (no
// transient logic, no window statistics, no record, no analyses). Built with
// -O3 (bench/CMakeLists.txt); it is not the engine's arithmetic and its
// bits are not compared, only its cost.
#ifndef CLPSWEEP_BENCH_NAIVE_LOOP_H_
#define CLPSWEEP_BENCH_NAIVE_LOOP_H_

#include <cstdint>
#include <vector>

namespace clpsweep::bench {

// Runs `steps` CLP steps of the arm with links `links` from q (rad, updated
// in place) along the circle (r, rho, w0) at step dt; returns the steps run
// (fewer when det(J J^T) <= 1e-10). REQUIRES: 1 <= links.size() <= 64,
// q.size() == links.size().
int64_t NaiveClpLoop(const std::vector<double>& links, std::vector<double>& q, double r,
                     double rho, double w0, double dt, int64_t steps);

}  // namespace clpsweep::bench

#endif  // CLPSWEEP_BENCH_NAIVE_LOOP_H_
