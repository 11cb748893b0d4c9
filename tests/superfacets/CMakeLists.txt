blendseg_add_test(superfacets_test
  SOURCES superfacets_test.cc
  LIBS blendseg_superfacets blendseg_shapes TBB::tbb)

# Timing tool for stage 2 alone (not a test): superfacets_bench MESH.ply.
add_executable(superfacets_bench superfacets_bench.cc)
target_link_libraries(superfacets_bench PRIVATE blendseg_superfacets TBB::tbb)
