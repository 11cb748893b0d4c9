# tests/fuzz: libFuzzer targets with ASan + UBSan (BLENDSEG_BUILD_FUZZERS,
# clang only; deploy/fuzz.sh builds and runs them) and, in any build, one
# ctest per target (label fuzz) that replays seeds/<target>/ and
# regressions/<target>/ through the same LLVMFuzzerTestOneInput with a plain
# main (replay_main.cc), so every crash once found stays a regression test.
#
# Reached from tests/CMakeLists.txt (BLENDSEG_TEST_DIRS entry "fuzz") and from
# the top-level BLENDSEG_BUILD_FUZZERS block; whichever comes first defines
# the targets.
include_guard(GLOBAL)

set(BLENDSEG_FUZZ_DIR ${CMAKE_CURRENT_SOURCE_DIR})

if(BLENDSEG_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "BLENDSEG_BUILD_FUZZERS needs clang (-fsanitize=fuzzer); "
                        "configure with -DCMAKE_CXX_COMPILER=clang++ (deploy/fuzz.sh does)")
  endif()
  set(BLENDSEG_FUZZ_SANITIZERS -fsanitize=address,undefined -fno-sanitize-recover=undefined
      -fno-omit-frame-pointer -g)
  # segment_request needs only server/convert.cc of the server: a library of
  # that one file keeps the service, job pool, metrics and prometheus-cpp out
  # of the fuzz build.
  add_library(blendseg_fuzz_convert STATIC ${PROJECT_SOURCE_DIR}/server/convert.cc)
  target_include_directories(blendseg_fuzz_convert PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(blendseg_fuzz_convert PUBLIC blendseg_pipeline blendseg_proto gRPC::grpc++
                        absl::status absl::statusor absl::strings)
  # Sanitizers and coverage feedback on the code under test only: the rest of
  # the pipeline is linked but never run by a fuzz target. The link option
  # travels to every executable that links these libraries.
  foreach(lib blendseg_common blendseg_mesh blendseg_proto blendseg_fuzz_convert)
    target_compile_options(${lib} PRIVATE ${BLENDSEG_FUZZ_SANITIZERS} -fsanitize=fuzzer-no-link)
    target_link_options(${lib} INTERFACE -fsanitize=address,undefined)
  endforeach()
  # The pipeline stages are linked (convert.cc calls ValidateSegmentOptions and
  # ValidateEditSpec, whose files reference every stage) and run only by
  # fuzz_pipeline, on meshes of a few hundred faces: -O1 (-O0 halved their
  # compile time, CGAL's skeletonization 28 s -> 15 s, but ran the pipeline
  # 10-30 times slower). They still get ASan, as must every file in this build:
  # Abseil's hash tables poison their empty slots under ASan, and where the
  # linker keeps an uninstrumented copy of one of their inline functions, a
  # slot stays poisoned (a false use-after-poison in fuzz_make_seeds).
  foreach(lib blendseg_patches blendseg_curvature blendseg_labelling
          blendseg_superfacets blendseg_superfacet_labelling blendseg_fitting
          blendseg_refinement blendseg_blend_fitting blendseg_option_ranges blendseg_editing
          blendseg_pipeline blendseg_shapes)
    if(TARGET ${lib})
      # Coverage too: fuzz_pipeline runs these stages and is guided by them.
      # -O1, not -O0: at -O0 a 300-face input took over 5 s (1 exec/s).
      target_compile_options(${lib} PRIVATE -O1 -fsanitize=address -fsanitize=fuzzer-no-link)
    endif()
  endforeach()
  set(BLENDSEG_FUZZ_CONVERT_LIB blendseg_fuzz_convert)
else()
  set(BLENDSEG_FUZZ_CONVERT_LIB blendseg_server_lib)
endif()

# blendseg_add_fuzz_target(NAME SOURCE src.cc LIBS x y [DEFINITIONS d])
# defines fuzz_<NAME> (libFuzzer, with BLENDSEG_BUILD_FUZZERS) and
# fuzz_<NAME>_replay with its ctest fuzz_replay_<NAME>.
function(blendseg_add_fuzz_target name)
  cmake_parse_arguments(ARG "" "SOURCE" "LIBS;DEFINITIONS" ${ARGN})
  set(replay fuzz_${name}_replay)
  add_executable(${replay} ${ARG_SOURCE} replay_main.cc)
  target_include_directories(${replay} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_compile_definitions(${replay} PRIVATE ${ARG_DEFINITIONS})
  target_link_libraries(${replay} PRIVATE ${ARG_LIBS})
  add_test(NAME fuzz_replay_${name}
           COMMAND ${replay} ${BLENDSEG_FUZZ_DIR}/seeds/${name} ${BLENDSEG_FUZZ_DIR}/regressions/${name})
  set_tests_properties(fuzz_replay_${name} PROPERTIES LABELS fuzz TIMEOUT 120)

  if(BLENDSEG_BUILD_FUZZERS)
    set(fuzzer fuzz_${name})
    add_executable(${fuzzer} ${ARG_SOURCE})
    target_include_directories(${fuzzer} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
    target_compile_definitions(${fuzzer} PRIVATE ${ARG_DEFINITIONS})
    target_compile_options(${fuzzer} PRIVATE ${BLENDSEG_FUZZ_SANITIZERS} -fsanitize=fuzzer)
    target_link_options(${fuzzer} PRIVATE -fsanitize=address,undefined,fuzzer)
    target_link_libraries(${fuzzer} PRIVATE ${ARG_LIBS})
    set_property(GLOBAL APPEND PROPERTY BLENDSEG_FUZZ_TARGETS ${fuzzer})
  endif()
endfunction()

blendseg_add_fuzz_target(draco_decode SOURCE draco_decode_fuzzer.cc LIBS blendseg_mesh)
foreach(format Ply Obj Off Stl)  # blendseg::MeshFormat::k<format>
  string(TOLOWER ${format} lower)
  blendseg_add_fuzz_target(read_${lower} SOURCE mesh_read_fuzzer.cc LIBS blendseg_mesh
                           DEFINITIONS BLENDSEG_FUZZ_FORMAT=k${format})
endforeach()
blendseg_add_fuzz_target(mesh_repair SOURCE mesh_repair_fuzzer.cc LIBS blendseg_mesh)
blendseg_add_fuzz_target(segment_request SOURCE segment_request_fuzzer.cc
                         LIBS ${BLENDSEG_FUZZ_CONVERT_LIB})
blendseg_add_fuzz_target(edit_request SOURCE edit_request_fuzzer.cc
                         LIBS ${BLENDSEG_FUZZ_CONVERT_LIB})
blendseg_add_fuzz_target(pipeline SOURCE pipeline_fuzzer.cc
                         LIBS ${BLENDSEG_FUZZ_CONVERT_LIB} blendseg_shapes)

# The seed corpus builder (deploy/fuzz.sh runs it on /work/shared meshes).
add_executable(fuzz_make_seeds make_seeds.cc)
target_include_directories(fuzz_make_seeds PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(fuzz_make_seeds PRIVATE ${BLENDSEG_FUZZ_CONVERT_LIB})
if(BLENDSEG_BUILD_FUZZERS)
  target_compile_options(fuzz_make_seeds PRIVATE ${BLENDSEG_FUZZ_SANITIZERS})
endif()

# One target that builds every fuzzer and the seed builder.
get_property(fuzz_targets GLOBAL PROPERTY BLENDSEG_FUZZ_TARGETS)
if(fuzz_targets)
  add_custom_target(blendseg_fuzzers DEPENDS ${fuzz_targets} fuzz_make_seeds)
endif()
