blendseg_add_test(labelling_test
  SOURCES mrf_test.cc initial_labelling_test.cc superfacet_labelling_test.cc
  LIBS blendseg_superfacet_labelling blendseg_shapes)
