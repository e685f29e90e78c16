#include "engine/dft.h"

#include <fftw3.h>

#include <algorithm>
#include <complex>
#include <cstdint>
#include <cstring>
#include <memory>
#include <mutex>
#include <new>
#include <numbers>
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

enum class PlanKind { kRealForward, kComplexForward, kComplexBackward };

// Plans by kind and transform length, kept across calls: making one costs
// more than executing it (for the default record's N = 1,047,198 =
// 2 * 3 * 174533, 56 ms to plan against 22 ms to run), and every point of a
// sweep has the same N. FFTW_ESTIMATE plans are a pure function of the
// length and the buffers' alignment (fftw_malloc's, always the same), so a
// kept plan computes what a fresh one would, bit for bit; new-array execution
// is thread safe. The real plans are out of place, the complex ones in
// place. The few most recent plans are kept; a plan still running elsewhere
// when evicted is destroyed when that call is done with it.
Plan PlanFor(PlanKind kind, int n) {
  constexpr size_t kKept = 8;
  struct Kept {
    PlanKind kind;
    int n;
    Plan plan;
  };
  static auto* kept = new std::vector<Kept>();  // never destroyed
  Plan evicted;  // released after the lock: its deleter takes the lock too
  std::lock_guard<std::mutex> lock(PlannerMutex());
  for (const Kept& k : *kept) {
    if (k.kind == kind && k.n == n) return k.plan;
  }
  fftw_plan raw = nullptr;
  if (kind == PlanKind::kRealForward) {
    std::unique_ptr<double, FftwFree> in(static_cast<double*>(fftw_malloc(sizeof(double) * n)));
    std::unique_ptr<fftw_complex, FftwFree> out(
        static_cast<fftw_complex*>(fftw_malloc(sizeof(fftw_complex) * (n / 2 + 1))));
    raw = fftw_plan_dft_r2c_1d(n, in.get(), out.get(), FFTW_ESTIMATE);
  } else {
    std::unique_ptr<fftw_complex, FftwFree> data(
        static_cast<fftw_complex*>(fftw_malloc(sizeof(fftw_complex) * n)));
    raw = fftw_plan_dft_1d(n, data.get(), data.get(),
                           kind == PlanKind::kComplexForward ? FFTW_FORWARD : FFTW_BACKWARD,
                           FFTW_ESTIMATE);
  }
  Plan plan(raw, [](fftw_plan p) {
    std::lock_guard<std::mutex> destroy_lock(PlannerMutex());
    fftw_destroy_plan(p);
  });
  if (kept->size() == kKept) {
    evicted = std::move(kept->front().plan);
    kept->erase(kept->begin());
  }
  kept->push_back({kind, n, plan});
  return plan;
}

using Complex = std::complex<double>;

int64_t LargestPrimeFactor(int64_t n) {
  int64_t largest = 1;
  for (int64_t p = 2; p * p <= n; ++p) {
    while (n % p == 0) {
      largest = p;
      n /= p;
    }
  }
  return n > 1 ? n : largest;
}

// The least 2^a 3^b 5^c 7^d >= n: lengths FFTW's codelets handle fastest.
int64_t NextSmooth(int64_t n) {
  int64_t best = int64_t{1} << 62;
  for (int64_t a = 1; a < best; a *= 2) {
    for (int64_t b = a; b < best; b *= 3) {
      for (int64_t c = b; c < best; c *= 5) {
        int64_t d = c;
        while (d < n) d *= 7;
        best = std::min(best, d);
      }
    }
  }
  return best;
}

// exp(-i pi m^2 / h), its phase reduced in integers (m^2 mod 2h), so it is
// accurate for every m. REQUIRES: |m| < 2^31 + 2^30, 0 < h < 2^31.
Complex Chirp(int64_t m, int64_t h) {
  const uint64_t mm = static_cast<uint64_t>(m < 0 ? -m : m);
  int64_t r = static_cast<int64_t>((mm * mm) % static_cast<uint64_t>(2 * h));  // [0, 2h)
  if (r > h) r -= 2 * h;                                                       // (-h, h]
  return std::polar(1.0, -std::numbers::pi * static_cast<double>(r) / static_cast<double>(h));
}

