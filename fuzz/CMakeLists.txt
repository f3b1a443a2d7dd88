# libFuzzer targets for the parsers (clang only): cmake -DFGS_FUZZ=ON
# -DCMAKE_CXX_COMPILER=clang++; scripts/fuzz.sh builds and runs them.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "FGS_FUZZ needs clang (-DCMAKE_CXX_COMPILER=clang++)")
endif()

# The code under test gets coverage feedback and the sanitizers; the
# programs link libFuzzer's main.
set(FGS_FUZZ_FLAGS -fsanitize=fuzzer-no-link,address,undefined
    -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g)
foreach(lib fgs_factors fgs_problems fgs_solver)
  target_compile_options(${lib} PRIVATE ${FGS_FUZZ_FLAGS})
endforeach()

foreach(name setup_fuzzer log_fuzzer truth_fuzzer)
  add_executable(${name} ${name}.cc)
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined
                         -fno-sanitize-recover=undefined -g)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${name} PRIVATE fgs_solver)
endforeach()
