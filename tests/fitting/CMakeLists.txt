# tests/fitting: primitive fitting on analytic samples.
blendseg_add_test(primitive_fit_test SOURCES primitive_fit_test.cc LIBS blendseg_fitting
                  LABELS fitting)
blendseg_add_test(fit_regions_test SOURCES fit_regions_test.cc LIBS blendseg_refinement blendseg_shapes
                  LABELS fitting)
