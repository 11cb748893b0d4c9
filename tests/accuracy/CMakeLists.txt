# tests/accuracy: accuracy against the CAD ground truth (../shared/data/gt),
# through the real `blendseg` client and `blendseg-server`, plus a plane-only
# baseline (CGAL Variational Shape Approximation) scored by the same evaluator.
# run_accuracy.py is the harness; thresholds.json holds the targets and the
# enforced floors (the one place to raise them).

add_executable(blendseg-vsa-baseline vsa_baseline.cc)
target_link_libraries(blendseg-vsa-baseline PRIVATE blendseg_mesh CGAL::CGAL)

# Raw-CAD-style stand-ins (slivers on planes, few triangles across fillets)
# decimated from the iso GT meshes; make_cad_style.sh builds the set.
add_executable(blendseg-cad-style cad_style.cc)
target_link_libraries(blendseg-cad-style PRIVATE blendseg_mesh CGAL::CGAL)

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

# Raw-CAD-style tessellations (issue 3 item 7): the 20 stand-ins of
# make_cad_style.sh through the client and server, with cad_thresholds.json.
add_test(NAME accuracy_cad
  COMMAND ${BLENDSEG_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/run_cad_accuracy.py
          --build ${CMAKE_BINARY_DIR}
          --shared ${BLENDSEG_SHARED_DIR}
          --out ${CMAKE_CURRENT_BINARY_DIR}/cad_out)
set_tests_properties(accuracy_cad PROPERTIES
  LABELS accuracy
  SKIP_RETURN_CODE 77
  TIMEOUT 600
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

# Blend editing accuracy (issue 5): blendseg-mesh-distance measures the
# symmetric Hausdorff and mean distance of two meshes and the vertices an
# edit kept; run_edit_accuracy.py drives `blendseg edit` against the GT
# variants with edit_thresholds.json.
add_library(blendseg_mesh_distance STATIC mesh_distance.cc)
target_include_directories(blendseg_mesh_distance PUBLIC ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(blendseg_mesh_distance PUBLIC blendseg_mesh CGAL::CGAL TBB::tbb absl::status
                      absl::statusor absl::strings)

add_executable(blendseg-mesh-distance mesh_distance_main.cc)
target_link_libraries(blendseg-mesh-distance PRIVATE blendseg_mesh_distance)

blendseg_add_test(mesh_distance_test SOURCES mesh_distance_test.cc
                  LIBS blendseg_mesh_distance blendseg_shapes LABELS accuracy)
target_compile_definitions(mesh_distance_test PRIVATE
  BLENDSEG_MESH_DISTANCE_BIN="$<TARGET_FILE:blendseg-mesh-distance>")
add_dependencies(mesh_distance_test blendseg-mesh-distance)

add_test(NAME accuracy_edit
  COMMAND ${BLENDSEG_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/run_edit_accuracy.py
          --build ${CMAKE_BINARY_DIR}
          --shared ${BLENDSEG_SHARED_DIR}
          --out ${CMAKE_CURRENT_BINARY_DIR}/edit_out
          --thresholds ${CMAKE_CURRENT_SOURCE_DIR}/edit_thresholds.json)
set_tests_properties(accuracy_edit PROPERTIES
  LABELS accuracy
  SKIP_RETURN_CODE 77
  TIMEOUT 900
  RUN_SERIAL TRUE)

# The edit harness's own checks (negative controls on the GT meshes); needs
# only the GT data and blendseg-mesh-distance.
add_test(NAME accuracy_edit_harness_self_test
  COMMAND ${BLENDSEG_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/run_edit_accuracy.py --self-test
          --build ${CMAKE_BINARY_DIR}
          --shared ${BLENDSEG_SHARED_DIR}
          --out ${CMAKE_CURRENT_BINARY_DIR}/edit_self_test
          --thresholds ${CMAKE_CURRENT_SOURCE_DIR}/edit_thresholds.json)
set_tests_properties(accuracy_edit_harness_self_test PROPERTIES
  LABELS accuracy
  SKIP_RETURN_CODE 77
  TIMEOUT 300)
