# GEARS: build of the compiled parts and registration of the test suite with CTest.
#
# The compiled part is the native time-stepping kernel (rotor/kernel): a shared library,
# build/libgears_kernel.so, that rotor/native loads with ctypes. The ./gears bootstrap
# runs `cmake -S . -B build && cmake --build build` whenever this file or anything under
# rotor/kernel changes; without a compiler the Python engine still works.
cmake_minimum_required(VERSION 3.18)
project(gears LANGUAGES C CXX)

find_package(Python3 REQUIRED COMPONENTS Interpreter)
find_package(LAPACK REQUIRED)       # dgetrf/dgetrs (finds BLAS too)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Every file of rotor/kernel, in this order (rotor/native/library.py's SOURCES is the same
# list, tests/test_native_records.py checks it: the source hash below covers them all).
set(GEARS_KERNEL_SOURCES
  rotor/kernel/abi.cpp
  rotor/kernel/elements.cpp
  rotor/kernel/elements.h
  rotor/kernel/events.cpp
  rotor/kernel/events.h
  rotor/kernel/gears_kernel.h
  rotor/kernel/gk_records.h
  rotor/kernel/linalg.cpp
  rotor/kernel/linalg.h
  rotor/kernel/model.cpp
  rotor/kernel/model.h
  rotor/kernel/numeric.h
  rotor/kernel/partitioned.cpp
  rotor/kernel/partitioned.h
  rotor/kernel/recorder.cpp
  rotor/kernel/recorder.h
  rotor/kernel/run.cpp
  rotor/kernel/run.h
  rotor/kernel/solver.cpp
  rotor/kernel/solver.h
  rotor/kernel/step.cpp
  rotor/kernel/step.h)
add_library(gears_kernel SHARED ${GEARS_KERNEL_SOURCES})   # (CMake compiles the .cpp files)

# The library carries a hash of its sources, so that rotor/native refuses a stale build
# (sha1 of the concatenated sha1 hex digests of the sources, in this order). A source
# change re-runs this configure step, which renews the hash.
set(GEARS_SOURCE_HASHES "")
foreach(src ${GEARS_KERNEL_SOURCES})
  file(SHA1 ${CMAKE_CURRENT_SOURCE_DIR}/${src} h)
  string(APPEND GEARS_SOURCE_HASHES ${h})
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${src})
endforeach()
string(SHA1 GEARS_SOURCE_HASH "${GEARS_SOURCE_HASHES}")
target_compile_definitions(gears_kernel PRIVATE GEARS_SOURCE_HASH="${GEARS_SOURCE_HASH}")
# Only the C ABI (GK_API in gears_kernel.h) is exported: the kernel's own functions stay
# internal to the library, so the compiler may inline them across its calls as it would in
# one file.
set_target_properties(gears_kernel PROPERTIES
  CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON
  CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
target_include_directories(gears_kernel PRIVATE rotor/kernel)
target_link_libraries(gears_kernel PRIVATE ${LAPACK_LIBRARIES})

# -O3, and no contraction of a*b+c into fused multiply-adds: the kernel follows the Python
# engine's element-by-element arithmetic, which numpy evaluates unfused (the inner products
# sum in another order than numpy's BLAS anyway: the engines agree to round-off).
# GEARS_NATIVE_ARCH=ON tunes for the build machine (the kernel is built where it runs);
# OFF gives a portable binary.
option(GEARS_NATIVE_ARCH "tune the kernel for the build machine (-march=native)" ON)
include(CheckCXXCompilerFlag)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  # -fopenmp-simd: the `omp simd reduction` loops vectorize (no threads, no OpenMP runtime)
  target_compile_options(gears_kernel PRIVATE -O3 -ffp-contract=off -fno-math-errno
                         -fopenmp-simd -Wall -Wextra -Wno-unused-parameter)
  if(GEARS_NATIVE_ARCH)
    check_cxx_compiler_flag(-march=native GEARS_HAS_MARCH_NATIVE)
    if(GEARS_HAS_MARCH_NATIVE)
      target_compile_options(gears_kernel PRIVATE -march=native)
    endif()
  endif()
endif()

enable_testing()
add_test(NAME pytest
         COMMAND ${Python3_EXECUTABLE} -m pytest -q ${CMAKE_CURRENT_SOURCE_DIR}/tests
         WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
