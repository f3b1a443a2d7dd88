# One Google Benchmark program per bench/*_bench.cc, linked with the solver.
# Run them from the build tree, e.g. bench/window_bench.
file(GLOB FGS_BENCH_SOURCES CONFIGURE_DEPENDS *_bench.cc)
foreach(source ${FGS_BENCH_SOURCES})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE fgs_solver benchmark::benchmark)
  # The example scenarios (data/) and the shared checks, for inputs.
  target_compile_definitions(${name} PRIVATE
    FGS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    FGS_SHARED_DIR="${FGS_SHARED_DIR}")
endforeach()
