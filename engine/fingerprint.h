// A 64-bit FNV-1a digest over every number and string of a PointResult, for
// tests that compare results bit for bit across runs, threads and processes.
#ifndef CLPSWEEP_ENGINE_FINGERPRINT_H_
#define CLPSWEEP_ENGINE_FINGERPRINT_H_

#include <bit>
#include <cstdint>

#include "absl/strings/string_view.h"
#include "engine/point.h"

namespace clpsweep::engine {

class Fingerprinter {
 public:
  void Add(uint64_t v) {
    for (int i = 0; i < 8; ++i) {
      hash_ ^= (v >> (8 * i)) & 0xff;
      hash_ *= 0x100000001b3ull;
    }
  }
  void Add(double v) { Add(std::bit_cast<uint64_t>(v)); }
  void Add(int64_t v) { Add(static_cast<uint64_t>(v)); }
  void Add(int v) { Add(static_cast<uint64_t>(static_cast<int64_t>(v))); }
  void Add(bool v) { Add(static_cast<uint64_t>(v)); }
  void Add(absl::string_view s) {
    Add(static_cast<uint64_t>(s.size()));
    for (char c : s) Add(static_cast<uint64_t>(static_cast<unsigned char>(c)));
  }
  template <typename T>
  void Add(const std::vector<T>& values) {
    Add(static_cast<uint64_t>(values.size()));
    for (const T& v : values) Add(v);
  }
  template <typename T>
  void Add(const std::optional<T>& value) {
    Add(value.has_value());
    if (value) Add(*value);
  }
  void Add(const BoxCount& c) {
    Add(c.j);
    Add(c.eps);
    Add(c.count);
  }
  void Add(const BoxDimension& d) {
    Add(d.dim);
    Add(d.r2);
    Add(d.stderr_dim);
    Add(d.counts);
  }
  void Add(const Spectrum& s) {
    Add(s.ratio);
    Add(s.magnitude);
    Add(s.dc);
  }
  void Add(const BlockSpread& b) {
    Add(b.values);
    Add(b.min);
    Add(b.max);
    Add(b.std);
  }
  void Add(const PhasePlane& p) {
    Add(p.q);
    Add(p.qd);
  }
  void Add(const ResponseBand& b) {
    Add(b.w);
    Add(b.g.real());
    Add(b.g.imag());
    Add(b.bins);
  }
  void Add(const FractionalFit& f) {
    Add(f.model.k);
    Add(f.model.a);
    Add(f.model.b);
    Add(f.model.alpha);
    Add(f.rms_db);
  }
  void Add(const JointResponse& r) {
    Add(r.bands);
    Add(r.fit);
    Add(r.fit_error);
  }
  void Add(const JointMetrics& j) {
    Add(j.drift);
    Add(j.dc);
    Add(j.dim_c);
    Add(j.spectrum);
    Add(j.phase_plane);
    Add(j.response);
  }
  void Add(const LyapunovResult& l) {
    Add(l.spectrum.exponents);
    Add(l.spectrum.block_std);
    Add(l.spectrum.kaplan_yorke);
    Add(l.spectrum.convergence);
    Add(l.spectrum.convergence_steps);
    Add(l.step_seconds);
    Add(l.steps_per_cycle);
  }
  void Add(const PointResult& r) {
    Add(PointStatusName(r.status));
    Add(r.error);
    Add(r.stop_time);
    Add(r.q0);
    Add(r.tracking_error_max);
    Add(r.mu_min);
    Add(r.mu_mean);
    Add(r.mu_max);
    Add(r.drift_norm);
    Add(r.drift_cycles);
    Add(r.lambda1);
    Add(r.lambda2);
    Add(r.dim_l);
    Add(r.dim_l_reason);
    Add(r.dim_l_blocks);
    Add(r.transient_cycles);
    Add(r.settled);
    Add(RegimeName(r.regime));
    Add(r.settle_step);
    Add(r.settle_steps);
    Add(r.joints);
    // Only when present, so that the results without it keep their digests.
    if (r.lyapunov) Add(*r.lyapunov);
  }

  uint64_t hash() const { return hash_; }

 private:
  uint64_t hash_ = 0xcbf29ce484222325ull;
};

inline uint64_t Fingerprint(const PointResult& result) {
  Fingerprinter f;
  f.Add(result);
  return f.hash();
}

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_FINGERPRINT_H_
