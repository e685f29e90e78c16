#include "engine/dft.h"

#include <fftw3.h>

#include <algorithm>
#include <cstring>
#include <memory>
#include <mutex>
#include <new>
#include <type_traits>
#include <utility>
#include <vector>

#include "engine/samples.h"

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

// A transform's buffer. A large one is one of the engine's kept sample
// blocks (engine/samples.h): page-aligned, as fftw_malloc's are, so a kept
// plan applies to it, and free of page faults point after point, which
// glibc's own reuse of blocks this size is not once the samples no longer
// pass through it. A small one comes from fftw_malloc.
struct BufferFree {
  size_t bytes;
  void operator()(void* p) const {
    if (bytes >= samples_internal::kKeptFrom) {
      samples_internal::GiveKept(p, bytes);
    } else {
      fftw_free(p);
    }
  }
};

template <typename T>
std::unique_ptr<T, BufferFree> Buffer(size_t count) {
  const size_t bytes = sizeof(T) * count;
  void* p =
      bytes >= samples_internal::kKeptFrom ? samples_internal::TakeKept(bytes) : fftw_malloc(bytes);
  if (p == nullptr) throw std::bad_alloc();
  return std::unique_ptr<T, BufferFree>(static_cast<T*>(p), BufferFree{bytes});
}

using Plan = std::shared_ptr<std::remove_pointer_t<fftw_plan>>;

// Plans by transform length, kept across calls: making one costs more than
// executing it (for the default record's N = 1,047,198 = 2 * 3 * 174533,
// 56 ms to plan against 22 ms to run), and every point of a sweep has the
// same N. FFTW_ESTIMATE plans are a pure function of the length and the
// buffers' alignment (fftw_malloc's, always the same), so a kept plan
// computes what a fresh one would, bit for bit; new-array execution is
// thread safe. The few most recent lengths are kept; a plan still running
// elsewhere when evicted is destroyed when that call is done with it.
Plan PlanFor(int n) {
  constexpr size_t kKept = 8;
  static auto* kept = new std::vector<std::pair<int, Plan>>();  // never destroyed
  Plan evicted;  // released after the lock: its deleter takes the lock too
  std::lock_guard<std::mutex> lock(PlannerMutex());
  for (const auto& [length, plan] : *kept) {
    if (length == n) return plan;
  }
  std::unique_ptr<double, FftwFree> in(static_cast<double*>(fftw_malloc(sizeof(double) * n)));
  std::unique_ptr<fftw_complex, FftwFree> out(
      static_cast<fftw_complex*>(fftw_malloc(sizeof(fftw_complex) * (n / 2 + 1))));
  Plan plan(fftw_plan_dft_r2c_1d(n, in.get(), out.get(), FFTW_ESTIMATE), [](fftw_plan p) {
    std::lock_guard<std::mutex> destroy_lock(PlannerMutex());
    fftw_destroy_plan(p);
  });
  if (kept->size() == kKept) {
    evicted = std::move(kept->front().second);
    kept->erase(kept->begin());
  }
  kept->emplace_back(n, plan);
  return plan;
}

}  // namespace

std::vector<std::complex<double>> RealDft(absl::Span<const double> x, size_t max_bins) {
  const int n = static_cast<int>(x.size());
  const int full = n / 2 + 1;
  // Both kinds of buffer are aligned at least as fftw_malloc aligns (a page
  // is), as the plan's own were, so a kept plan applies to them whatever the
  // caller's allocation.
  const auto in = Buffer<double>(n);
  const auto out = Buffer<fftw_complex>(full);
  const Plan plan = PlanFor(n);
  std::memcpy(in.get(), x.data(), sizeof(double) * n);
  fftw_execute_dft_r2c(plan.get(), in.get(), out.get());
  const int half = static_cast<int>(std::min<size_t>(
      full, max_bins == static_cast<size_t>(-1) ? static_cast<size_t>(full) : max_bins + 1));
  std::vector<std::complex<double>> result(half);
  for (int m = 0; m < half; ++m) result[m] = {out.get()[m][0], out.get()[m][1]};
  return result;
}

}  // namespace clpsweep::engine