// What the chirp-z transform of a length-h sequence over bins k0 .. k0+J-1
// needs, by (h, k0, J): pre[n] = Chirp(n), post[j] = Chirp(k0 + j), and the
// transform of the convolution kernel b(m) = conj(Chirp(m)),
// m = k0 - (h - 1) .. k0 + J - 1, zero-padded to the smooth length L and
// scaled by 1/L for the unnormalised inverse.
struct ChirpTables {
  int64_t h, k0, j, l;
  std::unique_ptr<fftw_complex, BufferFree> pre;     // h
  std::unique_ptr<fftw_complex, BufferFree> kernel;  // l
  std::vector<Complex> post;                         // j
};

void Put(fftw_complex& to, Complex v) {
  to[0] = v.real();
  to[1] = v.imag();
}

Complex Get(const fftw_complex& from) { return {from[0], from[1]}; }

// to = (ar + i ai) b, without std::complex's check of a NaN product for an
// infinite one (C99 Annex G): its branch made the default record's chirp-z
// transform 12.9 ms instead of 10.6. The inputs are finite, and the bits are
// those of std::complex's product.
void MulTo(fftw_complex& to, double ar, double ai, const fftw_complex& b) {
  to[0] = ar * b[0] - ai * b[1];
  to[1] = ar * b[1] + ai * b[0];
}

// Kept like the plans: every point of a sweep asks for the same tables, and
// building them costs a transform and 2h + J complex exponentials. A pure
// function of (h, k0, J), so a kept table is what a fresh one would be.
std::shared_ptr<const ChirpTables> ChirpTablesFor(int64_t h, int64_t k0, int64_t j) {
  constexpr size_t kKept = 4;
  static std::mutex mutex;
  static auto* kept = new std::vector<std::shared_ptr<const ChirpTables>>();  // never destroyed
  std::lock_guard<std::mutex> lock(mutex);
  for (const auto& t : *kept) {
    if (t->h == h && t->k0 == k0 && t->j == j) return t;
  }
  auto tables = std::make_shared<ChirpTables>();
  tables->h = h;
  tables->k0 = k0;
  tables->j = j;
  tables->l = NextSmooth(h + j - 1);
  const int64_t l = tables->l;
  tables->pre = Buffer<fftw_complex>(static_cast<size_t>(h));
  for (int64_t n = 0; n < h; ++n) Put(tables->pre.get()[n], Chirp(n, h));
  tables->post.resize(static_cast<size_t>(j));
  for (int64_t i = 0; i < j; ++i) tables->post[static_cast<size_t>(i)] = Chirp(k0 + i, h);
  tables->kernel = Buffer<fftw_complex>(static_cast<size_t>(l));
  fftw_complex* kernel = tables->kernel.get();
  const double scale = 1.0 / static_cast<double>(l);
  for (int64_t t = 0; t < l; ++t) {
    const bool inside = t < h + j - 1;
    Put(kernel[t], inside ? std::conj(Chirp(t + k0 - (h - 1), h)) * scale : Complex(0));
  }
  const Plan forward = PlanFor(PlanKind::kComplexForward, static_cast<int>(l));
  fftw_execute_dft(forward.get(), kernel, kernel);
  if (kept->size() == kKept) kept->erase(kept->begin());
  kept->push_back(tables);
  return tables;
}

// Z[k0 + j] = sum_{n<h} z[n] exp(-2 pi i n (k0 + j) / h), j = 0 .. J-1, by
// Bluestein's identity n k = (n^2 + k^2 - (k - n)^2) / 2: a convolution of
// z[n] Chirp(n) with conj(Chirp), done by transforms of the smooth length
// L >= h + J - 1 (so nothing wraps around), then times Chirp(k). z(n) gives
// the sample n = 0 .. h-1.
template <typename Sample>
std::vector<Complex> ChirpZ(int64_t h, int64_t k0, int64_t j, Sample z) {
  const std::shared_ptr<const ChirpTables> tables = ChirpTablesFor(h, k0, j);
  const int64_t l = tables->l;
  const auto work = Buffer<fftw_complex>(static_cast<size_t>(l));
  fftw_complex* a = work.get();
  const fftw_complex* pre = tables->pre.get();
  for (int64_t n = 0; n < h; ++n) {
    const Complex v = z(n);
    MulTo(a[n], v.real(), v.imag(), pre[n]);
  }
  std::memset(static_cast<void*>(a + h), 0, sizeof(fftw_complex) * static_cast<size_t>(l - h));
  fftw_execute_dft(PlanFor(PlanKind::kComplexForward, static_cast<int>(l)).get(), a, a);
  const fftw_complex* kernel = tables->kernel.get();
  for (int64_t i = 0; i < l; ++i) MulTo(a[i], a[i][0], a[i][1], kernel[i]);
  fftw_execute_dft(PlanFor(PlanKind::kComplexBackward, static_cast<int>(l)).get(), a, a);
  std::vector<Complex> out(static_cast<size_t>(j));
  for (int64_t i = 0; i < j; ++i) {
    out[static_cast<size_t>(i)] = tables->post[static_cast<size_t>(i)] * Get(a[i + h - 1]);
  }
  return out;
}

