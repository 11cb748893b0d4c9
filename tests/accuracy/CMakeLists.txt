# tests/accuracy: accuracy against the CAD ground truth (../shared/data/gt),
# through the real `blendseg` client and `blendseg-server`, plus a plane-only
# baseline (CGAL Variational Shape Approximation) scored by the same evaluator.
# run_accuracy.py is the harness; thresholds.json holds the targets and the
# enforced floors (the one place to raise them).

add_executable(blendseg-vsa-baseline vsa_baseline.cc)
target_link_libraries(blendseg-vsa-baseline PRIVATE blendseg_mesh CGAL::CGAL)

find_program(BLENDSEG_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT BLENDSEG_PYTHON3)
  find_program(BLENDSEG_PYTHON3 NAMES python3)
endif()

# The harness exits 77 when the ground truth (or the evaluator) is absent.
add_test(NAME accuracy_gt
  COMMAND ${BLENDSEG_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/run_accuracy.py
          --build ${CMAKE_BINARY_DIR}
          --shared ${BLENDSEG_SHARED_DIR}
          --out ${CMAKE_CURRENT_BINARY_DIR}/out
          --thresholds ${CMAKE_CURRENT_SOURCE_DIR}/thresholds.json)
set_tests_properties(accuracy_gt PROPERTIES
  LABELS accuracy
  SKIP_RETURN_CODE 77
  TIMEOUT 900
  RUN_SERIAL TRUE)

# The harness's own checks (GT transform self-check); needs only the GT data.
add_test(NAME accuracy_harness_self_test
  COMMAND ${BLENDSEG_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/run_accuracy.py --self-test
          --shared ${BLENDSEG_SHARED_DIR}
          --out ${CMAKE_CURRENT_BINARY_DIR}/self_test)
set_tests_properties(accuracy_harness_self_test PROPERTIES
  LABELS accuracy
  SKIP_RETURN_CODE 77
  TIMEOUT 300)

