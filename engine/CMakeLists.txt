# The engine: simulation and analysis of one sweep point. No gRPC, SQLite or
# file I/O in here; everything the service and the client compute goes through
# this library.
add_library(clpsweep_engine
  arm.cc
  batch.cc
  boxdim.cc
  dft.cc
  excitation.cc
  fit.cc
  freqresp.cc
  lockstep.cc
  lockstep_avx2.cc
  lockstep_avx512.cc
  lockstep_baseline.cc
  lyapunov.cc
  point.cc
  posture.cc
  samples.cc
  settle.cc
  simulate.cc
  spectrum.cc
  sweep.cc
  tangent.cc
  version.cc
)
add_library(clpsweep::engine ALIAS clpsweep_engine)
target_include_directories(clpsweep_engine PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(clpsweep_engine
  PUBLIC Eigen3::Eigen absl::status absl::statusor absl::span absl::strings
  PRIVATE FFTW3::fftw3 OpenMP::OpenMP_CXX OpenSSL::Crypto absl::str_format)
clpsweep_target_defaults(clpsweep_engine)
# The simulation step's square roots become the bare instruction instead of
# the instruction plus a library call that would set errno for a negative
# argument (none occurs there). -fno-math-errno only lets the compiler treat
# the math functions as free of side effects: sqrtsd and libm's sqrt give
# the same bits, and without __FAST_MATH__ glibc declares no vector variants
# of sin and cos that the compiler could switch to.
set_source_files_properties(simulate.cc lockstep.cc lockstep_baseline.cc PROPERTIES
  COMPILE_OPTIONS -fno-math-errno)
# Benettin's inner loops (engine/lyapunov.cc, engine/tangent.cc) are written
# as independent chains that -O3's vectoriser puts side by side in vector
# registers; that changes no bit (each lane does the scalar code's
# operations in its order; no -ffast-math, no -mfma).
set_source_files_properties(lyapunov.cc tangent.cc PROPERTIES
  COMPILE_OPTIONS "-fno-math-errno;-O3")
# The lockstep kernel for wider vector units, chosen at run time
# (engine/lockstep.h): each file is built for its instruction set and no
# other, without -mfma, so that no fused multiply-add can change a bit.
set_source_files_properties(lockstep_avx2.cc PROPERTIES
  COMPILE_OPTIONS "-fno-math-errno;-mavx2")
set_source_files_properties(lockstep_avx512.cc PROPERTIES
  COMPILE_OPTIONS "-fno-math-errno;-mavx512f;-mavx512dq")

if(CLPSWEEP_BUILD_TESTS)
  add_executable(engine_test
    arm_test.cc
    batch_test.cc
    boxdim_test.cc
    dft_test.cc
    excitation_test.cc
    fit_test.cc
    freqresp_test.cc
    lyapunov_test.cc
    kinematics_test.cc
    lockstep_test.cc
    point_test.cc
    posture_test.cc
    samples_test.cc
    settle_test.cc
    simulate_test.cc
    spectrum_test.cc
    sweep_test.cc
    tangent_test.cc
  )
  target_link_libraries(engine_test PRIVATE clpsweep::engine GTest::gtest_main)
  clpsweep_target_defaults(engine_test)
  gtest_discover_tests(engine_test DISCOVERY_TIMEOUT 60)
endif()
