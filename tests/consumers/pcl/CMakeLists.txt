cmake_minimum_required(VERSION 3.16)
project(eadreg_consumer_pcl LANGUAGES CXX)
find_package(PCL REQUIRED COMPONENTS common)
find_package(eadreg 0.1 REQUIRED)
# One translation unit: PCL's headers dominate the build time.
add_executable(consumer_pcl main.cpp)
target_include_directories(consumer_pcl PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(consumer_pcl PRIVATE ${PCL_DEFINITIONS})
target_link_libraries(consumer_pcl PRIVATE eadreg::eadreg ${PCL_LIBRARIES})
