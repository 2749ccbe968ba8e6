cmake_minimum_required(VERSION 3.21)
project(rayslam VERSION 0.1.0 DESCRIPTION "Header-only estimation engine for dense SLAM on learned 3D priors"
        LANGUAGES CXX)

option(RAYSLAM_BUILD_TESTS "Build the tests" ${PROJECT_IS_TOP_LEVEL})
option(RAYSLAM_BUILD_EXAMPLES "Build the example programs" ${PROJECT_IS_TOP_LEVEL})
option(RAYSLAM_BUILD_BENCH "Build the benchmarks (needs Google Benchmark)" OFF)
option(RAYSLAM_BUILD_FUZZERS "Build the libFuzzer targets (needs clang)" OFF)
set(RAYSLAM_SANITIZE "" CACHE STRING "Sanitizers for tests and examples, e.g. address,undefined (empty: none)")
set(RAYSLAM_CUDA AUTO CACHE STRING "CUDA targets: AUTO (when nvcc is found), ON (required), OFF")
set_property(CACHE RAYSLAM_CUDA PROPERTY STRINGS AUTO ON OFF)
set(RAYSLAM_BUILD_PYTHON AUTO CACHE STRING
    "The Python package (python/): AUTO (when the test venv or the Python found has nanobind), ON (required), OFF")
set_property(CACHE RAYSLAM_BUILD_PYTHON PROPERTY STRINGS AUTO ON OFF)
set(RAYSLAM_CHOLMOD AUTO CACHE STRING "CHOLMOD: AUTO (when found), ON (required), OFF (Eigen's sparse Cholesky)")
set_property(CACHE RAYSLAM_CHOLMOD PROPERTY STRINGS AUTO ON OFF)
set(RAYSLAM_GPU_TESTS AUTO CACHE STRING
    "The GPU tests (tests/gpu/, with CUDA): AUTO (when this machine has a GPU), ON (e.g. to carry to a GPU machine), OFF")
set_property(CACHE RAYSLAM_GPU_TESTS PROPERTY STRINGS AUTO ON OFF)

