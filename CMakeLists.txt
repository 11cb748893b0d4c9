# blendseg: segmentation and editing of rolling-ball blends in CAD meshes.
cmake_minimum_required(VERSION 3.22)
project(blendseg VERSION 0.1.0 LANGUAGES CXX)

if(CMAKE_SOURCE_DIR STREQUAL CMAKE_BINARY_DIR)
  message(FATAL_ERROR "In-source builds are refused; use e.g. cmake -S . -B build")
endif()

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_CXX_FLAGS_RELEASE "-O2 -DNDEBUG" CACHE STRING "" FORCE)

option(BLENDSEG_BUILD_TESTS "Build the GoogleTest suites" ON)
option(BLENDSEG_SANITIZE "Build with AddressSanitizer and UBSan" OFF)
if(BLENDSEG_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# Dependencies: Debian 12 packages only (deploy/install-deps.sh).
set(CGAL_DO_NOT_WARN_ABOUT_CMAKE_BUILD_TYPE TRUE)
find_package(Threads REQUIRED)
find_package(Protobuf REQUIRED)            # module mode: Debian ships no config
find_package(gRPC CONFIG REQUIRED)
find_package(absl CONFIG REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(TBB CONFIG REQUIRED)
find_package(CGAL REQUIRED)
include(CGAL_Eigen3_support)
find_package(draco CONFIG REQUIRED)
find_package(spdlog CONFIG REQUIRED)

add_compile_options(-Wall -Wextra)

add_subdirectory(proto)
add_subdirectory(lib)
add_subdirectory(server)
add_subdirectory(client)

if(BLENDSEG_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()

# libFuzzer targets (clang; deploy/fuzz.sh). tests/fuzz guards against being
# added twice when BLENDSEG_TEST_DIRS also lists it.
option(BLENDSEG_BUILD_FUZZERS "Build the libFuzzer targets in tests/fuzz (clang only)" OFF)
if(BLENDSEG_BUILD_FUZZERS)
  add_subdirectory(tests/fuzz ${CMAKE_BINARY_DIR}/fuzz)
endif()
