# GoogleTest suites, one folder per lib stage / component, registered with
# ctest. Tests that read ../shared get its path as BLENDSEG_SHARED_DIR and
# skip with a message when it is absent.
include(GoogleTest)

get_filename_component(BLENDSEG_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" ABSOLUTE)

# blendseg_add_test(NAME SOURCES a.cc b.cc LIBS x y [LABELS l])
function(blendseg_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gmock_main)
  target_compile_definitions(${name} PRIVATE
    BLENDSEG_SHARED_DIR="${BLENDSEG_SHARED_DIR}"
    BLENDSEG_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  # A list value must reach set_tests_properties as one argument.
  string(REPLACE ";" "\\;" labels "${ARG_LABELS}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "${labels}")
endfunction()

# Test folders to build; a developer can narrow it, e.g.
# -DBLENDSEG_TEST_DIRS="curvature;labelling".
set(BLENDSEG_TEST_DIRS mesh curvature labelling superfacets fitting blend_fitting editing pipeline server client accuracy
    deploy fuzz
    CACHE STRING "Test folders to build")
foreach(dir IN LISTS BLENDSEG_TEST_DIRS)
  add_subdirectory(${dir})
endforeach()
