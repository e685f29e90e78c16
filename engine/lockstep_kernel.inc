// The lockstep kernel, written once and compiled once per instruction set:
// each of lockstep_baseline.cc, lockstep_avx2.cc and lockstep_avx512.cc
// includes this file inside a namespace of its own, built with its own -m
// flags, so every function here is private to one instruction set (nothing
// from a header is instantiated out of line here that the linker could share
// with baseline code). No include guard on purpose.
//
// The kernel is Trajectory's step (simulate.cc and kinematics.h) applied to
// the lanes of a LaneData, a vector per quantity holding one lane per
// element: every lane sees the same IEEE operations on its own values in the
// same order as the one-point kernel, so each lane's bits are the one-point
// kernel's. What that takes:
// - only +, -, *, / and sqrt, each correctly rounded, elementwise; no fused
//   multiply-add (no -mfma, and -ffp-contract=off on top), no reassociation;
// - negation, |x|, min and max, comparisons and selections written with
//   the one-point kernel's exact semantics (std::max(a, b) is a < b ? b : a);
// - the carried trigonometry's anchors per lane, from the lane's own
//   sample: every kAnchor samples and after a turn too large for the series,
//   std::cos and std::sin of the lane's angles, from the library, one lane
//   at a time (a vector math library would change bits);
// - lanes that take different branches compute both and select, so a
//   lane's values never depend on another's.
//
// Requires (from the including file): <immintrin.h>, <cmath>, <cstdint>,
// <cfloat> and engine/lockstep_internal.h, and using-declarations of
// LaneData, KernelFn, KernelTable and the constants.

#if defined(__AVX512F__)
inline constexpr int kWidth = 8;
#elif defined(__AVX__)
inline constexpr int kWidth = 4;
#else
inline constexpr int kWidth = 2;
#endif

#define CLPSWEEP_LANE_INLINE [[gnu::always_inline]] inline

typedef double Vd __attribute__((vector_size(8 * kWidth)));
typedef int64_t Vm __attribute__((vector_size(8 * kWidth)));

// G native vectors: G * kWidth lanes. The operators loop over the G
// vectors; the loops are unrolled, so two groups are two independent
// instruction streams, which hides the latency of the step's long chain.
template <int G>
struct Pack {
  Vd v[G];
};
template <int G>
struct Mask {
  Vm v[G];
};

#define CLPSWEEP_LANE_BINARY(op)                                   \
  template <int G>                                                 \
  CLPSWEEP_LANE_INLINE Pack<G> operator op(Pack<G> a, Pack<G> b) { \
    Pack<G> r;                                                     \
    for (int g = 0; g < G; ++g) r.v[g] = a.v[g] op b.v[g];         \
    return r;                                                      \
  }
CLPSWEEP_LANE_BINARY(+)
CLPSWEEP_LANE_BINARY(-)
CLPSWEEP_LANE_BINARY(*)
CLPSWEEP_LANE_BINARY(/)
#undef CLPSWEEP_LANE_BINARY

#define CLPSWEEP_LANE_COMPARE(op)                                  \
  template <int G>                                                 \
  CLPSWEEP_LANE_INLINE Mask<G> operator op(Pack<G> a, Pack<G> b) { \
    Mask<G> r;                                                     \
    for (int g = 0; g < G; ++g) r.v[g] = a.v[g] op b.v[g];         \
    return r;                                                      \
  }
CLPSWEEP_LANE_COMPARE(<)
CLPSWEEP_LANE_COMPARE(<=)
CLPSWEEP_LANE_COMPARE(>)
#undef CLPSWEEP_LANE_COMPARE

template <int G>
CLPSWEEP_LANE_INLINE Mask<G> operator&(Mask<G> a, Mask<G> b) {
  Mask<G> r;
  for (int g = 0; g < G; ++g) r.v[g] = a.v[g] & b.v[g];
  return r;
}

// -x flips the sign bit, as the scalar negation does.
template <int G>
CLPSWEEP_LANE_INLINE Pack<G> operator-(Pack<G> a) {
  Pack<G> r;
  for (int g = 0; g < G; ++g) r.v[g] = -a.v[g];
  return r;
}

template <int G>
CLPSWEEP_LANE_INLINE Pack<G> Splat(double x) {
  Pack<G> r;
  for (int g = 0; g < G; ++g) {
    for (int i = 0; i < kWidth; ++i) r.v[g][i] = x;
  }
  return r;
}