// Bins 0 .. bins-1 of a real record of length n by the chirp-z transform.
// An even record is transformed as n/2 complex samples x[2m] + i x[2m+1],
// whose bins -K .. K (K = bins - 1) give the even and the odd samples'
// transforms by conjugate symmetry; an odd one as n complex samples.
std::vector<Complex> RealDftByChirpZ(absl::Span<const double> x, int64_t bins) {
  const int64_t n = static_cast<int64_t>(x.size());
  if (n % 2 == 1) {
    return ChirpZ(n, 0, bins, [&x](int64_t i) { return Complex(x[i], 0); });
  }
  const int64_t h = n / 2;
  const int64_t k_max = bins - 1;
  const std::vector<Complex> z =
      ChirpZ(h, -k_max, 2 * k_max + 1, [&x](int64_t i) { return Complex(x[2 * i], x[2 * i + 1]); });
  std::vector<Complex> out(static_cast<size_t>(bins));
  for (int64_t k = 0; k <= k_max; ++k) {
    const Complex plus = z[static_cast<size_t>(k + k_max)];
    const Complex minus = std::conj(z[static_cast<size_t>(k_max - k)]);
    const Complex even = 0.5 * (plus + minus);
    const Complex odd = Complex(0, -0.5) * (plus - minus);
    const Complex twiddle =
        std::polar(1.0, -2 * std::numbers::pi * static_cast<double>(k) / static_cast<double>(n));
    out[static_cast<size_t>(k)] = even + twiddle * odd;
  }
  return out;
}

}  // namespace

namespace dft_internal {

bool UsesChirpZ(int64_t n, int64_t bins) {
  if (n < kChirpZMinLength || LargestPrimeFactor(n) <= kChirpZPrimeAbove) return false;
  const int64_t h = n % 2 == 0 ? n / 2 : n;
  const int64_t j = n % 2 == 0 ? 2 * bins - 1 : bins;
  // The smooth length above 2^30 + 1 could pass INT_MAX, FFTW's limit.
  return 4 * j <= h && h + j - 1 <= (int64_t{1} << 30);
}

std::vector<std::complex<double>> RealDftByFftw(absl::Span<const double> x, size_t bins) {
  const int n = static_cast<int>(x.size());
  const int full = n / 2 + 1;
  // Both kinds of buffer are aligned at least as fftw_malloc aligns (a page
  // is), as the plan's own were, so a kept plan applies to them whatever the
  // caller's allocation.
  const auto in = Buffer<double>(n);
  const auto out = Buffer<fftw_complex>(full);
  const Plan plan = PlanFor(PlanKind::kRealForward, n);
  std::memcpy(in.get(), x.data(), sizeof(double) * n);
  fftw_execute_dft_r2c(plan.get(), in.get(), out.get());
  const int half = static_cast<int>(std::min<size_t>(full, bins));
  std::vector<std::complex<double>> result(half);
  for (int m = 0; m < half; ++m) result[m] = {out.get()[m][0], out.get()[m][1]};
  return result;
}

}  // namespace dft_internal

std::vector<std::complex<double>> RealDft(absl::Span<const double> x, size_t max_bins) {
  const int64_t n = static_cast<int64_t>(x.size());
  const int64_t full = n / 2 + 1;
  const int64_t bins =
      max_bins >= static_cast<size_t>(full) ? full : static_cast<int64_t>(max_bins) + 1;
  if (dft_internal::UsesChirpZ(n, bins)) return RealDftByChirpZ(x, bins);
  return dft_internal::RealDftByFftw(x, static_cast<size_t>(bins));
}

}  // namespace clpsweep::engine
