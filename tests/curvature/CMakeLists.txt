blendseg_add_test(curvature_test
  SOURCES curvature_test.cc
  LIBS blendseg_curvature blendseg_shapes)