if(PROJECT_IS_TOP_LEVEL AND NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
find_package(Eigen3 3.4 REQUIRED NO_MODULE)

# Benchmarks and the BA tests compare against Ceres (never a dependency of the library). Ceres's own FindSuiteSparse
# must run first: it defines SuiteSparse::CHOLMOD with its component targets, and our find module then reuses it.
if(RAYSLAM_BUILD_BENCH OR RAYSLAM_BUILD_TESTS)
  find_package(Ceres QUIET)
endif()

# --- CHOLMOD (optional; the sparse backend degrades to Eigen's SimplicialLDLT without it) ---
set(RAYSLAM_WITH_CHOLMOD OFF)
if(NOT RAYSLAM_CHOLMOD STREQUAL "OFF")
  if(RAYSLAM_CHOLMOD STREQUAL "ON")
    find_package(CHOLMOD REQUIRED)
  else()
    find_package(CHOLMOD)
  endif()
  if(CHOLMOD_FOUND)
    set(RAYSLAM_WITH_CHOLMOD ON)
    message(STATUS "rayslam: CHOLMOD ${CHOLMOD_VERSION} found (target SuiteSparse::CHOLMOD), sparse solves use CHOLMOD")
  else()
    message(STATUS "rayslam: CHOLMOD not found (install libsuitesparse-dev); sparse solves fall back to Eigen's "
                   "SimplicialLDLT, which is correct but slower on large graphs")
  endif()
else()
  message(STATUS "rayslam: CHOLMOD disabled (RAYSLAM_CHOLMOD=OFF); sparse solves use Eigen's SimplicialLDLT")
endif()

# --- the header-only library ---
add_library(rayslam INTERFACE)
add_library(rayslam::rayslam ALIAS rayslam)
target_include_directories(rayslam INTERFACE $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                             $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(rayslam INTERFACE cxx_std_17)
target_link_libraries(rayslam INTERFACE Eigen3::Eigen)
if(RAYSLAM_WITH_CHOLMOD)
  target_link_libraries(rayslam INTERFACE SuiteSparse::CHOLMOD)
  target_compile_definitions(rayslam INTERFACE RAYSLAM_HAS_CHOLMOD=1)
endif()

# --- CUDA (optional) ---
set(RAYSLAM_WITH_CUDA OFF)
if(NOT RAYSLAM_CUDA STREQUAL "OFF")
  include(CheckLanguage)
  check_language(CUDA)
  if(CMAKE_CUDA_COMPILER)
    # The build machine's GPUs (their compute capabilities), when it has any.
    set(_rayslam_gpu_caps "")
    find_program(RAYSLAM_NVIDIA_SMI nvidia-smi)
    if(RAYSLAM_NVIDIA_SMI)
      execute_process(COMMAND "${RAYSLAM_NVIDIA_SMI}" --query-gpu=compute_cap --format=csv,noheader
                      OUTPUT_VARIABLE _caps RESULT_VARIABLE _rc ERROR_QUIET OUTPUT_STRIP_TRAILING_WHITESPACE)
      string(REPLACE "." "" _caps "${_caps}")
      string(REGEX REPLACE "[ \t\r\n]+" ";" _caps "${_caps}")
      if(_rc EQUAL 0 AND _caps MATCHES "^[0-9]+(;[0-9]+)*$")
        list(REMOVE_DUPLICATES _caps)
        set(_rayslam_gpu_caps ${_caps})
      endif()
    endif()
    if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
      # Those GPUs, else Hopper (H100/H200), the cards the kernels are tuned for. Binaries for other machines:
      # -DCMAKE_CUDA_ARCHITECTURES="90;75" (each architecture adds a device compile).
      if(_rayslam_gpu_caps)
        set(CMAKE_CUDA_ARCHITECTURES ${_rayslam_gpu_caps})
      else()
        set(CMAKE_CUDA_ARCHITECTURES 90)
      endif()
    endif()
    enable_language(CUDA)
    set(RAYSLAM_WITH_CUDA ON)
    if(RAYSLAM_GPU_TESTS STREQUAL "ON" OR (RAYSLAM_GPU_TESTS STREQUAL "AUTO" AND _rayslam_gpu_caps))
      set(RAYSLAM_WITH_GPU_TESTS ON)
    else()
      set(RAYSLAM_WITH_GPU_TESTS OFF)
    endif()
    message(STATUS "rayslam: CUDA ${CMAKE_CUDA_COMPILER_VERSION} found, building CUDA targets for "
                   "${CMAKE_CUDA_ARCHITECTURES}")
  elseif(RAYSLAM_CUDA STREQUAL "ON")
    message(FATAL_ERROR "rayslam: RAYSLAM_CUDA=ON but no CUDA compiler was found")
  else()
    message(STATUS "rayslam: no CUDA compiler found, CUDA targets are skipped")
  endif()
endif()

if(RAYSLAM_WITH_CUDA)
  # Flags every rayslam CUDA translation unit uses: Eigen in device code, and no silent host fallback.
  add_library(rayslam_cuda_flags INTERFACE)
  target_compile_options(rayslam_cuda_flags INTERFACE
    $<$<COMPILE_LANGUAGE:CUDA>:--expt-relaxed-constexpr -diag-suppress=20012 -Werror=all-warnings>)

  # The CUDA policy compiled once, for host-only callers: rayslam/cuda_host.hpp + rayslam::cuda_host (cuda/).
  add_subdirectory(cuda)
endif()

if(RAYSLAM_SANITIZE)
  # Whole-build sanitizers (tests, examples): no recovery, so any report fails the test that triggered it. -g1: line
  # tables for the reports' stack traces, without full debug info (compiles ≈ 30 % faster, objects 4× smaller).
  add_compile_options(-fsanitize=${RAYSLAM_SANITIZE} -fno-sanitize-recover=all -fno-omit-frame-pointer -g1)
  add_link_options(-fsanitize=${RAYSLAM_SANITIZE})
endif()
if(RAYSLAM_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "RAYSLAM_BUILD_FUZZERS needs clang++ (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
  endif()
  add_subdirectory(fuzz)
endif()
if(RAYSLAM_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
# --- Python package (nanobind) ---
# scikit-build-core (pip install .) builds it; a plain configure does when nanobind is importable by the test venv's
# Python (scripts/test_venv.sh) — or by Python_EXECUTABLE when given.
set(RAYSLAM_WITH_PYTHON OFF)
if(SKBUILD OR RAYSLAM_BUILD_PYTHON STREQUAL "ON")
  set(RAYSLAM_WITH_PYTHON ON)
elseif(RAYSLAM_BUILD_PYTHON STREQUAL "AUTO" AND NOT RAYSLAM_SANITIZE)  # a sanitised module cannot load into Python
  if(NOT Python_EXECUTABLE AND EXISTS ${CMAKE_BINARY_DIR}/venv/bin/python)
    set(Python_EXECUTABLE ${CMAKE_BINARY_DIR}/venv/bin/python)
  endif()
  if(Python_EXECUTABLE)
    execute_process(COMMAND "${Python_EXECUTABLE}" -c "import nanobind" RESULT_VARIABLE _rayslam_nb_rc
                    OUTPUT_QUIET ERROR_QUIET)
    if(_rayslam_nb_rc EQUAL 0)
      set(RAYSLAM_WITH_PYTHON ON)
    endif()
  endif()
  if(NOT RAYSLAM_WITH_PYTHON)
    message(STATUS "rayslam: no nanobind for the Python package (scripts/test_venv.sh installs it): not built")
  endif()
endif()
if(RAYSLAM_WITH_PYTHON)
  add_subdirectory(python)
endif()
if(RAYSLAM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(RAYSLAM_BUILD_BENCH)
  add_subdirectory(bench)
endif()

# --- install / package ---
install(TARGETS rayslam EXPORT rayslamTargets)
if(RAYSLAM_WITH_CUDA)
  install(TARGETS rayslam_cuda_host EXPORT rayslamTargets)
endif()
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT rayslamTargets NAMESPACE rayslam:: DESTINATION ${CMAKE_INSTALL_DATADIR}/rayslam/cmake)
configure_package_config_file(cmake/rayslamConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/rayslamConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_DATADIR}/rayslam/cmake)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/rayslamConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/rayslamConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/rayslamConfigVersion.cmake
              cmake/FindCHOLMOD.cmake
        DESTINATION ${CMAKE_INSTALL_DATADIR}/rayslam/cmake)
