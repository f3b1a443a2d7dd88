# A program that uses fgs as a library, built against the build tree
# (-Dfgs_DIR=path/to/fgs/build) or an installed fgs
# (-DCMAKE_PREFIX_PATH=prefix). tests/consumer_build_test.cc builds it both
# ways.
cmake_minimum_required(VERSION 3.16)
project(fgs_consumer CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(fgs REQUIRED)
add_executable(smooth_one smooth_one.cc)
target_link_libraries(smooth_one PRIVATE fgs::fgs_solver)
