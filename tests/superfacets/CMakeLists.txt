blendseg_add_test(superfacets_test
  SOURCES superfacets_test.cc
  LIBS blendseg_superfacets blendseg_shapes)
