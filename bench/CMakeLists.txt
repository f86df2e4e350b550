# Benchmarks of the neural-network engine (figures, not pass/fail). Run: build/bench/nn_bench
find_package(benchmark REQUIRED)
add_executable(nn_bench nn_bench.cc)
target_link_libraries(nn_bench PRIVATE mixmatch_gan benchmark::benchmark)

# One augmentation job's throughput on a running server. Run: build/bench/jobs_bench --help
add_executable(jobs_bench jobs_bench.cc)
target_link_libraries(jobs_bench PRIVATE mixmatch_proto absl::strings)

# How much of the CPUs the host takes away (stalls of a spinning thread per CPU); run by
# scripts/bench-server.sh before each row. Run: build/bench/host_check --help
add_executable(host_check host_check.cc)
target_link_libraries(host_check PRIVATE Threads::Threads)

# gRPC's per-frame cost without the model, callback API against one completion-queue thread.
add_executable(stream_echo stream_echo.cc)
target_link_libraries(stream_echo PRIVATE mixmatch_server)
