#include "engine/dft.h"

#include <fftw3.h>

#include <algorithm>
#include <cstring>
#include <memory>
#include <mutex>

namespace clpsweep::engine {
namespace {

// FFTW's planner keeps global state; only fftw_execute* is thread safe.
std::mutex& PlannerMutex() {
  static std::mutex mutex;
  return mutex;
}

struct FftwFree {
  void operator()(void* p) const { fftw_free(p); }
};

}  // namespace

std::vector<std::complex<double>> RealDft(absl::Span<const double> x, size_t max_bins) {
  const int n = static_cast<int>(x.size());
  const int full = n / 2 + 1;
  // fftw_malloc'd buffers are always aligned alike, so the planner picks the
  // same codelets whatever the caller's allocation.
  std::unique_ptr<double, FftwFree> in(static_cast<double*>(fftw_malloc(sizeof(double) * n)));
  std::unique_ptr<fftw_complex, FftwFree> out(
      static_cast<fftw_complex*>(fftw_malloc(sizeof(fftw_complex) * full)));
  fftw_plan plan;
  {
    std::lock_guard<std::mutex> lock(PlannerMutex());
    plan = fftw_plan_dft_r2c_1d(n, in.get(), out.get(), FFTW_ESTIMATE);
  }
  std::memcpy(in.get(), x.data(), sizeof(double) * n);
  fftw_execute(plan);
  {
    std::lock_guard<std::mutex> lock(PlannerMutex());
    fftw_destroy_plan(plan);
  }
  const int half = static_cast<int>(std::min<size_t>(
      full, max_bins == static_cast<size_t>(-1) ? static_cast<size_t>(full) : max_bins + 1));
  std::vector<std::complex<double>> result(half);
  for (int m = 0; m < half; ++m) result[m] = {out.get()[m][0], out.get()[m][1]};
  return result;
}

}  // namespace clpsweep::engine
