blendseg_add_test(pipeline_test
  SOURCES segment_test.cc
  LIBS blendseg_lib)
