# One Google Benchmark program per bench/*_bench.cc, linked with the solver.
# Run them from the build tree, e.g. bench/window_bench.
# The Kalman/RTS reference (tests/kalman_rts.h) is a baseline of some.
add_library(fgs_bench_reference STATIC ${PROJECT_SOURCE_DIR}/tests/kalman_rts.cc)
target_link_libraries(fgs_bench_reference PUBLIC fgs_solver)
file(GLOB FGS_BENCH_SOURCES CONFIGURE_DEPENDS *_bench.cc)
foreach(source ${FGS_BENCH_SOURCES})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE fgs_bench_reference
                        benchmark::benchmark)
  # The example scenarios (data/), for inputs.
  target_compile_definitions(${name} PRIVATE
    FGS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    FGS_BINARY_DIR="${PROJECT_BINARY_DIR}")
endforeach()
