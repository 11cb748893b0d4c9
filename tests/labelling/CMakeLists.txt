blendseg_add_test(labelling_test
  SOURCES mrf_test.cc initial_labelling_test.cc superfacet_labelling_test.cc
  LIBS blendseg_superfacet_labelling blendseg_shapes)

# Not a test: whole-graph vs block-bounded expansion on real meshes.
add_executable(mrf_bench mrf_bench.cc)
target_link_libraries(mrf_bench PRIVATE blendseg_labelling blendseg_superfacets
                      blendseg_shapes)