template <int G>
CLPSWEEP_LANE_INLINE Pack<G> Load(const double* p) {
  Pack<G> r;
  for (int g = 0; g < G; ++g) __builtin_memcpy(&r.v[g], p + g * kWidth, sizeof(Vd));
  return r;
}

template <int G>
CLPSWEEP_LANE_INLINE void Store(double* p, Pack<G> x) {
  for (int g = 0; g < G; ++g) __builtin_memcpy(p + g * kWidth, &x.v[g], sizeof(Vd));
}

// m ? a : b per lane.
template <int G>
CLPSWEEP_LANE_INLINE Pack<G> Select(Mask<G> m, Pack<G> a, Pack<G> b) {
  Pack<G> r;
  for (int g = 0; g < G; ++g) r.v[g] = m.v[g] ? a.v[g] : b.v[g];
  return r;
}

// |x|: the sign bit cleared, as std::abs does.
template <int G>
CLPSWEEP_LANE_INLINE Pack<G> Abs(Pack<G> x) {
  Pack<G> r;
  for (int g = 0; g < G; ++g) r.v[g] = (Vd)((Vm)x.v[g] & INT64_MAX);
  return r;
}

// The correctly rounded square root of each lane, as std::sqrt.
template <int G>
CLPSWEEP_LANE_INLINE Pack<G> Sqrt(Pack<G> x) {
  Pack<G> r;
  for (int g = 0; g < G; ++g) {
#if defined(__AVX512F__)
    // The masked form with every lane on: _mm512_sqrt_pd draws on an
    // undefined vector that GCC 12 warns of.
    r.v[g] = (Vd)_mm512_mask_sqrt_pd((__m512d)x.v[g], static_cast<__mmask8>(0xff), (__m512d)x.v[g]);
#elif defined(__AVX__)
    r.v[g] = (Vd)_mm256_sqrt_pd((__m256d)x.v[g]);
#else
    r.v[g] = (Vd)_mm_sqrt_pd((__m128d)x.v[g]);
#endif
  }
  return r;
}

// Bit l set where lane l of the mask is.
template <int G>
CLPSWEEP_LANE_INLINE uint32_t Bits(Mask<G> m) {
  uint32_t bits = 0;
  for (int g = 0; g < G; ++g) {
#if defined(__AVX512F__)
    const uint32_t b = _mm512_test_epi64_mask((__m512i)m.v[g], (__m512i)m.v[g]);
#elif defined(__AVX__)
    const uint32_t b = _mm256_movemask_pd((__m256d)m.v[g]);
#else
    const uint32_t b = _mm_movemask_pd((__m128d)m.v[g]);
#endif
    bits |= b << (g * kWidth);
  }
  return bits;
}

// All lanes of bit l of `bits` set.
template <int G>
CLPSWEEP_LANE_INLINE Mask<G> FromBits(uint32_t bits) {
  Mask<G> r;
  for (int g = 0; g < G; ++g) {
    for (int i = 0; i < kWidth; ++i) r.v[g][i] = (bits >> (g * kWidth + i)) & 1 ? -1 : 0;
  }
  return r;
}

// body(i) for i = 0 .. k - 1 (ForEachJoint of kinematics.h); K = 0: any k.
template <int K, typename Body>
CLPSWEEP_LANE_INLINE void Joints(int k, Body&& body) {
  if constexpr (K == 0) {
    for (int i = 0; i < k; ++i) body(i);
  } else {
#pragma GCC unroll 16
    for (int i = 0; i < K; ++i) body(i);
  }
}

template <int K, typename Body>
CLPSWEEP_LANE_INLINE void JointsReversed(int k, Body&& body) {
  if constexpr (K == 0) {
    for (int i = k - 1; i >= 0; --i) body(i);
  } else {
#pragma GCC unroll 16
    for (int i = K - 1; i >= 0; --i) body(i);
  }
}

// TurnSeries and Turn of kinematics.h, lane by lane.
template <int G>
CLPSWEEP_LANE_INLINE void TurnSeries(Pack<G> d, Pack<G>* cos_minus_1, Pack<G>* sin_d) {
  const Pack<G> d2 = d * d;
  *cos_minus_1 =
      d2 * (Splat<G>(-0.5) +
            d2 * (Splat<G>(1.0 / 24) + d2 * (Splat<G>(-1.0 / 720) + d2 * Splat<G>(1.0 / 40320))));
  *sin_d = d + d * d2 *
                   (Splat<G>(-1.0 / 6) +
                    d2 * (Splat<G>(1.0 / 120) + d2 * Splat<G>(-1.0 / 5040)));
}

