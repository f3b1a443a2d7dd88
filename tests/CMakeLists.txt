# One GoogleTest program per *_test.cc, each test registered with CTest.
find_package(GTest REQUIRED)
include(GoogleTest)

add_library(fgs_test_util STATIC test_util.cc test_problems.cc kalman_rts.cc)
target_link_libraries(fgs_test_util PUBLIC fgs_solver GTest::gtest)
target_compile_definitions(fgs_test_util PUBLIC
  FGS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  FGS_BINARY_DIR="${PROJECT_BINARY_DIR}"
  $<$<BOOL:${FGS_SANITIZE}>:FGS_SANITIZED>)

# The independent simulator of the hard families (standard library and Eigen
# only), for tests that link it, and a program that writes a case to a folder.
add_library(fgs_hard_families STATIC hard_families.cc)
target_include_directories(fgs_hard_families PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(fgs_hard_families PUBLIC Eigen3::Eigen)
add_executable(make_hard_case make_hard_case.cc)
target_link_libraries(make_hard_case PRIVATE fgs_hard_families)

file(GLOB FGS_TEST_SOURCES CONFIGURE_DEPENDS *_test.cc)
foreach(source ${FGS_TEST_SOURCES})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE fgs_test_util fgs_hard_families
                        GTest::gtest_main)
  if(name STREQUAL "batch_heap_test")  # tests a part of the programs
    target_link_libraries(${name} PRIVATE fgs_app_util)
  endif()
  # The programs a test runs must be built first.
  add_dependencies(${name} ${FGS_APPS})
  # Monte-Carlo programs (*_mc_test.cc, monte_carlo_test.cc) carry the
  # label `slow`: the sanitizer run leaves them out (ctest -LE slow).
  set(labels "")
  if(name MATCHES "_mc_test$" OR name STREQUAL "monte_carlo_test")
    set(labels slow)
  endif()
  gtest_discover_tests(${name} WORKING_DIRECTORY ${PROJECT_BINARY_DIR}
                       DISCOVERY_TIMEOUT 60
                       PROPERTIES TIMEOUT 600 LABELS "${labels}")
endforeach()


# fgs_calibrate under mpirun (tests/fleet_mpi_test.sh): the same answer on
# 1, 2 and 3 ranks, and faults on any rank. Leak checks off: OpenMPI's own
# allocations at exit are not this project's.
if(FGS_WITH_MPI AND FGS_MPIEXEC)
  foreach(pair
      "same_answer:SameAnswerOnOneTwoAndThreeRanksAndThreads"
      "presence:ASensorOnlyAnotherRanksLogsHaveIsCalibratedAlike"
      "bad_row:ABadRowOnAnyRankFailsTheRunNamingIt"
      "dead_rank:ADeadRankFailsTheRunAndWritesNothing"
      "smooth_many:SmoothManyOnRanksWritesWhatOneProcessWrites")
    string(REPLACE ":" ";" parts ${pair})
    list(GET parts 0 case)
    list(GET parts 1 name)
    add_test(NAME FleetMpi.${name}
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/fleet_mpi_test.sh
                     ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR}
                     ${FGS_MPIEXEC} ${case})
    set_tests_properties(FleetMpi.${name} PROPERTIES
      TIMEOUT 600 LABELS mpi
      ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0")
  endforeach()
endif()
