# Benchmarks of the neural-network engine (figures, not pass/fail). Run: build/bench/nn_bench
find_package(benchmark REQUIRED)
add_executable(nn_bench nn_bench.cc)
target_link_libraries(nn_bench PRIVATE mixmatch_model benchmark::benchmark)
