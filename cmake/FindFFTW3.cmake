# Finds the double-precision FFTW3 library through pkg-config and exposes it
# as the imported target FFTW3::fftw3.
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFTW3_PC QUIET IMPORTED_TARGET fftw3)
include(FindPackageHandleStandardArgs)
find_package_handle_standard_args(FFTW3 REQUIRED_VARS FFTW3_PC_FOUND
  VERSION_VAR FFTW3_PC_VERSION)
if(FFTW3_FOUND AND NOT TARGET FFTW3::fftw3)
  add_library(FFTW3::fftw3 INTERFACE IMPORTED)
  target_link_libraries(FFTW3::fftw3 INTERFACE PkgConfig::FFTW3_PC)
endif()
