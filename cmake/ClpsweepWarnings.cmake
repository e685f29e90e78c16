# clpsweep_target_defaults(TARGET): the warning set and the floating-point
# contract every project target is built with.
#
# -ffp-contract=off keeps the compiler from fusing a*b+c into one FMA: results
# must be the same bits on every worker of a cluster, whatever its CPU, so no
# target may be built with -march=native or -ffast-math either.
function(clpsweep_target_defaults target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic
    -Wno-sign-compare -ffp-contract=off)
endfunction()
