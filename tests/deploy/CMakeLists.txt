# Deploy and fault tests: real clpsweep processes on real cluster engines
# (Slurm, network namespaces) and the shipped deploy/ files checked offline.
# Each script exits 77 (reported as skipped) with the reason when what it
# needs (root, Slurm, ip netns) is not there.
set(CLPSWEEP_DEPLOY_ENV
  "CLPSWEEP_SERVER_BIN=$<TARGET_FILE:clpsweep-server>"
  "CLPSWEEP_WORKER_BIN=$<TARGET_FILE:clpsweep-worker>"
  "CLPSWEEP_CLIENT_BIN=$<TARGET_FILE:clpsweep>"
  "CLPSWEEP_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
  "PYTHONPATH=${CMAKE_CURRENT_SOURCE_DIR}"
  "PYTHONDONTWRITEBYTECODE=1")

function(clpsweep_deploy_test name script timeout)
  add_test(NAME ${name}
    COMMAND ${CLPSWEEP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/${script}
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(${name} PROPERTIES
    TIMEOUT ${timeout}
    SKIP_RETURN_CODE 77
    LABELS deploy
    RUN_SERIAL TRUE
    ENVIRONMENT "${CLPSWEEP_DEPLOY_ENV}")
endfunction()

clpsweep_deploy_test(slurm slurm_test.py 600)
clpsweep_deploy_test(netns netns_test.py 600)
clpsweep_deploy_test(chaos chaos_test.py 600)
clpsweep_deploy_test(container container_test.py 1500)
clpsweep_deploy_test(deploy_manifests manifests_test.py 180)