template <int G>
CLPSWEEP_LANE_INLINE void Turn(Pack<G> cos_minus_1, Pack<G> sin_d, Pack<G>* c, Pack<G>* s) {
  const Pack<G> c0 = *c, s0 = *s;
  *c = c0 + (c0 * cos_minus_1 - s0 * sin_d);
  *s = s0 + (s0 * cos_minus_1 + c0 * sin_d);
}

// The anchors of one step, lane by lane from the library: the reference's
// cos and sin of w0 t_(m+1) for the lanes in `reference`, and the absolute
// angles' of q_m for those in `arm`, where m = n + step. Reads and writes
// the state in `data` (the caller's registers stored there).
[[gnu::noinline, gnu::cold]] inline void AnchorLanes(LaneData& data, int64_t step,
                                                     uint32_t reference, uint32_t arm) {
  const int k = data.joints;
  for (uint32_t lanes = reference; lanes != 0; lanes &= lanes - 1) {
    const int l = __builtin_ctz(lanes);
    const int64_t m = data.n[l] + step + 1;
    const double phase = data.w0[l] * (static_cast<double>(m) * data.dt[l]);
    data.ref_c[l] = std::cos(phase);
    data.ref_s[l] = std::sin(phase);
  }
  for (uint32_t lanes = arm; lanes != 0; lanes &= lanes - 1) {
    const int l = __builtin_ctz(lanes);
    double th = 0;
    for (int j = 0; j < k; ++j) {
      th += data.q[j][l];
      data.ct[j][l] = std::cos(th);
      data.st[j][l] = std::sin(th);
    }
  }
}

