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
# MPI (fgs_calibrate under mpirun; docs/fleet.md): on when found.
find_package(MPI QUIET COMPONENTS CXX)
option(FGS_WITH_MPI "Build fgs_calibrate with MPI (mpirun -np P)" ${MPI_CXX_FOUND})

if(FGS_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Ceres 2.1 REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(gflags REQUIRED)
find_package(glog QUIET)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

# factors/: measurement and motion models and their cost functors.
file(GLOB FGS_FACTORS_SOURCES CONFIGURE_DEPENDS factors/*.cc)
add_library(fgs_factors ${FGS_FACTORS_SOURCES})
target_include_directories(fgs_factors PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:include/fgs>)
target_link_libraries(fgs_factors PUBLIC Ceres::ceres Eigen3::Eigen)

# problems/: setups, logs, trajectories, graph building, simulation, metrics.
file(GLOB FGS_PROBLEMS_SOURCES CONFIGURE_DEPENDS problems/*.cc)
add_library(fgs_problems ${FGS_PROBLEMS_SOURCES})
target_link_libraries(fgs_problems PUBLIC fgs_factors yaml-cpp)

# solver/: batch smoother, sliding window, calibrator, covariances, Kalman/RTS.
file(GLOB FGS_SOLVER_SOURCES CONFIGURE_DEPENDS solver/*.cc solver/core/*.cc)
add_library(fgs_solver ${FGS_SOLVER_SOURCES})
target_link_libraries(fgs_solver PUBLIC fgs_problems)

# solver/mpi/: the core's exchange over MPI ranks.
if(FGS_WITH_MPI)
  if(NOT MPI_CXX_FOUND)
    message(FATAL_ERROR "FGS_WITH_MPI is on but MPI was not found (apt-get install libopenmpi-dev openmpi-bin)")
  endif()
  add_library(fgs_mpi solver/mpi/mpi_exchange.cc)
  target_link_libraries(fgs_mpi PUBLIC fgs_solver MPI::MPI_CXX)
  find_program(FGS_MPIEXEC NAMES mpirun mpiexec HINTS ${MPIEXEC_EXECUTABLE})
endif()

# apps/: the command-line programs, one fgs_*.cc each.
add_library(fgs_app_util STATIC apps/app_util.cc apps/batch_heap.cc)
target_link_libraries(fgs_app_util PUBLIC fgs_solver gflags)
if(FGS_WITH_MPI)
  target_link_libraries(fgs_app_util PUBLIC fgs_mpi)
  target_compile_definitions(fgs_app_util PUBLIC FGS_WITH_MPI=1)
endif()
file(GLOB FGS_APP_SOURCES CONFIGURE_DEPENDS apps/fgs_*.cc)
set(FGS_APPS "")
foreach(source ${FGS_APP_SOURCES})
  get_filename_component(app ${source} NAME_WE)
  add_executable(${app} ${source})
  target_link_libraries(${app} PRIVATE fgs_app_util)
  list(APPEND FGS_APPS ${app})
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
if(FGS_FUZZ)
  add_subdirectory(fuzz)
endif()

# The CMake package: find_package(fgs) gives fgs::fgs_solver and friends.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
install(TARGETS fgs_factors fgs_problems fgs_solver EXPORT fgsTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS ${FGS_APPS} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY factors problems solver DESTINATION include/fgs FILES_MATCHING PATTERN "*.h"
        PATTERN "*_impl.h" EXCLUDE)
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
