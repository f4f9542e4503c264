add_executable(meso_bench bench_main.cpp)
target_link_libraries(meso_bench PRIVATE meso::meso benchmark::benchmark TBB::tbb meso_warnings meso_flags)
target_include_directories(meso_bench PRIVATE ${PROJECT_SOURCE_DIR}/apps)