// The lanes' run: Trajectory's KernelRun::Run for K joints (0: any), G
// vectors per quantity, with the GP term when kGp and the records and
// window sums when kTrace. The state is loaded into locals, which the
// compiler keeps in registers as far as they go, and stored back at the end.
template <int K, int G, bool kGp, bool kTrace>
[[gnu::flatten]] int64_t Run(LaneData& data, int64_t steps) {
  using P = Pack<G>;
  using M = Mask<G>;
  constexpr int kLanes = G * kWidth;
  constexpr int kRows = K > 0 ? K : kJoints;
  const int k = K > 0 ? K : data.joints;

  P l[kRows], q[kRows], ct[kRows], st[kRows];
  Joints<K>(k, [&](int j) {
    l[j] = Load<G>(data.links[j]);
    q[j] = Load<G>(data.q[j]);
    ct[j] = Load<G>(data.ct[j]);
    st[j] = Load<G>(data.st[j]);
  });
  const P r = Load<G>(data.r), rho = Load<G>(data.rho);
  const P damping = Load<G>(data.damping), gain = Load<G>(data.gain);
  const P ref_cos_minus_1 = Load<G>(data.ref_cos_minus_1), ref_sin = Load<G>(data.ref_sin);
  P ref_c = Load<G>(data.ref_c), ref_s = Load<G>(data.ref_s);
  P x_now0 = Load<G>(data.x_now0), x_now1 = Load<G>(data.x_now1);
  const M olp = FromBits<G>(data.olp);
  [[maybe_unused]] const M gp = FromBits<G>(data.gp);
  uint32_t active = data.active;
  uint32_t carried = data.carried;
  const P zero = Splat<G>(0.0);

  // anchors[p]: the lanes whose sample at step p (mod kAnchor) is a
  // multiple of kAnchor.
  uint32_t anchors[kAnchor] = {};
  for (uint32_t lanes = active; lanes != 0; lanes &= lanes - 1) {
    const int lane = __builtin_ctz(lanes);
    anchors[(kAnchor - (data.n[lane] & (kAnchor - 1))) & (kAnchor - 1)] |= 1u << lane;
  }

  [[maybe_unused]] double* column[kLanes];
  [[maybe_unused]] int64_t stride[kLanes], column_step[kLanes];
  [[maybe_unused]] P error2_max, det_min, det_max, mu_sum, lambda_min_sum, lambda_max_sum;
  if constexpr (kTrace) {
    for (int lane = 0; lane < kLanes; ++lane) {
      column[lane] = data.column[lane];
      stride[lane] = data.stride[lane];
      column_step[lane] = data.column_step[lane];
    }
    error2_max = Load<G>(data.error2_max);
    det_min = Load<G>(data.det_min);
    det_max = Load<G>(data.det_max);
    mu_sum = Load<G>(data.mu_sum);
    lambda_min_sum = Load<G>(data.lambda_min_sum);
    lambda_max_sum = Load<G>(data.lambda_max_sum);
  }

  int64_t s = 0;
  for (; s < steps; ++s) {
    // x_ref(t_(m+1)), turned or, at an anchor, from the library; then the
    // arm's trigonometry at its anchors and after large turns.
    P next_c = ref_c, next_s = ref_s;
    Turn(ref_cos_minus_1, ref_sin, &next_c, &next_s);
    const uint32_t reference_anchors = anchors[(s + 1) & (kAnchor - 1)];
    const uint32_t arm_anchors = (anchors[s & (kAnchor - 1)] | ~carried) & active;
    if ((reference_anchors | arm_anchors) != 0) [[unlikely]] {
      Store(data.ref_c, next_c);
      Store(data.ref_s, next_s);
      Joints<K>(k, [&](int j) {
        Store(data.q[j], q[j]);
        Store(data.ct[j], ct[j]);
        Store(data.st[j], st[j]);
      });
      AnchorLanes(data, s, reference_anchors, arm_anchors);
      next_c = Load<G>(data.ref_c);
      next_s = Load<G>(data.ref_s);
      Joints<K>(k, [&](int j) {
        ct[j] = Load<G>(data.ct[j]);
        st[j] = Load<G>(data.st[j]);
      });
      carried |= arm_anchors;
    }
    const P x_next0 = r + rho * next_c;
    const P x_next1 = rho * next_s;

    // EvaluateArmFromTrig: the Jacobian by suffix sums, then J J^T.
    P J0[kRows], J1[kRows];
    P sx = zero, sy = zero;
    JointsReversed<K>(k, [&](int i) {
      sx = sx + l[i] * ct[i];
      sy = sy + l[i] * st[i];
      J0[i] = -sy;
      J1[i] = sx;
    });
    P a = zero, b = zero, c = zero;
    Joints<K>(k, [&](int i) {
      a = a + J0[i] * J0[i];
      b = b + J0[i] * J1[i];
      c = c + J1[i] * J1[i];
    });
    const P det = a * c - b * b;
    // isfinite(det) && det > kSingularDet.
    const uint32_t regular = Bits((det > Splat<G>(kSingular)) & (det <= Splat<G>(DBL_MAX)));
    if ((regular & active) != active) [[unlikely]] {
      // These lanes stop at this sample; the others have not begun it, so
      // the state stored below is that of the step's start for all (the
      // anchors' values are those the step would compute again).
      const uint32_t stopping = active & ~regular;
      for (uint32_t lanes = stopping; lanes != 0; lanes &= lanes - 1) {
        const int lane = __builtin_ctz(lanes);
        data.n[lane] += s;
        const double d = det.v[lane / kWidth][lane % kWidth];
        if (!__builtin_isfinite(d)) data.diverged |= 1u << lane;
      }
      data.stopped |= stopping;
      active &= ~stopping;
      break;
    }

    if constexpr (kTrace) {
#pragma GCC unroll 16
      for (int lane = 0; lane < kLanes; ++lane) {
        double* const out = column[lane];
        const int64_t lane_stride = stride[lane];
        Joints<K>(k, [&](int j) { out[j * lane_stride] = q[j].v[lane / kWidth][lane % kWidth]; });
        column[lane] = out + column_step[lane];
      }
      const P d0 = x_now0 - sx, d1 = x_now1 - sy;
      const P error2 = d0 * d0 + d1 * d1;
      error2_max = Select(error2_max < error2, error2, error2_max);
      det_min = Select(det < det_min, det, det_min);
      det_max = Select(det_max < det, det, det_max);
      mu_sum = mu_sum + Sqrt(det);
      // SymmetricEigenvalues.
      const P mean = Splat<G>(0.5) * (a + c);
      const P half_diff = Splat<G>(0.5) * (a - c);
      const P radius = Sqrt(half_diff * half_diff + b * b);
      const P eig_max = mean + radius;
      const P eig_min = Select(eig_max > zero, (a * c - b * b) / eig_max, mean - radius);
      lambda_min_sum = lambda_min_sum + eig_min;
      lambda_max_sum = lambda_max_sum + eig_max;
    }

    // The error, then ApplyPseudoinverse.
    const P e0 = Select(olp, x_next0 - x_now0, x_next0 - sx);
    const P e1 = Select(olp, x_next1 - x_now1, x_next1 - sy);
    P dq[kRows];
    {
      const P pa = a + damping, pc = c + damping;
      const P inv_det = Splat<G>(1.0) / (pa * pc - b * b);
      const P v0 = (pc * e0 - b * e1) * inv_det;
      const P v1 = (pa * e1 - b * e0) * inv_det;
      Joints<K>(k, [&](int i) { dq[i] = J0[i] * v0 + J1[i] * v1; });
    }
    if constexpr (kGp) {
      // ManipulabilityGradient, then (I - J# J) k0 grad mu.
      P grad[kRows], back[kRows];
      const P mu = Sqrt(det);
      const P ia = c / det, ib = (-b) / det, ic = a / det;
      Joints<K>(k, [&](int m) {
        P da = zero, db = zero, dc = zero;
        Joints<K>(k, [&](int i) {
          const int t = i > m ? i : m;
          const P d0 = -J1[t], d1 = J0[t];
          da = da + Splat<G>(2.0) * d0 * J0[i];
          db = db + (d0 * J1[i] + J0[i] * d1);
          dc = dc + Splat<G>(2.0) * d1 * J1[i];
        });
        grad[m] = Splat<G>(0.5) * mu * (ia * da + Splat<G>(2.0) * ib * db + ic * dc);
      });
      P jg0 = zero, jg1 = zero;
      Joints<K>(k, [&](int i) {
        jg0 = jg0 + J0[i] * grad[i];
        jg1 = jg1 + J1[i] * grad[i];
      });
      const P pa = a + zero, pc = c + zero;
      const P inv_det = Splat<G>(1.0) / (pa * pc - b * b);
      const P v0 = (pc * jg0 - b * jg1) * inv_det;
      const P v1 = (pa * jg1 - b * jg0) * inv_det;
      Joints<K>(k, [&](int i) {
        back[i] = J0[i] * v0 + J1[i] * v1;
        dq[i] = Select(gp, dq[i] + gain * (grad[i] - back[i]), dq[i]);
      });
    }
    Joints<K>(k, [&](int i) { q[i] = q[i] + dq[i]; });

    // TurnAngles: carried unless a turn is too large for the series.
    P turn = zero;
    M small = FromBits<G>(~0u);
    Joints<K>(k, [&](int j) {
      turn = turn + dq[j];
      small = small & (Abs(turn) <= Splat<G>(kMaxTurn));
      P cos_minus_1, sin_d;
      TurnSeries(turn, &cos_minus_1, &sin_d);
      Turn(cos_minus_1, sin_d, &ct[j], &st[j]);
    });
    carried = Bits(small);
    ref_c = next_c;
    ref_s = next_s;
    x_now0 = x_next0;
    x_now1 = x_next1;
  }

  Joints<K>(k, [&](int j) {
    Store(data.q[j], q[j]);
    Store(data.ct[j], ct[j]);
    Store(data.st[j], st[j]);
  });
  Store(data.ref_c, ref_c);
  Store(data.ref_s, ref_s);
  Store(data.x_now0, x_now0);
  Store(data.x_now1, x_now1);
  for (uint32_t lanes = active; lanes != 0; lanes &= lanes - 1) data.n[__builtin_ctz(lanes)] += s;
  data.active = active;
  data.carried = carried;
  if constexpr (kTrace) {
    Store(data.error2_max, error2_max);
    Store(data.det_min, det_min);
    Store(data.det_max, det_max);
    Store(data.mu_sum, mu_sum);
    Store(data.lambda_min_sum, lambda_min_sum);
    Store(data.lambda_max_sum, lambda_max_sum);
  }
  return s;
}

#undef CLPSWEEP_LANE_INLINE

template <int K, int G>
void FillSlot(KernelTable& table, int slot) {
  table.run[slot][G - 1][0][0] = &Run<K, G, false, false>;
  table.run[slot][G - 1][0][1] = &Run<K, G, false, true>;
  table.run[slot][G - 1][1][0] = &Run<K, G, true, false>;
  table.run[slot][G - 1][1][1] = &Run<K, G, true, true>;
}

template <int G>
void FillGroups(KernelTable& table) {
  FillSlot<2, G>(table, 0);
  FillSlot<3, G>(table, 1);
  FillSlot<4, G>(table, 2);
  FillSlot<5, G>(table, 3);
  FillSlot<6, G>(table, 4);
  FillSlot<7, G>(table, 5);
  FillSlot<8, G>(table, 6);
  FillSlot<16, G>(table, 7);
  FillSlot<0, G>(table, 8);
}

KernelTable MakeTable() {
  KernelTable table;
  table.width = kWidth;
  FillGroups<1>(table);
  FillGroups<2>(table);
  return table;
}
