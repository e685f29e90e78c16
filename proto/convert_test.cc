#include "proto/convert.h"

#include <cmath>

#include "engine/fingerprint.h"
#include "gtest/gtest.h"

namespace clpsweep::wire {
namespace {

TEST(ConvertTest, PointResultsRoundTripBitForBit) {
  engine::PointSpec spec;
  spec.arm = engine::EqualArm(3);
  spec.r = 1.1;
  spec.cycles = 5;
  spec.analyses.phase_plane = true;
  spec.experiment.excitation.kind = engine::ExcitationKind::kDoublet;
  spec.analyses.lyapunov = true;
  const engine::PointResult result = engine::RunPoint(spec);
  ASSERT_EQ(result.status, engine::PointStatus::kOk);
  ASSERT_TRUE(result.lyapunov);
  // The settling transient's fields and dim_L's blocks travel too.
  ASSERT_EQ(result.regime, engine::Regime::kPeriodic);
  ASSERT_TRUE(result.dim_l_blocks && result.settle_step);
  ASSERT_TRUE(result.joints[0].dim_c && result.joints[0].dim_c->stderr_dim);
  v1::PointResult wire;
  PointResultToProto(result, &wire);
  std::string bytes;
  ASSERT_TRUE(wire.SerializeToString(&bytes));
  v1::PointResult parsed;
  ASSERT_TRUE(parsed.ParseFromString(bytes));
  absl::StatusOr<engine::PointResult> back = PointResultFromProto(parsed);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(engine::Fingerprint(*back), engine::Fingerprint(result));

  engine::PointResult singular;
  singular.status = engine::PointStatus::kSingular;
  singular.error = "singular";
  singular.stop_time = 1.5;
  v1::PointResult w2;
  PointResultToProto(singular, &w2);
  EXPECT_EQ(engine::Fingerprint(*PointResultFromProto(w2)), engine::Fingerprint(singular));
}

TEST(ConvertTest, RefusesMalformedResults) {
  v1::PointResult bad;
  EXPECT_FALSE(PointResultFromProto(bad).ok());  // status unspecified
  bad.set_status(v1::POINT_STATUS_OK);
  bad.set_mu_mean(std::nan(""));
  EXPECT_FALSE(PointResultFromProto(bad).ok());
  bad.set_mu_mean(1);
  v1::JointResult* joint = bad.add_joints();
  joint->set_has_spectrum(true);
  joint->add_spectrum_ratio(0);
  EXPECT_FALSE(PointResultFromProto(bad).ok());  // ratio without magnitude
  bad.clear_joints();
  bad.set_regime(v1::REGIME_UNSETTLED);
  ASSERT_TRUE(PointResultFromProto(bad).ok()) << PointResultFromProto(bad).status();
  v1::LyapunovSpectrum* l = bad.mutable_lyapunov();
  EXPECT_FALSE(PointResultFromProto(bad).ok());  // no exponents
  l->add_exponents(0.1);
  l->add_block_std(0.01);
  l->add_convergence(0.1);
  l->add_convergence_steps(100);
  l->set_step_seconds(0.001);
  l->set_steps_per_cycle(2094.4);
  ASSERT_TRUE(PointResultFromProto(bad).ok());
  l->add_convergence(0.2);  // a row of 2 for a spectrum of 1
  EXPECT_FALSE(PointResultFromProto(bad).ok());
  l->mutable_convergence()->RemoveLast();
  l->set_exponents(0, std::nan(""));
  EXPECT_FALSE(PointResultFromProto(bad).ok());
  l->set_exponents(0, 0.1);
  l->set_step_seconds(0);
  EXPECT_FALSE(PointResultFromProto(bad).ok());
}

// LYAPUNOV and its options cross the wire to the point's spec.
TEST(ConvertTest, LyapunovAnalysisAndOptions) {
  v1::SweepSpec spec;
  spec.add_robots()->set_joints(3);
  spec.mutable_r()->add_values(1.0);
  spec.mutable_rho()->add_values(0.1);
  absl::StatusOr<engine::SweepSpec> sweep = SweepFromProto(spec);
  ASSERT_TRUE(sweep.ok());
  EXPECT_FALSE(sweep->analyses.lyapunov);
  spec.add_analyses(v1::ANALYSIS_LYAPUNOV);
  spec.mutable_options()->set_lyapunov_every(3);
  spec.mutable_options()->set_lyapunov_blocks(5);
  spec.mutable_options()->set_lyapunov_points(40);
  sweep = SweepFromProto(spec);
  ASSERT_TRUE(sweep.ok()) << sweep.status();
  EXPECT_TRUE(sweep->analyses.lyapunov);
  EXPECT_FALSE(sweep->analyses.dimensions);  // analyses named: only those
  EXPECT_EQ(sweep->analyses.lyapunov_options.reorthonormalize_every, 3);
  EXPECT_EQ(sweep->analyses.lyapunov_options.blocks, 5);
  EXPECT_EQ(sweep->analyses.lyapunov_options.convergence_points, 40);
}

TEST(ConvertTest, SweepDefaultsAndErrors) {
  v1::SweepSpec spec;
  spec.add_robots()->set_joints(3);
  spec.mutable_r()->add_values(1.0);
  spec.mutable_rho()->add_values(0.1);
  absl::StatusOr<engine::SweepSpec> sweep = SweepFromProto(spec);
  ASSERT_TRUE(sweep.ok()) << sweep.status();
  EXPECT_EQ(sweep->resolvers.size(), 1u);
  EXPECT_EQ(sweep->resolvers[0].kind, engine::ResolverKind::kClp);
  EXPECT_EQ(sweep->w0.values, std::vector<double>{3.0});
  EXPECT_EQ(sweep->cycles, 500);
  EXPECT_EQ(sweep->transient.mode, engine::TransientMode::kSettle);
  EXPECT_EQ(sweep->transient.max_cycles, 3000);
  EXPECT_EQ(sweep->dc_scale, engine::DcScale::kMean);
  EXPECT_EQ(sweep->experiment.response.estimator, engine::ResponseEstimatorKind::kH1);
  EXPECT_DOUBLE_EQ(sweep->dt, 0.001);
  EXPECT_TRUE(sweep->analyses.dimensions && sweep->analyses.spectrum);
  EXPECT_FALSE(sweep->analyses.phase_plane);

  v1::SweepSpec both = spec;
  both.add_analyses(v1::ANALYSIS_DOUBLET);
  both.add_analyses(v1::ANALYSIS_NOISE);
  EXPECT_FALSE(SweepFromProto(both).ok());
  v1::SweepSpec no_robot = spec;
  no_robot.mutable_robots(0)->set_joints(0);
  EXPECT_FALSE(SweepFromProto(no_robot).ok());
  // Found by fuzz_convert: a robot of a billion equal links was allocated
  // whole (8 GiB) before any check.
  v1::SweepSpec huge = spec;
  huge.mutable_robots(0)->set_joints(1 << 30);
  EXPECT_EQ(SweepFromProto(huge).status().code(), absl::StatusCode::kInvalidArgument);
  v1::SweepSpec unspecified = spec;
  unspecified.add_resolvers();
  EXPECT_FALSE(SweepFromProto(unspecified).ok());
}

// A transient_cycles count alone means the fixed transient (as sweeps
// written before the settle mode meant); the options of one mode given with
// the other are refused, and so are bad values.
TEST(ConvertTest, TransientModeFromItsOptions) {
  v1::SweepSpec spec;
  spec.add_robots()->set_joints(3);
  spec.mutable_r()->add_values(1.0);
  spec.mutable_rho()->add_values(0.1);
  v1::SweepSpec fixed = spec;
  fixed.set_transient_cycles(7);
  absl::StatusOr<engine::SweepSpec> sweep = SweepFromProto(fixed);
  ASSERT_TRUE(sweep.ok());
  EXPECT_EQ(sweep->transient.mode, engine::TransientMode::kFixed);
  EXPECT_EQ(sweep->transient.fixed_cycles, 7);
  v1::SweepSpec settle = spec;
  settle.set_transient(v1::TRANSIENT_MODE_SETTLE);
  settle.set_settle_tol(1e-8);
  settle.set_max_transient_cycles(5000);
  settle.set_stall_cycles(900);
  settle.set_settle_cycles(4);
  sweep = SweepFromProto(settle);
  ASSERT_TRUE(sweep.ok());
  EXPECT_EQ(sweep->transient.mode, engine::TransientMode::kSettle);
  EXPECT_EQ(sweep->transient.tolerance, 1e-8);
  EXPECT_EQ(sweep->transient.max_cycles, 5000);
  EXPECT_EQ(sweep->transient.rule.stall_cycles, 900);
  EXPECT_EQ(sweep->transient.settle_cycles, 4);

  auto refused = [](v1::SweepSpec s, absl::string_view why) {
    const absl::StatusOr<engine::SweepSpec> got = SweepFromProto(s);
    EXPECT_EQ(got.status().code(), absl::StatusCode::kInvalidArgument) << why;
    EXPECT_NE(got.status().message().find(why), absl::string_view::npos) << got.status();
  };
  v1::SweepSpec mixed = settle;
  mixed.set_transient_cycles(10);
  refused(mixed, "transient_cycles applies to the fixed transient");
  v1::SweepSpec fixed_with_tol = fixed;
  fixed_with_tol.set_transient(v1::TRANSIENT_MODE_FIXED);
  fixed_with_tol.set_settle_tol(1e-7);
  refused(fixed_with_tol, "apply to the settle transient");
  v1::SweepSpec bad = settle;
  bad.set_settle_tol(0);
  refused(bad, "tolerance must be finite and > 0");
  bad = settle;
  bad.set_max_transient_cycles(2);
  refused(bad, "at least the settle cycles");
  bad = spec;
  bad.mutable_options()->set_estimator(static_cast<v1::ResponseEstimator>(9));
  refused(bad, "options.estimator: unknown value 9");
  bad = spec;
  bad.mutable_options()->set_dc_scale(static_cast<v1::DcScale>(7));
  refused(bad, "options.dc_scale: unknown value 7");
}

// A parameter that the resolver would ignore is refused, over the RPC as in a
// sweep file (client/sweep_file.cc asks ResolverSpecProblems too).
TEST(ConvertTest, RefusesAParameterTheResolverWouldIgnore) {
  v1::SweepSpec spec;
  spec.add_robots()->set_joints(3);
  spec.mutable_r()->add_values(1.0);
  spec.mutable_rho()->add_values(0.1);
  v1::ResolverSpec* clp = spec.add_resolvers();
  clp->set_kind(v1::RESOLVER_CLP);
  clp->set_dls_lambda(0.02);
  absl::StatusOr<engine::SweepSpec> sweep = SweepFromProto(spec);
  EXPECT_EQ(sweep.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(sweep.status().message().find("resolvers[0].dls_lambda: only a DLS resolver takes "
                                          "dls_lambda"),
            absl::string_view::npos)
      << sweep.status();
  clp->clear_dls_lambda();
  clp->set_gp_gain(0.5);
  EXPECT_FALSE(SweepFromProto(spec).ok());
  clp->set_kind(v1::RESOLVER_GP);
  EXPECT_TRUE(SweepFromProto(spec).ok());
  const std::vector<FieldProblem> problems = ResolverSpecProblems(*clp);
  EXPECT_TRUE(problems.empty());
}

// The optional axes on the wire: read into the domain sweep, a set but
// empty axis and a resolver parameter the axis sets refused, and a point's
// coordinates carrying its link scale and lambda to the worker's spec (the
// key the coordinator computed).
TEST(ConvertTest, OptionalAxesAndThePointsOnThem) {
  v1::SweepSpec spec;
  spec.add_robots()->set_joints(3);
  spec.mutable_r()->add_values(1.0);
  spec.mutable_rho()->add_values(0.1);
  spec.add_resolvers()->set_kind(v1::RESOLVER_DLS);
  spec.mutable_dls_lambda()->add_values(0.05);
  spec.mutable_dls_lambda()->add_values(0.2);
  spec.mutable_link_scale()->set_start(0.5);
  spec.mutable_link_scale()->set_stop(1.0);
  spec.mutable_link_scale()->set_count(2);
  absl::StatusOr<engine::SweepSpec> sweep = SweepFromProto(spec);
  ASSERT_TRUE(sweep.ok()) << sweep.status();
  EXPECT_EQ(sweep->dls_lambda.values, (std::vector<double>{0.05, 0.2}));
  EXPECT_EQ(sweep->link_scale.count, 2);
  EXPECT_FALSE(engine::AxisGiven(sweep->gp_gain));
  absl::StatusOr<std::vector<engine::SweepPoint>> points = engine::ExpandSweep(*sweep, {});
  ASSERT_TRUE(points.ok()) << points.status();
  ASSERT_EQ(points->size(), 4u);
  const engine::SweepPoint& p = (*points)[1];  // link_scale 0.5, lambda 0.2
  v1::PointCoordinates at;
  at.set_r(p.r);
  at.set_rho(p.rho);
  at.set_w0(p.w0);
  at.set_link_scale(p.link_scale);
  at.set_dls_lambda(*p.dls_lambda);
  absl::StatusOr<engine::PointSpec> point = PointSpecFromProto(spec, at);
  ASSERT_TRUE(point.ok()) << point.status();
  EXPECT_EQ(point->arm.links, (std::vector<double>{0.5, 0.5, 0.5}));
  EXPECT_EQ(point->resolver.dls_lambda, 0.2);
  EXPECT_EQ(engine::PointKey(*point), p.key);

  v1::SweepSpec empty = spec;
  empty.mutable_gp_gain();  // set, with nothing in it
  EXPECT_NE(SweepFromProto(empty).status().message().find("gp_gain: no values"),
            absl::string_view::npos);
  v1::SweepSpec both = spec;
  both.mutable_resolvers(0)->set_dls_lambda(0.01);
  EXPECT_NE(SweepFromProto(both).status().message().find(
                "resolvers[0].dls_lambda: the sweep's dls_lambda axis sets it"),
            absl::string_view::npos);
}

// Text from a peer is bounded before it is stored or logged.
TEST(ConvertTest, RefusesTextOverItsBound) {
  v1::SweepSpec spec;
  spec.add_robots()->set_joints(3);
  spec.mutable_r()->add_values(1.0);
  spec.mutable_rho()->add_values(0.1);
  spec.set_name(std::string(kMaxNameBytes, 'n'));
  EXPECT_TRUE(SweepFromProto(spec).ok());
  spec.set_name(std::string(10 << 20, 'n'));
  absl::StatusOr<engine::SweepSpec> sweep = SweepFromProto(spec);
  EXPECT_EQ(sweep.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_LT(sweep.status().message().size(), 200u);
  EXPECT_NE(sweep.status().message().find("name"), absl::string_view::npos) << sweep.status();

  v1::PointResult result;
  result.set_status(v1::POINT_STATUS_FAILED);
  result.set_error(std::string(kMaxErrorBytes, 'e'));
  EXPECT_TRUE(PointResultFromProto(result).ok());
  for (int field = 0; field < 3; ++field) {
    v1::PointResult long_text = result;
    const std::string text(kMaxErrorBytes + 1, 'e');
    if (field == 0) long_text.set_error(text);
    if (field == 1) long_text.set_dim_l_reason(text);
    if (field == 2) long_text.add_joints()->set_fit_error(text);
    absl::StatusOr<engine::PointResult> domain = PointResultFromProto(long_text);
    EXPECT_EQ(domain.status().code(), absl::StatusCode::kInvalidArgument) << field;
    EXPECT_LT(domain.status().message().size(), 200u);
  }
}

TEST(ConvertTest, TheCoordinatorsErrorsAreToldFromTheTransports) {
  const grpc::Status ours = ToGrpcStatus(absl::UnavailableError("sqlite: disk full"));
  EXPECT_EQ(ours.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(ours.error_message(), "sqlite: disk full");
  EXPECT_TRUE(FromCoordinator(ours));
  EXPECT_FALSE(FromCoordinator(grpc::Status(grpc::StatusCode::UNAVAILABLE, "Socket closed")));
  EXPECT_FALSE(FromCoordinator(grpc::Status::OK));
}

TEST(ConvertTest, StatusCodesMapOneToOne) {
  for (int code = 0; code <= 16; ++code) {
    const absl::Status s(static_cast<absl::StatusCode>(code), code == 0 ? "" : "why");
    EXPECT_EQ(static_cast<int>(ToGrpcStatus(s).error_code()), code);
    EXPECT_EQ(FromGrpcStatus(ToGrpcStatus(s)), s);
  }
}

}  // namespace
}  // namespace clpsweep::wire
