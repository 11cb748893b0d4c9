blendseg_add_test(pipeline_test
  SOURCES segment_test.cc
  LIBS blendseg_lib)

# The option range table's checks and the edit validators.
blendseg_add_test(option_ranges_test
  SOURCES option_ranges_test.cc
  LIBS blendseg_lib
  LABELS pipeline)
