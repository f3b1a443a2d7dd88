cmake_minimum_required(VERSION 3.16)
project(fgs VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

option(FGS_BUILD_TESTS "Build the GoogleTest suite" ON)
option(FGS_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
option(FGS_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(FGS_FUZZ "Build the libFuzzer targets (clang only)" OFF)

if(FGS_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Ceres 2.1 REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(gflags REQUIRED)
find_package(glog QUIET)

set(FGS_SHARED_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../shared" CACHE PATH
    "The shared data and checks (../shared beside the clone)")

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

# factors/: measurement and motion models and their cost functors.
add_library(fgs_factors
  factors/ct_motion_factor.cc
  factors/cv_motion_factor.cc
  factors/linear_factor.cc
  factors/sensor_registry.cc
  factors/whitening.cc)
target_include_directories(fgs_factors PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:include/fgs>)
target_link_libraries(fgs_factors PUBLIC Ceres::ceres Eigen3::Eigen)

# problems/: setups, logs, trajectories, graph building, simulation, metrics.
add_library(fgs_problems
  problems/csv.cc
  problems/factor_graph.cc
  problems/log.cc
  problems/metrics.cc
  problems/output_file.cc
  problems/setup.cc
  problems/simulator.cc
  problems/trajectory.cc)
target_link_libraries(fgs_problems PUBLIC fgs_factors yaml-cpp)

# solver/: batch smoother, sliding window, calibrator, covariances, Kalman/RTS.
add_library(fgs_solver
  solver/batch_smoother.cc
  solver/block_matrix.cc
  solver/block_qr.cc
  solver/initializer.cc
  solver/kalman_rts.cc
  solver/linearization.cc)
target_link_libraries(fgs_solver PUBLIC fgs_problems)

# apps/: the command-line programs.
foreach(app fgs_smooth fgs_simulate fgs_evaluate)
  add_executable(${app} apps/${app}.cc apps/app_util.cc)
  target_link_libraries(${app} PRIVATE fgs_solver gflags)
endforeach()

if(FGS_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(FGS_BUILD_BENCHMARKS)
  find_package(benchmark QUIET)
  if(benchmark_FOUND)
    add_subdirectory(bench)
  endif()
endif()

# The CMake package: find_package(fgs) gives fgs::fgs_solver and friends.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
install(TARGETS fgs_factors fgs_problems fgs_solver EXPORT fgsTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS fgs_smooth fgs_simulate fgs_evaluate RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY factors problems solver DESTINATION include/fgs FILES_MATCHING PATTERN "*.h")
install(EXPORT fgsTargets NAMESPACE fgs:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/fgs)
configure_package_config_file(cmake/fgsConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/fgsConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/fgs)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/fgsConfigVersion.cmake
  COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/fgsConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/fgsConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/fgs)
export(EXPORT fgsTargets NAMESPACE fgs:: FILE ${CMAKE_CURRENT_BINARY_DIR}/fgsTargets.cmake)
