# A program built against the installed package, as a user would: find_package(meso), no -march flags.
cmake_minimum_required(VERSION 3.22)
project(meso_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(meso CONFIG REQUIRED)
add_executable(consumer consumer.cpp)
target_link_libraries(consumer PRIVATE meso::meso)
