# An MCAP writer (the container Foxglove and the mcap tools read): formation
# export --mcap writes a run record with it. zstd (Debian libzstd-dev) for the
# chunks, zlib for the CRC-32s.
find_package(PkgConfig REQUIRED)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
find_package(ZLIB REQUIRED)
add_library(formation_mcap STATIC writer.cpp)
add_library(formation::mcap ALIAS formation_mcap)
target_include_directories(formation_mcap PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(formation_mcap PRIVATE PkgConfig::ZSTD ZLIB::ZLIB)
