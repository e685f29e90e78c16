#include "bench/naive_loop.h"

#include <cmath>

namespace clpsweep::bench {

namespace {

// K > 0: the joint count known to the compiler (the loops unrolled, as a
// loop written for one robot would be); K = 0: links.size().
template <int K>
int64_t Loop(const std::vector<double>& links, std::vector<double>& q, double r, double rho,
             double w0, double dt, int64_t steps) {
  const int k = K > 0 ? K : static_cast<int>(links.size());
  double jx[64], jy[64];
  for (int64_t n = 0; n < steps; ++n) {
    // f(q) and J by suffix sums of the link vectors.
    double th = 0;
    double cx[64], cy[64];
    for (int j = 0; j < k; ++j) {
      th += q[j];
      cx[j] = links[j] * std::cos(th);
      cy[j] = links[j] * std::sin(th);
    }
    double sx = 0, sy = 0;
    for (int i = k - 1; i >= 0; --i) {
      sx += cx[i];
      sy += cy[i];
      jx[i] = -sy;
      jy[i] = sx;
    }
    double a = 0, b = 0, c = 0;
    for (int i = 0; i < k; ++i) {
      a += jx[i] * jx[i];
      b += jx[i] * jy[i];
      c += jy[i] * jy[i];
    }
    const double det = a * c - b * b;
    if (!(det > 1e-10)) return n;
    const double phase = w0 * static_cast<double>(n + 1) * dt;
    const double e0 = r + rho * std::cos(phase) - sx;
    const double e1 = rho * std::sin(phase) - sy;
    const double v0 = (c * e0 - b * e1) / det;
    const double v1 = (a * e1 - b * e0) / det;
    for (int i = 0; i < k; ++i) q[i] += jx[i] * v0 + jy[i] * v1;
  }
  return steps;
}

}  // namespace

int64_t NaiveClpLoop(const std::vector<double>& links, std::vector<double>& q, double r,
                     double rho, double w0, double dt, int64_t steps) {
  switch (links.size()) {
    case 3:
      return Loop<3>(links, q, r, rho, w0, dt, steps);
    case 4:
      return Loop<4>(links, q, r, rho, w0, dt, steps);
    default:
      return Loop<0>(links, q, r, rho, w0, dt, steps);
  }
}

}  // namespace clpsweep::bench
